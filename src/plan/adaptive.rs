//! The adaptive strategy's refinement: after a pass, propose poses midway between neighbouring
//! measured poses whose values differ most (in log f, isotropic coordinates θi, θo, φd — with φi
//! for an anisotropic plan), skipping
//! unreachable ones and ones too close to a pose already taken. The coarse pass is a grid
//! (`grid`); ordering and the pass loop's bookkeeping are `plan`'s and the engine's.

use gonio_brdf::coords::to_isotropic;

use super::bounds::{check_u32, MAX_ADAPTIVE_BUDGET, MAX_ADAPTIVE_PASSES};
use super::spec::AdaptiveSpec;
use super::PlanError;
use crate::kinematics::{wrap360, Kinematics};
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

/// The refinement's coordinates of a pose, degrees: [θi, θo, φd, φi].
/// Isotropic: φd folded into [0°, 180°], φi = 0 (unused). Anisotropic: the pose turned by a
/// half turn about the normal where that puts φi in [0°, 180°) (`plan::grid`, "Anisotropic
/// grids"), φd = φo − φi in [0°, 360°); both azimuths wrap.
fn coords(p: &Pose, anisotropic: bool) -> [f64; 4] {
    if !anisotropic {
        let (ti, to, pd) = to_isotropic(p.wi(), p.wo());
        return [ti.to_degrees(), to.to_degrees(), pd.to_degrees(), 0.0];
    }
    let (mut pi, mut po) = (wrap360(p.phi_i_deg), p.phi_o_deg);
    if pi >= 180.0 {
        pi -= 180.0;
        po -= 180.0;
    }
    [p.theta_i_deg, p.theta_o_deg, wrap360(po - pi), pi]
}

/// The periods of the coordinates that wrap (φd 360°, φi 180°; none when isotropic).
fn periods(anisotropic: bool) -> [Option<f64>; 4] {
    if anisotropic {
        [None, None, Some(360.0), Some(180.0)]
    } else {
        [None; 4]
    }
}

/// b − a per coordinate, the short way round where the coordinate wraps.
fn difference(a: &[f64; 4], b: &[f64; 4], anisotropic: bool) -> [f64; 4] {
    let p = periods(anisotropic);
    std::array::from_fn(|k| {
        let d = b[k] - a[k];
        p[k].map_or(d, |t| d - t * (d / t).round())
    })
}

/// Distance in the refinement metric: θ differences as they are, azimuths weighted by the
/// sine of the mean polar angles (an azimuth step moves a direction less near the normal): φd
/// by the larger of θi's and θo's, φi by θi's.
fn distance(a: &[f64; 4], b: &[f64; 4], anisotropic: bool) -> f64 {
    let si = (0.5 * (a[0] + b[0])).to_radians().sin();
    let w = si.max((0.5 * (a[1] + b[1])).to_radians().sin());
    let e = difference(a, b, anisotropic);
    let d = [e[0], e[1], e[2] * w, e[3] * si];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3]).sqrt()
}

/// The midpoint of `a` and `b`: the mean where a coordinate does not wrap, halfway along the
/// short way round where it does.
fn midpoint(a: &[f64; 4], b: &[f64; 4], anisotropic: bool) -> [f64; 4] {
    let p = periods(anisotropic);
    let e = difference(a, b, anisotropic);
    std::array::from_fn(|k| match p[k] {
        None => 0.5 * (a[k] + b[k]),
        Some(t) => (a[k] + 0.5 * e[k]).rem_euclid(t),
    })
}

/// The pose at refinement coordinates `m`.
fn pose_at(m: &[f64; 4], anisotropic: bool) -> Pose {
    if anisotropic {
        Pose::new(m[0], m[3], m[1], wrap360(m[3] + m[2]))
    } else {
        Pose::new(m[0], 0.0, m[1], m[2])
    }
}

/// ln of the mean of the channels, floored.
fn log_value(s: &Sample) -> Option<f64> {
    let m = s.brdf.iter().sum::<f64>() / 3.0;
    m.is_finite().then(|| m.max(FLOOR).ln())
}

/// Up to `count` new reachable poses where the measured values change fastest: at φi = 0
/// for an isotropic plan, anywhere in (θi, θo, φd, φi) for an `anisotropic` one.
pub fn refine(
    measured: &[Sample],
    count: usize,
    kinematics: &Kinematics,
    anisotropic: bool,
) -> Vec<Pose> {
    let pts: Vec<([f64; 4], f64)> = measured
        .iter()
        .filter_map(|s| log_value(s).map(|v| (coords(&s.measured, anisotropic), v)))
        .collect();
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
            .map(|(j, (xj, _))| (distance(xi, xj, anisotropic), j))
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
    let mut taken: Vec<[f64; 4]> = pts.iter().map(|(x, _)| *x).collect();
    let mut out = Vec::new();
    for &(_, i, j) in &edges {
        if out.len() >= count {
            break;
        }
        let (a, b) = (pts[i].0, pts[j].0);
        let m = midpoint(&a, &b, anisotropic);
        if taken.iter().any(|t| distance(t, &m, anisotropic) < MIN_SPACING_DEG) {
            continue;
        }
        let pose = pose_at(&m, anisotropic);
        if kinematics.check(&pose).is_err() {
            continue;
        }
        taken.push(m);
        out.push(pose);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Anisotropic coordinates take the half turn (φi into [0°, 180°)) and wrap their azimuths;
    /// isotropic ones fold φd and ignore φi.
    #[test]
    fn anisotropic_coordinates_wrap_and_midpoints_go_the_short_way() {
        let c = coords(&Pose::new(30.0, 200.0, 40.0, 250.0), true);
        assert_eq!(c, [30.0, 40.0, 50.0, 20.0]);
        let iso = coords(&Pose::new(30.0, 200.0, 40.0, 250.0), false);
        assert!((iso[2] - 50.0).abs() < 1e-9 && iso[3] == 0.0, "{iso:?}");
        let (a, b) = ([30.0, 40.0, 350.0, 170.0], [30.0, 40.0, 10.0, 10.0]);
        let m = midpoint(&a, &b, true);
        assert!(m[2].abs() < 1e-12 || (m[2] - 360.0).abs() < 1e-12, "{m:?}");
        assert!(m[3].abs() < 1e-12 || (m[3] - 180.0).abs() < 1e-12, "{m:?}");
        // 20° of φd and 20° of φi the short way round, weighted by sin 30° and sin 40°.
        let d = distance(&a, &b, true);
        let w = 30f64.to_radians().sin().max(40f64.to_radians().sin());
        let want = ((20.0 * w).powi(2) + (20.0 * 30f64.to_radians().sin()).powi(2)).sqrt();
        assert!((d - want).abs() < 1e-9, "{d} vs {want}");
        let p = pose_at(&[30.0, 40.0, 50.0, 20.0], true);
        assert_eq!(p, Pose::new(30.0, 20.0, 40.0, 70.0));
    }
}
