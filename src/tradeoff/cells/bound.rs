//! What bounds the cells study's table error, beside the score: the table's own resolution
//! (the truth in every bin), the coverage a target needs given the error on the covered poses,
//! and the budget that would leave no hole, extrapolated from a series' largest budgets. The
//! rule is `metric`'s, the study `cells`', the text `report`'s.

use gonio_brdf::{Brdf, MeasuredTable};

use super::metric::table_score;
use super::{series_of, CellsRow, CellsStudy, Series};
use crate::pose::Pose;

/// The table errors at which the study reports each series' rig time and the gain of cells
/// (fractions; the target, 1 %, last).
pub const LEVELS: [f64; 12] = [0.99, 0.97, 0.95, 0.9, 0.8, 0.6, 0.4, 0.2, 0.1, 0.05, 0.02, 0.01];

/// The error of the truth's own MERL table — every bin holding the truth at its centre
/// (`MeasuredTable::filled_from`), no hole, no noise — under the study's rule: the least any
/// capture's table can score, the cost of 1° bins read trilinearly.
pub fn resolution_floor(truth: &dyn Brdf, validation: &[Pose]) -> f64 {
    table_score(&MeasuredTable::filled_from(truth), truth, validation).error
}

/// The least coverage c at which a table whose covered poses have RMS error `covered_error`
/// reaches `target`, a hole counting 1: c·e_c² + (1 − c) ≤ T², so c ≥ (1 − T²)/(1 − e_c²).
/// `None` when no coverage does (e_c > T).
pub fn coverage_needed(target: f64, covered_error: f64) -> Option<f64> {
    let (t2, e2) = (target * target, covered_error * covered_error);
    if !(e2 <= t2 && t2 < 1.0) {
        return (t2 >= 1.0).then_some(0.0);
    }
    Some(((1.0 - t2) / (1.0 - e2)).min(1.0))
}

/// The poses at which coverage reaches `coverage`, extrapolated from `points` (poses,
/// coverage) in budget order: the hole share's logarithm −ln(1 − c) taken as a power of the
/// poses, A·Pᵇ, through the two largest budgets with 0 < c < 1 (a Poisson count of filled
/// stencils, b < 1 as new bins land among old ones). `None` without two such points or with
/// a coverage that does not grow.
pub fn extrapolated_poses(points: &[(f64, f64)], coverage: f64) -> Option<f64> {
    let ok: Vec<(f64, f64)> =
        points.iter().copied().filter(|&(p, c)| p > 0.0 && c > 0.0 && c < 1.0).collect();
    let &[.., (p1, c1), (p2, c2)] = ok.as_slice() else {
        return None;
    };
    let (l1, l2) = (-(1.0 - c1).ln(), -(1.0 - c2).ln());
    let b = (l2 / l1).ln() / (p2 / p1).ln();
    if !(b.is_finite() && b > 0.0 && (0.0..1.0).contains(&coverage)) {
        return None;
    }
    let want = -(1.0 - coverage).ln();
    Some(p2 * (want / l2).powf(1.0 / b))
}

/// What bounds one series' table error at some cells per side, from its largest budget.
#[derive(Clone, Debug, PartialEq)]
pub struct Bound {
    pub series: Series,
    pub cells: u32,
    /// The largest budget's capture: poses, rig s, filled bins per pose, the share of the
    /// validation set covered and the RMS error on the covered poses.
    pub poses: usize,
    pub rig_s: f64,
    pub bins_per_pose: f64,
    pub coverage: f64,
    pub covered_error: f64,
    /// The coverage the target needs given that covered error ([`coverage_needed`]).
    pub coverage_needed: Option<f64>,
    /// Poses (and rig s, at that capture's rig time per pose) at which the extrapolated
    /// coverage leaves under one hole in the validation set ([`extrapolated_poses`]).
    pub poses_no_hole: Option<f64>,
    pub rig_s_no_hole: Option<f64>,
}

/// The [`Bound`] of every series and cells of `rows`.
pub fn bounds(study: &CellsStudy, rows: &[CellsRow]) -> Vec<Bound> {
    let mut out = Vec::new();
    for series in series_of(rows) {
        for &n in &study.cells {
            let done: Vec<&CellsRow> =
                series.rows(rows, n).into_iter().filter(|r| r.status == "ok").collect();
            let Some(last) = done.last() else { continue };
            let points: Vec<(f64, f64)> =
                done.iter().map(|r| (r.poses as f64, r.score.coverage())).collect();
            let validation = last.score.poses.max(1) as f64;
            let poses_no_hole = extrapolated_poses(&points, 1.0 - 0.5 / validation);
            let per_pose = last.rig_s / (last.poses.max(1) as f64);
            out.push(Bound {
                series: series.clone(),
                cells: n,
                poses: last.poses,
                rig_s: last.rig_s,
                bins_per_pose: last.bins as f64 / (last.poses.max(1) as f64),
                coverage: last.score.coverage(),
                covered_error: last.score.covered_error,
                coverage_needed: coverage_needed(study.target_error, last.score.covered_error),
                poses_no_hole,
                rig_s_no_hole: poses_no_hole.map(|p| p * per_pose),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Lambertian truth is constant in every bin, so its table reads it exactly; a glossy
    /// one costs the bins' width.
    #[test]
    fn the_resolution_floor_is_nil_for_a_flat_brdf_and_not_for_a_lobe() {
        let planner = crate::plan::Planner::new(&crate::config::RigConfig::default_rig());
        let poses = super::super::validation_set(&planner, 300);
        let flat = gonio_brdf::Material::preset("white-reference").unwrap();
        assert!(resolution_floor(&flat, &poses) < 1e-12);
        let lobe = gonio_brdf::Material::preset("red-plastic").unwrap();
        let e = resolution_floor(&lobe, &poses);
        assert!(e > 1e-4 && e < 0.2, "{e}");
    }

    #[test]
    fn the_coverage_a_target_needs_follows_from_the_covered_error() {
        // e_c = 0.5 %: c ≥ (1 − 1e-4)/(1 − 2.5e-5); check by putting it back in the score.
        let c = coverage_needed(0.01, 0.005).unwrap();
        let e = (c * 0.005f64.powi(2) + (1.0 - c)).sqrt();
        assert!((e - 0.01).abs() < 1e-12, "{c} {e}");
        assert_eq!(coverage_needed(0.01, 0.03), None);
        assert_eq!(coverage_needed(1.0, 0.5), Some(0.0));
    }

    #[test]
    fn coverage_is_extrapolated_along_a_power_of_the_poses() {
        // −ln(1 − c) = 1e-3 · P^0.8 exactly: the extrapolation finds P for any coverage.
        let c = |p: f64| 1.0 - (-1e-3 * p.powf(0.8)).exp();
        let pts: Vec<(f64, f64)> = [100.0, 1000.0, 3000.0].map(|p| (p, c(p))).into();
        let p = extrapolated_poses(&pts, 0.9999).unwrap();
        assert!((c(p) - 0.9999).abs() < 1e-12, "{p}");
        assert_eq!(extrapolated_poses(&pts[..1], 0.9), None);
        // Coverage that does not grow gives nothing.
        assert_eq!(extrapolated_poses(&[(100.0, 0.5), (200.0, 0.5)], 0.9), None);
    }
}
