//! An adaptive plan made to its end without a rig: the coarse plan, then each refinement pass
//! from a known BRDF at the nominal poses, the way the engine's pass loop (`engine::run`) makes
//! them from measured samples. For timing the planner (`benches/plan_scale.rs`) and testing it;
//! a capture's passes are the engine's.

use std::time::Instant;

use gonio_brdf::Brdf;

use super::Search;
use crate::plan::{AdaptiveSpec, PlanError, Planner, StrategySpec};
use crate::pose::Pose;
use crate::sample::Sample;

/// The poses of a dry run and where its wall time went.
#[derive(Clone, Debug)]
pub struct DryRun {
    /// Every pose in the order made: the coarse plan's, then each pass's.
    pub poses: Vec<Pose>,
    /// Poses per pass, the coarse one first.
    pub pass_sizes: Vec<usize>,
    /// Wall time of the coarse plan (`Planner::plan`: grid, filter, order, estimate), seconds.
    pub coarse_s: f64,
    /// Wall time of the refinement passes (`Planner::next_pass_by`: refine and order), seconds.
    pub passes_s: f64,
}

/// The adaptive plan `spec` on `planner`'s rig with every pose measured exactly as `truth`
/// gives it (nominal angles, no noise), its passes refined by `search`.
pub fn run(
    planner: &Planner,
    spec: &AdaptiveSpec,
    truth: &dyn Brdf,
    search: Search,
) -> Result<DryRun, PlanError> {
    let strategy = StrategySpec::Adaptive(spec.clone());
    let t0 = Instant::now();
    let coarse = planner.plan(&strategy)?;
    let coarse_s = t0.elapsed().as_secs_f64();
    let mut measured: Vec<Sample> = Vec::with_capacity(spec.budget as usize);
    let mut pass_sizes = vec![coarse.poses.len()];
    let measure = |measured: &mut Vec<Sample>, poses: &[Pose]| {
        for p in poses {
            measured.push(sample(measured.len(), p, truth));
        }
    };
    measure(&mut measured, &coarse.poses);
    let mut budget_left = (spec.budget as usize).saturating_sub(coarse.poses.len());
    let mut passes_left = spec.passes.saturating_sub(1);
    let t1 = Instant::now();
    while passes_left > 0 && budget_left > 0 {
        let fresh = planner.next_pass_by(&strategy, &measured, budget_left, search);
        if fresh.is_empty() {
            break;
        }
        measure(&mut measured, &fresh);
        pass_sizes.push(fresh.len());
        budget_left = budget_left.saturating_sub(fresh.len());
        passes_left -= 1;
    }
    Ok(DryRun {
        poses: measured.iter().map(|s| s.measured).collect(),
        pass_sizes,
        coarse_s,
        passes_s: t1.elapsed().as_secs_f64(),
    })
}

/// The sample of pose `p` (plan index `index`) measured exactly: `truth`'s value, no error.
pub fn sample(index: usize, p: &Pose, truth: &dyn Brdf) -> Sample {
    Sample {
        plan_index: index as u32,
        nominal: *p,
        measured: *p,
        brdf: truth.eval(p.wi(), p.wo()),
        std: [0.0; 3],
        flags: 0,
        rig_time_s: 0.0,
        budget: Default::default(),
    }
}
