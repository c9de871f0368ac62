//! The adaptive strategy's refinement: after a pass, propose poses midway between neighbouring
//! measured poses whose values differ most (in log f, isotropic coordinates θi, θo, φd), skipping
//! unreachable ones and ones too close to a pose already taken. The coarse pass is a grid
//! (`grid`); ordering and the pass loop's bookkeeping are `plan`'s and the engine's.

use gonio_brdf::coords::to_isotropic;

use super::bounds::{check_u32, MAX_ADAPTIVE_BUDGET, MAX_ADAPTIVE_PASSES};
use super::spec::AdaptiveSpec;
use super::PlanError;
use crate::kinematics::Kinematics;
use crate::pose::Pose;
use crate::sample::Sample;

/// Neighbours per measured pose whose midpoints are candidates.
const NEIGHBOURS: usize = 6;
/// Proposals closer than this (degrees, in the refinement metric) to a taken pose are dropped.
pub const MIN_SPACING_DEG: f64 = 1.0;
/// Values below this (1/sr) count as this in the log.
const FLOOR: f64 = 1e-6;

/// The spec's budget (1…`MAX_ADAPTIVE_BUDGET` poses) and passes (1…`MAX_ADAPTIVE_PASSES`)
/// in range; the coarse grid is checked by `grid`.
pub fn check(spec: &AdaptiveSpec) -> Result<(), PlanError> {
    check_u32("budget", spec.budget, 1, MAX_ADAPTIVE_BUDGET)?;
    check_u32("passes", spec.passes, 1, MAX_ADAPTIVE_PASSES)
}

/// Poses per refinement pass: the budget left after the coarse pass, spread evenly over the
/// remaining `passes − 1` passes (rounded up).
pub fn pass_size(spec: &AdaptiveSpec, coarse_poses: usize) -> usize {
    let left = (spec.budget as usize).saturating_sub(coarse_poses);
    let passes = spec.passes.saturating_sub(1).max(1) as usize;
    left.div_ceil(passes)
}

/// (θi, θo, φd) in degrees, φd folded into [0°, 180°].
fn iso(p: &Pose) -> [f64; 3] {
    let (ti, to, pd) = to_isotropic(p.wi(), p.wo());
    [ti.to_degrees(), to.to_degrees(), pd.to_degrees()]
}

/// Distance in the refinement metric: θ differences as they are, φd weighted by the sine of
/// the mean polar angles (an azimuth step moves a direction less near the normal).
fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let w = (0.5 * (a[0] + b[0])).to_radians().sin().max((0.5 * (a[1] + b[1])).to_radians().sin());
    let d = [a[0] - b[0], a[1] - b[1], (a[2] - b[2]) * w];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// ln of the mean of the channels, floored.
fn log_value(s: &Sample) -> Option<f64> {
    let m = s.brdf.iter().sum::<f64>() / 3.0;
    m.is_finite().then(|| m.max(FLOOR).ln())
}

/// Up to `count` new reachable poses (φi = 0) where the measured values change fastest.
pub fn refine(measured: &[Sample], count: usize, kinematics: &Kinematics) -> Vec<Pose> {
    let pts: Vec<([f64; 3], f64)> =
        measured.iter().filter_map(|s| log_value(s).map(|v| (iso(&s.measured), v))).collect();
    if count == 0 || pts.len() < 2 {
        return Vec::new();
    }
    // Edges to each point's nearest neighbours, scored by the change of log f across them.
    let mut edges: Vec<(f64, usize, usize)> = Vec::new();
    for (i, (xi, vi)) in pts.iter().enumerate() {
        let mut near: Vec<(f64, usize)> = pts
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(j, (xj, _))| (distance(xi, xj), j))
            .filter(|&(d, _)| d >= 2.0 * MIN_SPACING_DEG)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, j) in near.iter().take(NEIGHBOURS) {
            edges.push(((vi - pts[j].1).abs(), i.min(j), i.max(j)));
        }
    }
    // Both ends may list an edge; equal edges have equal scores and sort next to each other.
    edges.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    edges.dedup_by(|a, b| a.1 == b.1 && a.2 == b.2);
    let mut taken: Vec<[f64; 3]> = pts.iter().map(|(x, _)| *x).collect();
    let mut out = Vec::new();
    for &(_, i, j) in &edges {
        if out.len() >= count {
            break;
        }
        let (a, b) = (pts[i].0, pts[j].0);
        let m = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])];
        if taken.iter().any(|t| distance(t, &m) < MIN_SPACING_DEG) {
            continue;
        }
        let pose = Pose::new(m[0], 0.0, m[1], m[2]);
        if kinematics.check(&pose).is_err() {
            continue;
        }
        taken.push(m);
        out.push(pose);
    }
    out
}
