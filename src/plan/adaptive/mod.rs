//! The adaptive strategy's refinement: after a pass, propose poses midway between neighbouring
//! measured poses whose values differ most (in log f, isotropic coordinates θi, θo, φd — with φi
//! for an anisotropic plan: `metric`), skipping unreachable ones and ones too close to a pose
//! already taken; neighbours and spacing through a bucket index (`index`), exactly as comparing
//! every pair would find them. The coarse pass is a grid (`grid`); ordering and the pass loop's
//! bookkeeping are `plan`'s and the engine's.

pub mod dry;
mod index;
pub mod metric;

use super::bounds::{check_u32, BUDGET_LIMIT_WHY, MAX_ADAPTIVE_BUDGET, MAX_ADAPTIVE_PASSES};
use super::spec::AdaptiveSpec;
use super::PlanError;
use crate::kinematics::Kinematics;
use crate::pose::Pose;
use crate::sample::Sample;
use index::Index;
use metric::{coords, distance, midpoint, pose_at, Point};

/// Neighbours per measured pose whose midpoints are candidates.
const NEIGHBOURS: usize = 6;
/// Proposals closer than this (degrees, in the refinement metric) to a taken pose are dropped.
pub const MIN_SPACING_DEG: f64 = 1.0;
/// Values below this (1/sr) count as this in the log.
const FLOOR: f64 = 1e-6;

/// The spec's budget (1…`MAX_ADAPTIVE_BUDGET` poses) and passes (1…`MAX_ADAPTIVE_PASSES`)
/// in range; the coarse grid is checked by `grid`.
pub fn check(spec: &AdaptiveSpec) -> Result<(), PlanError> {
    if spec.budget > MAX_ADAPTIVE_BUDGET {
        return Err(PlanError::BadSpec {
            field: "budget".into(),
            message: format!(
                "must be 1…{MAX_ADAPTIVE_BUDGET}, got {}: {BUDGET_LIMIT_WHY}",
                spec.budget
            ),
        });
    }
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

/// ln of the mean of the channels, floored.
fn log_value(s: &Sample) -> Option<f64> {
    let m = s.brdf.iter().sum::<f64>() / 3.0;
    m.is_finite().then(|| m.max(FLOOR).ln())
}

/// How refinement finds each measured pose's neighbours and a proposal's nearest taken pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Search {
    /// A bucket grid over the metric space (`index`): about n log n; what the planner uses.
    Indexed,
    /// Every pair, O(n²): the algorithm before the index, kept as the reference the index is
    /// tested against (`tests/it/plan_scale.rs`) and the baseline `benches/plan_scale.rs` times.
    AllPairs,
}

/// Up to `count` new reachable poses where the measured values change fastest: at φi = 0
/// for an isotropic plan, anywhere in (θi, θo, φd, φi) for an `anisotropic` one.
pub fn refine(
    measured: &[Sample],
    count: usize,
    kinematics: &Kinematics,
    anisotropic: bool,
) -> Vec<Pose> {
    refine_by(Search::Indexed, measured, count, kinematics, anisotropic)
}

/// [`refine`] with the neighbour search `search`: the same poses either way.
pub fn refine_by(
    search: Search,
    measured: &[Sample],
    count: usize,
    kinematics: &Kinematics,
    anisotropic: bool,
) -> Vec<Pose> {
    let (xs, values): (Vec<Point>, Vec<f64>) = measured
        .iter()
        .filter_map(|s| log_value(s).map(|v| (coords(&s.measured, anisotropic), v)))
        .unzip();
    if count == 0 || xs.len() < 2 {
        return Vec::new();
    }
    match search {
        Search::Indexed => {
            let space = Indexed { index: Index::new(&xs, anisotropic), radius: 0.0 };
            propose(space, &values, count, kinematics, anisotropic)
        }
        Search::AllPairs => {
            propose(AllPairs { points: xs, anisotropic }, &values, count, kinematics, anisotropic)
        }
    }
}

/// The measured points and the poses taken so far, as refinement asks about them.
trait Space {
    /// Measured point `i`.
    fn point(&self, i: usize) -> Point;
    /// The [`NEIGHBOURS`] measured points nearest to point `i` that are at least
    /// 2 · [`MIN_SPACING_DEG`] away, nearest first (equal distances: lower index first).
    fn nearest(&mut self, i: usize) -> Vec<usize>;
    /// Some taken point (measured or proposed) is closer than [`MIN_SPACING_DEG`] to `m`.
    fn crowded(&self, m: &Point) -> bool;
    /// Adds `m` to the taken points.
    fn take(&mut self, m: Point);
}

/// Midpoints of the edges to each point's nearest neighbours, steepest change of log f first,
/// skipping ones too close to a taken pose or unreachable, until `count`.
fn propose(
    mut space: impl Space,
    values: &[f64],
    count: usize,
    kinematics: &Kinematics,
    anisotropic: bool,
) -> Vec<Pose> {
    // Edges to each point's nearest neighbours, scored by the change of log f across them.
    let mut edges: Vec<(f64, usize, usize)> = Vec::new();
    for (i, vi) in values.iter().enumerate() {
        for j in space.nearest(i) {
            edges.push(((vi - values[j]).abs(), i.min(j), i.max(j)));
        }
    }
    // Both ends may list an edge; equal edges have equal scores and sort next to each other.
    edges.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    edges.dedup_by(|a, b| a.1 == b.1 && a.2 == b.2);
    let mut out = Vec::new();
    for &(_, i, j) in &edges {
        if out.len() >= count {
            break;
        }
        let m = midpoint(&space.point(i), &space.point(j), anisotropic);
        if space.crowded(&m) {
            continue;
        }
        let pose = pose_at(&m, anisotropic);
        if kinematics.check(&pose).is_err() {
            continue;
        }
        space.take(m);
        out.push(pose);
    }
    out
}

/// The measured points and taken ones in the index.
struct Indexed {
    index: Index,
    /// Where the next neighbour search starts (the last one's k-th distance).
    radius: f64,
}

impl Space for Indexed {
    fn point(&self, i: usize) -> Point {
        *self.index.point(i)
    }

    fn nearest(&mut self, i: usize) -> Vec<usize> {
        let min_d = 2.0 * MIN_SPACING_DEG;
        self.index.nearest(i, NEIGHBOURS, min_d, &mut self.radius)
    }

    fn crowded(&self, m: &Point) -> bool {
        self.index.any_within(m, MIN_SPACING_DEG)
    }

    fn take(&mut self, m: Point) {
        self.index.insert(m);
    }
}

/// The measured points and taken ones in a list, compared with every one.
struct AllPairs {
    points: Vec<Point>,
    anisotropic: bool,
}

impl Space for AllPairs {
    fn point(&self, i: usize) -> Point {
        self.points[i]
    }

    fn nearest(&mut self, i: usize) -> Vec<usize> {
        let xi = &self.points[i];
        let mut near: Vec<(f64, usize)> = self
            .points
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(j, xj)| (distance(xi, xj, self.anisotropic), j))
            .filter(|&(d, _)| d >= 2.0 * MIN_SPACING_DEG)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        near.iter().take(NEIGHBOURS).map(|&(_, j)| j).collect()
    }

    fn crowded(&self, m: &Point) -> bool {
        self.points.iter().any(|t| distance(t, m, self.anisotropic) < MIN_SPACING_DEG)
    }

    fn take(&mut self, m: Point) {
        self.points.push(m);
    }
}
