//! The ordering study (`gonio plan --study`, `benches/plan.rs`): for grid and rusinkiewicz
//! plans of about 500, 2,000 and 10,000 poses, move time in strategy order vs optimized, and
//! the planner's own wall time. A measurement, not a test.

use std::fmt;
use std::time::Instant;

use super::{GridSpec, PlanError, Planner, RusinkiewiczSpec, StrategySpec};

/// One plan of the study.
#[derive(Clone, Debug)]
pub struct StudyRow {
    pub strategy: StrategySpec,
    pub poses: usize,
    pub rejected: usize,
    /// Move time (profile + settle) in strategy order, seconds of rig time.
    pub strategy_order_s: f64,
    /// Move time in the optimized order.
    pub optimized_s: f64,
    /// Lower bound on the move time of any order (Σ of each pose's cheapest move in).
    pub bound_s: f64,
    /// The estimated rig time of the optimized plan.
    pub estimate_s: f64,
    /// Wall time of `Planner::plan` (generate, filter, order, estimate), seconds.
    pub wall_s: f64,
}

/// The study's strategies: grid and rusinkiewicz at about 500, 2,000 and 10,000 poses on the
/// default rig.
pub fn study_specs() -> Vec<StrategySpec> {
    let grid = |t: f64, p: f64| {
        StrategySpec::Grid(GridSpec {
            theta_i_step_deg: t,
            theta_o_step_deg: t,
            phi_d_step_deg: p,
            in_plane: false,
            theta_max_deg: None,
            phi_i_step_deg: None,
        })
    };
    let rus = |h, d, p| {
        StrategySpec::Rusinkiewicz(RusinkiewiczSpec {
            theta_h_bins: h,
            theta_d_bins: d,
            phi_d_bins: p,
            phi_h_bins: None,
        })
    };
    vec![
        grid(10.0, 30.0),
        grid(5.0, 22.5),
        grid(3.0, 12.0),
        rus(12, 10, 8),
        rus(20, 16, 12),
        rus(36, 30, 18),
    ]
}

/// Plan every spec of `specs` and measure it.
pub fn run(planner: &Planner, specs: &[StrategySpec]) -> Result<Vec<StudyRow>, PlanError> {
    specs
        .iter()
        .map(|spec| {
            let t0 = Instant::now();
            let plan = planner.plan(spec)?;
            let wall_s = t0.elapsed().as_secs_f64();
            let bound_s = planner.order_bound(&plan.poses, &planner.kinematics.home_ticks())?;
            let (strategy_order_s, optimized_s) =
                plan.order.as_ref().map_or((0.0, 0.0), |o| (o.strategy_order_s, o.optimized_s));
            Ok(StudyRow {
                strategy: spec.clone(),
                poses: plan.poses.len(),
                rejected: plan.rejected.len(),
                strategy_order_s,
                optimized_s,
                bound_s,
                estimate_s: plan.estimate.as_ref().map_or(0.0, |e| e.total_s),
                wall_s,
            })
        })
        .collect()
}

/// The study as a Markdown table.
pub struct StudyTable<'a>(pub &'a [StudyRow]);

impl fmt::Display for StudyTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "| strategy | params | poses | rejected | moves, strategy order | moves, optimized | shorter | bound | estimate | planner wall |"
        )?;
        writeln!(f, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        for r in self.0 {
            let params = match &r.strategy {
                StrategySpec::Grid(g) => {
                    format!("{}°/{}°/{}°", g.theta_i_step_deg, g.theta_o_step_deg, g.phi_d_step_deg)
                }
                StrategySpec::Rusinkiewicz(s) => {
                    format!("{}×{}×{} bins", s.theta_h_bins, s.theta_d_bins, s.phi_d_bins)
                }
                _ => String::new(),
            };
            let shorter = super::shorter_pct(r.strategy_order_s, r.optimized_s);
            writeln!(
                f,
                "| {} | {params} | {} | {} | {:.0} s | {:.0} s | {shorter:.1} % | {:.0} s | {:.0} s | {:.3} s |",
                r.strategy.name(),
                r.poses,
                r.rejected,
                r.strategy_order_s,
                r.optimized_s,
                r.bound_s,
                r.estimate_s,
                r.wall_s
            )?;
        }
        Ok(())
    }
}
