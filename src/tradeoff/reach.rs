//! Where a strategy meets the target error: the smallest measured rig time whose error is at or
//! below it (trade-off study), and the roughness below which it no longer is (failure sweep).
//! Measured grid points only, no interpolation. Aggregating rows is `report`'s.

use std::fmt;

use super::report::{hms, Aggregate};

/// The rig time a strategy needs to reach a target error, as measured.
#[derive(Clone, Debug, PartialEq)]
pub enum Reach {
    /// The measured point of smallest rig time whose error is ≤ the target.
    Reached {
        budget: u32,
        rig_s: f64,
        error: f64,
        /// It is the smallest rig time with a fit: the target may be met with less.
        at_smallest: bool,
        /// The first longer-rig budget whose error is above the target again, if any.
        above_again: Option<u32>,
    },
    /// No measured point reached it; the smallest error seen, if any fit succeeded.
    NotReached { best: Option<f64> },
}

/// Where `strategy`'s error (median over repeats) first is ≤ `target`, walking its budgets in
/// rig-time order. Budgets whose fits all failed take no part.
pub fn reach_target(summary: &[Aggregate], strategy: &str, target: f64) -> Reach {
    let mut pts: Vec<(f64, f64, u32)> = summary
        .iter()
        .filter(|a| a.strategy == strategy && a.roughness.is_none() && a.rig_s > 0.0)
        .filter_map(|a| a.error.filter(|e| e.is_finite()).map(|e| (a.rig_s, e, a.budget)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    match pts.iter().position(|p| p.1 <= target) {
        Some(i) => Reach::Reached {
            budget: pts[i].2,
            rig_s: pts[i].0,
            error: pts[i].1,
            at_smallest: i == 0,
            above_again: pts[i + 1..].iter().find(|p| p.1 > target).map(|p| p.2),
        },
        None => Reach::NotReached { best: pts.iter().map(|p| p.1).reduce(f64::min) },
    }
}

/// Where a strategy's error crosses the target in the roughness sweep.
#[derive(Clone, Debug, PartialEq)]
pub enum RoughnessReach {
    /// At or below the target at every swept m, down to `down_to`.
    Holds { down_to: f64 },
    /// At or below the target from the largest m down to `holds_to`; at the next smaller swept
    /// m, `fails_at`, the error is `error_there` (`None`: the fit failed).
    /// `ok_again_below`: a still smaller m where it is within the target again, if any.
    FailsBelow {
        holds_to: f64,
        fails_at: f64,
        error_there: Option<f64>,
        ok_again_below: Option<f64>,
    },
    /// Above the target (or failed) already at the largest m swept.
    FailsEverywhere { largest_m: f64, error: Option<f64> },
    /// The strategy has no row in the sweep.
    NoData,
}

/// The crossing of `strategy`'s error (median over repeats; a failed fit counts as above the
/// target) with `target`, walking the sweep from the broadest peak (largest m) down.
pub fn roughness_crossing(sweep: &[Aggregate], strategy: &str, target: f64) -> RoughnessReach {
    let mut pts: Vec<(f64, Option<f64>)> = sweep
        .iter()
        .filter(|a| a.strategy == strategy)
        .filter_map(|a| Some((a.roughness?, a.error.filter(|e| e.is_finite()))))
        .collect();
    pts.sort_by(|a, b| b.0.total_cmp(&a.0)); // largest m first
    let within = |e: Option<f64>| e.is_some_and(|e| e <= target);
    let Some(&(largest_m, e0)) = pts.first() else { return RoughnessReach::NoData };
    if !within(e0) {
        return RoughnessReach::FailsEverywhere { largest_m, error: e0 };
    }
    match pts.iter().position(|p| !within(p.1)) {
        None => RoughnessReach::Holds { down_to: pts[pts.len() - 1].0 },
        Some(i) => RoughnessReach::FailsBelow {
            holds_to: pts[i - 1].0,
            fails_at: pts[i].0,
            error_there: pts[i].1,
            ok_again_below: pts[i + 1..].iter().find(|p| within(p.1)).map(|p| p.0),
        },
    }
}

/// Per strategy: the trade-off study's [`Reach`] and, when the sweep ran, its crossing (with the
/// sweep's budget).
#[derive(Clone, Debug, PartialEq)]
pub struct StrategyReach {
    pub budget: Reach,
    pub roughness: Option<(u32, RoughnessReach)>,
}

fn pct(e: f64) -> String {
    format!("{:.3} %", 100.0 * e)
}

impl fmt::Display for Reach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reach::Reached { budget, rig_s, error, at_smallest, above_again } => {
                write!(
                    f,
                    "budget {budget}: rig {rig_s:.0} s ({}), error {}",
                    hms(*rig_s),
                    pct(*error)
                )?;
                if *at_smallest {
                    write!(f, " (already at the smallest budget measured: at most this)")?;
                }
                match above_again {
                    Some(b) => write!(f, "; above the target again at budget {b}"),
                    None => Ok(()),
                }
            }
            Reach::NotReached { best: Some(e) } => write!(f, "not reached (best {})", pct(*e)),
            Reach::NotReached { best: None } => write!(f, "not reached (no fit succeeded)"),
        }
    }
}

impl fmt::Display for RoughnessReach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let err =
            |e: &Option<f64>| e.map_or("fit failed".to_string(), |e| format!("error {}", pct(e)));
        match self {
            RoughnessReach::Holds { down_to } => {
                write!(f, "within the target over the whole sweep (down to m = {down_to})")
            }
            RoughnessReach::FailsBelow { holds_to, fails_at, error_there, ok_again_below } => {
                write!(f, "fails below m ≈ {holds_to} (m = {fails_at}: {})", err(error_there))?;
                match ok_again_below {
                    Some(m) => write!(f, "; within the target again at m = {m}"),
                    None => Ok(()),
                }
            }
            RoughnessReach::FailsEverywhere { largest_m, error } => {
                write!(f, "fails over the whole sweep (m = {largest_m}: {})", err(error))
            }
            RoughnessReach::NoData => write!(f, "no sweep rows"),
        }
    }
}

