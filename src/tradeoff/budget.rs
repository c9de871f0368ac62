//! Budget → strategy parameters: the grid steps, Rusinkiewicz bin counts or adaptive coarse grid
//! that give about `budget` reachable poses on a rig. Counting poses is the planner's
//! (`Planner::candidates` + reachability); this file only searches the parameters.

use super::{StrategyKind, TradeoffError};
use crate::plan::{AdaptiveSpec, GridSpec, Planner, RusinkiewiczSpec, StrategySpec};

/// Grid θ steps tried are `θmax / k` for k = 1 … this (θmax itself always sampled).
const MAX_THETA_DIVISIONS: u32 = 80;
/// Rusinkiewicz θh bin counts tried: 1 … this.
const MAX_THETA_H_BINS: u32 = 120;
/// φd step of the grid family relative to its θ step (the default grid's 30°/10°).
const GRID_PHI_RATIO: f64 = 3.0;
/// θd and φd bins of the Rusinkiewicz family relative to θh bins (the default 12 × 10 × 8).
const RUS_THETA_D_RATIO: f64 = 10.0 / 12.0;
const RUS_PHI_D_RATIO: f64 = 8.0 / 12.0;
/// Adaptive: passes, and the share of the budget the coarse grid gets.
pub const ADAPTIVE_PASSES: u32 = 4;
pub const ADAPTIVE_COARSE_SHARE: f64 = 1.0 / 3.0;

/// The parameters of `strategy` that make about `budget` reachable poses on `planner`'s rig:
///
/// - grid: θi = θo step θmax/k, φd step 180°/j with j the integers either side of
///   180°/([`GRID_PHI_RATIO`] × θ step); the (k, j) whose reachable count is nearest the budget
///   wins (ties: the smaller plan);
/// - rusinkiewicz: θh × θd × φd bins near the ratio 12 : 10 : 8 (±1 bin each), nearest count;
/// - adaptive: `budget` itself, [`ADAPTIVE_PASSES`] passes, the coarse pass the grid nearest
///   `budget` × [`ADAPTIVE_COARSE_SHARE`] (never more than the budget).
pub fn spec_for_budget(
    strategy: StrategyKind,
    budget: u32,
    planner: &Planner,
) -> Result<StrategySpec, TradeoffError> {
    if budget == 0 {
        return Err(TradeoffError::BadArgument {
            what: "budget".into(),
            message: "must be at least 1 pose".into(),
        });
    }
    Ok(match strategy {
        StrategyKind::Grid => StrategySpec::Grid(grid_for(budget, planner)?.0),
        StrategyKind::Rusinkiewicz => {
            StrategySpec::Rusinkiewicz(rusinkiewicz_for(budget, planner)?.0)
        }
        StrategyKind::Adaptive => {
            let coarse_target = ((budget as f64 * ADAPTIVE_COARSE_SHARE).round() as u32).max(1);
            let (coarse, n) = grid_for(coarse_target, planner)?;
            if n > budget as usize {
                return Err(TradeoffError::BadArgument {
                    what: "budget".into(),
                    message: format!(
                        "adaptive: the coarsest grid has {n} reachable poses, more than the \
                         budget {budget}"
                    ),
                });
            }
            StrategySpec::Adaptive(AdaptiveSpec { coarse, passes: ADAPTIVE_PASSES, budget })
        }
    })
}

/// Reachable poses of `spec` on the planner's rig (no ordering: cheap).
pub fn reachable_count(spec: &StrategySpec, planner: &Planner) -> Result<usize, TradeoffError> {
    let (candidates, _) = planner.candidates(spec)?;
    Ok(candidates.iter().filter(|p| planner.kinematics.check(p).is_ok()).count())
}

/// Keeps the candidate nearest `budget` (ties: fewer poses).
fn better(best: &mut Option<(usize, StrategySpec)>, budget: u32, n: usize, spec: StrategySpec) {
    let d = |n: usize| n.abs_diff(budget as usize);
    if best.as_ref().is_none_or(|(bn, _)| d(n) < d(*bn) || (d(n) == d(*bn) && n < *bn)) {
        *best = Some((n, spec));
    }
}

