//! The human-readable summary of a plan (`gonio plan` and `gonio plan --show` print it):
//! strategy, poses, rejected by reason, order totals, estimate and lower bound. Display only.

use std::fmt;

use super::{Plan, StrategySpec};
pub use crate::timefmt::duration;

/// `Display` of a plan's summary; see [`Plan::summary`].
pub struct PlanSummary<'a>(pub &'a Plan);

impl fmt::Display for PlanSummary<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.0;
        let strategy = match &p.strategy {
            StrategySpec::Grid(g) => format!(
                "grid ({}θi step {}°, θo step {}°{})",
                if g.in_plane { "in-plane, " } else { "" },
                g.theta_i_step_deg,
                g.theta_o_step_deg,
                if g.in_plane {
                    String::new()
                } else {
                    format!(", φd step {}°", g.phi_d_step_deg)
                }
            ),
            StrategySpec::Rusinkiewicz(r) => format!(
                "rusinkiewicz ({} θh × {} θd × {} φd bins)",
                r.theta_h_bins, r.theta_d_bins, r.phi_d_bins
            ),
            StrategySpec::List(l) => format!("list ({})", l.path),
            StrategySpec::Adaptive(a) => format!(
                "adaptive (coarse grid {}°/{}°/{}°, {} passes, budget {} poses; this is pass 1)",
                a.coarse.theta_i_step_deg,
                a.coarse.theta_o_step_deg,
                a.coarse.phi_d_step_deg,
                a.passes,
                a.budget
            ),
            StrategySpec::Poses => "hand-written pose list (not filtered, not ordered)".to_string(),
        };
        writeln!(f, "strategy:   {strategy}")?;
        write!(f, "poses:      {}", p.poses.len())?;
        if p.isotropic_rotation {
            write!(
                f,
                " ({} rotated about the normal to φi = 0: isotropic material assumed)",
                p.rotated
            )?;
        }
        writeln!(f)?;
        let by_rule = p.rejected_by_rule();
        if by_rule.is_empty() {
            writeln!(f, "rejected:   0")?;
        } else {
            let parts: Vec<String> = by_rule.iter().map(|(r, n)| format!("{r} {n}")).collect();
            writeln!(f, "rejected:   {} ({})", p.rejected.len(), parts.join(", "))?;
        }
        if let Some(o) = &p.order {
            let gain = o.shorter_pct();
            writeln!(
                f,
                "moves:      {} in strategy order → {} optimized ({gain:.1} % shorter; {})",
                duration(o.strategy_order_s),
                duration(o.optimized_s),
                o.method
            )?;
        }
        match &p.estimate {
            Some(e) => {
                writeln!(
                    f,
                    "estimate:   {} rig time for a fresh run = travel {} + settle {} + exposure {} \
                     + readout {} + dark frames {} + light {} + bus {} + white reference {} \
                     + bring-up {}",
                    duration(e.total_s),
                    duration(e.travel_s),
                    duration(e.settle_s),
                    duration(e.exposure_s),
                    duration(e.camera_overhead_s),
                    duration(e.dark_s),
                    duration(e.light_s),
                    duration(e.bus_s),
                    duration(e.calibration_s),
                    duration(e.bring_up_s),
                )?;
                let m = &e.exposure_model;
                writeln!(
                    f,
                    "exposures:  {} moves, {} lit frames ({:.2} a pose, mean {:.1} ms), {} dark \
                     frames; {}",
                    e.moves,
                    e.frames,
                    m.frames_per_pose,
                    m.mean_exposure_s * 1e3,
                    e.dark_frames,
                    if e.basis.is_empty() { m.source.as_str() } else { e.basis.as_str() }
                )?;
                if e.sentinels > 0 {
                    writeln!(
                        f,
                        "sentinels:  {} measurements of the sentinel pose counted in",
                        e.sentinels
                    )?;
                }
                if let StrategySpec::Adaptive(a) = &p.strategy {
                    let more = (a.budget as usize).saturating_sub(p.poses.len());
                    if more > 0 && e.poses > 0 {
                        let per_pose =
                            (e.total_s - e.calibration_s - e.bring_up_s) / e.poses as f64;
                        writeln!(
                            f,
                            "later passes: up to {more} more poses, about {} at this pass's \
                             {:.2} s a pose (an extrapolation: their poses are not known yet)",
                            duration(more as f64 * per_pose),
                            per_pose
                        )?;
                    }
                }
                write!(
                    f,
                    "lower bound: {} (motion-limited: travel + settle + exposure)",
                    duration(e.lower_bound_s)
                )
            }
            None => write!(f, "estimate:   none (make the plan with `gonio plan` for one)"),
        }
    }
}