impl fmt::Display for StrategyReach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.budget)?;
        match &self.roughness {
            Some((b, r)) => write!(f, "\n{:16}roughness sweep (budget {b}): {r}", ""),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agg(
        strategy: &str,
        budget: u32,
        rig_s: f64,
        m: Option<f64>,
        error: Option<f64>,
    ) -> Aggregate {
        Aggregate {
            strategy: strategy.into(),
            budget,
            roughness: m,
            runs: 1,
            fits_ok: usize::from(error.is_some()),
            poses: budget as f64,
            rig_s,
            wall_s: 0.1,
            error,
            sample_error: None,
            m_error: None,
            failure: error.is_none().then(|| "fit failed: x".into()),
        }
    }

    #[test]
    fn the_reach_is_the_first_measured_point_at_or_below_the_target() {
        // A hand-made table: 9 %, 6 %, 5 % (exactly: ≤ counts), 3 %, then 7 % again.
        let t = [
            agg("g", 50, 100.0, None, Some(0.09)),
            agg("g", 100, 200.0, None, Some(0.06)),
            agg("g", 200, 400.0, None, Some(0.05)),
            agg("g", 500, 900.0, None, Some(0.03)),
            agg("g", 1000, 1800.0, None, Some(0.07)),
            agg("other", 50, 10.0, None, Some(0.001)),
        ];
        let want = Reach::Reached {
            budget: 200,
            rig_s: 400.0,
            error: 0.05,
            at_smallest: false,
            above_again: Some(1000),
        };
        assert_eq!(reach_target(&t, "g", 0.05), want);
        // Rig-time order, not table order: the same rows shuffled give the same answer.
        let shuffled = [t[3].clone(), t[0].clone(), t[4].clone(), t[2].clone(), t[1].clone()];
        assert_eq!(reach_target(&shuffled, "g", 0.05), want);
        // A stricter target: first met at budget 500.
        let Reach::Reached { budget, above_again, .. } = reach_target(&t, "g", 0.04) else {
            panic!()
        };
        assert_eq!((budget, above_again), (500, Some(1000)));
        // Looser: already at the first budget.
        let r = reach_target(&t, "g", 0.1);
        assert!(matches!(r, Reach::Reached { budget: 50, at_smallest: true, .. }), "{r:?}");
        assert_eq!(reach_target(&t, "g", 0.01), Reach::NotReached { best: Some(0.03) });
    }

    #[test]
    fn failed_budgets_take_no_part_in_the_reach() {
        let t = [agg("g", 50, 100.0, None, None), agg("g", 100, 200.0, None, Some(0.01))];
        let r = reach_target(&t, "g", 0.05);
        // Budget 100 is the smallest rig time *with a fit*.
        assert!(matches!(r, Reach::Reached { budget: 100, at_smallest: true, .. }), "{r:?}");
        assert_eq!(reach_target(&t[..1], "g", 0.05), Reach::NotReached { best: None });
        assert_eq!(reach_target(&t, "nobody", 0.05), Reach::NotReached { best: None });
        assert!(reach_target(&t, "g", 0.05).to_string().starts_with("budget 100: rig 200 s"));
    }

    #[test]
    fn the_roughness_crossing_is_the_last_m_within_the_target_walking_down() {
        let m = |s: &str, m: f64, e: Option<f64>| agg(s, 200, 300.0, Some(m), e);
        let sweep = [
            m("g", 0.02, None),
            m("g", 0.05, Some(0.12)),
            m("g", 0.1, Some(0.04)),
            m("g", 0.2, Some(0.01)),
            m("g", 0.8, Some(0.005)),
            m("r", 0.02, Some(0.02)),
            m("r", 0.8, Some(0.01)),
            m("a", 0.02, Some(0.01)),
            m("a", 0.05, Some(0.2)),
            m("a", 0.8, Some(0.01)),
            m("x", 0.8, None),
        ];
        let g = roughness_crossing(&sweep, "g", 0.05);
        let want = RoughnessReach::FailsBelow {
            holds_to: 0.1,
            fails_at: 0.05,
            error_there: Some(0.12),
            ok_again_below: None,
        };
        assert_eq!(g, want);
        assert_eq!(g.to_string(), "fails below m ≈ 0.1 (m = 0.05: error 12.000 %)");
        assert_eq!(roughness_crossing(&sweep, "r", 0.05), RoughnessReach::Holds { down_to: 0.02 });
        // Not monotone: above at 0.05, within again at 0.02.
        let a = roughness_crossing(&sweep, "a", 0.05);
        assert!(
            matches!(a, RoughnessReach::FailsBelow { holds_to, ok_again_below: Some(o), .. }
            if holds_to == 0.8 && o == 0.02),
            "{a:?}"
        );
        // A failed fit at the broadest peak: fails everywhere.
        let x = roughness_crossing(&sweep, "x", 0.05);
        assert_eq!(x, RoughnessReach::FailsEverywhere { largest_m: 0.8, error: None });
        assert_eq!(roughness_crossing(&sweep, "none", 0.05), RoughnessReach::NoData);
        // A stricter target moves g's crossing up to 0.2 (0.1 has 4 % > 2 %).
        let g2 = roughness_crossing(&sweep, "g", 0.02);
        assert!(
            matches!(g2, RoughnessReach::FailsBelow { holds_to, fails_at, .. }
            if holds_to == 0.2 && fails_at == 0.1),
            "{g2:?}"
        );
    }
}