/// The full grid (θi, θo, φd) nearest `budget` reachable poses, and its count.
pub fn grid_for(budget: u32, planner: &Planner) -> Result<(GridSpec, usize), TradeoffError> {
    let theta_max = planner.config.max_theta_deg;
    let mut best = None;
    for k in 1..=MAX_THETA_DIVISIONS {
        let step = theta_max / k as f64;
        let j0 = (180.0 / (GRID_PHI_RATIO * step)).max(1.0);
        let mut smallest = usize::MAX;
        for j in [j0.floor(), j0.ceil()] {
            let spec = GridSpec {
                theta_i_step_deg: step,
                theta_o_step_deg: step,
                phi_d_step_deg: 180.0 / j.max(1.0),
                in_plane: false,
                theta_max_deg: Some(theta_max),
                phi_i_step_deg: None,
            };
            let s = StrategySpec::Grid(spec);
            let n = reachable_count(&s, planner)?;
            smallest = smallest.min(n);
            better(&mut best, budget, n, s);
        }
        if smallest > 2 * budget as usize {
            break; // finer grids only grow
        }
    }
    match best {
        Some((n, StrategySpec::Grid(g))) => Ok((g, n)),
        _ => Err(no_fit("grid", budget)),
    }
}

/// The Rusinkiewicz bins nearest `budget` reachable poses, and the count.
pub fn rusinkiewicz_for(
    budget: u32,
    planner: &Planner,
) -> Result<(RusinkiewiczSpec, usize), TradeoffError> {
    let mut best = None;
    let around = |x: f64| {
        let c = x.round().max(1.0) as u32;
        [c.saturating_sub(1).max(1), c, c + 1]
    };
    for h in 1..=MAX_THETA_H_BINS {
        let mut smallest = usize::MAX;
        for d in around(h as f64 * RUS_THETA_D_RATIO) {
            for p in around(h as f64 * RUS_PHI_D_RATIO) {
                let s = StrategySpec::Rusinkiewicz(RusinkiewiczSpec {
                    theta_h_bins: h,
                    theta_d_bins: d,
                    phi_d_bins: p,
                    phi_h_bins: None,
                });
                let n = reachable_count(&s, planner)?;
                smallest = smallest.min(n);
                better(&mut best, budget, n, s);
            }
        }
        if smallest > 2 * budget as usize {
            break;
        }
    }
    match best {
        Some((n, StrategySpec::Rusinkiewicz(r))) => Ok((r, n)),
        _ => Err(no_fit("rusinkiewicz", budget)),
    }
}

fn no_fit(strategy: &str, budget: u32) -> TradeoffError {
    TradeoffError::BadArgument {
        what: "budget".into(),
        message: format!("{strategy}: no parameters give about {budget} reachable poses"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RigConfig;

    #[test]
    fn budgets_map_to_plans_of_about_that_size() {
        let planner = Planner::new(&RigConfig::default_rig());
        for kind in [StrategyKind::Grid, StrategyKind::Rusinkiewicz] {
            for budget in [50u32, 200, 1000] {
                let spec = spec_for_budget(kind, budget, &planner).unwrap();
                let n = reachable_count(&spec, &planner).unwrap();
                let ratio = n as f64 / budget as f64;
                assert!((0.7..1.4).contains(&ratio), "{kind:?} {budget}: {n} poses ({spec:?})");
            }
        }
        let StrategySpec::Adaptive(a) =
            spec_for_budget(StrategyKind::Adaptive, 300, &planner).unwrap()
        else {
            panic!("adaptive spec expected")
        };
        assert_eq!(a.budget, 300);
        let coarse = reachable_count(&StrategySpec::Grid(a.coarse), &planner).unwrap();
        assert!((60..=150).contains(&coarse), "coarse pass {coarse}");
    }

    #[test]
    fn a_zero_budget_is_refused() {
        let planner = Planner::new(&RigConfig::default_rig());
        assert!(spec_for_budget(StrategyKind::Grid, 0, &planner).is_err());
    }
}
