//! The adaptive planner at scale (issue 19): its refinement through the bucket index gives
//! exactly the all-pairs reference's poses — dry runs of whole plans on three- and four-axis
//! rigs, and seeded sets of jittered measured poses with random values — a 100,000-pose plan
//! is made with every pose inside the rig's bounds and the refinement's spacing, and a budget
//! past the cap is refused naming the limit.

use gonio::config::RigConfig;
use gonio::plan::adaptive::{self, dry, metric, Search, MIN_SPACING_DEG};
use gonio::plan::bounds::{self, MAX_ADAPTIVE_BUDGET};
use gonio::plan::{AdaptiveSpec, GridSpec, Plan, Planner, StrategySpec};
use gonio::pose::Pose;
use gonio::sample::Sample;
use gonio::tradeoff::{spec_for_budget, StrategyKind};
use gonio_brdf::Material;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn adaptive_spec(budget: u32, planner: &Planner) -> AdaptiveSpec {
    match spec_for_budget(StrategyKind::Adaptive, budget, planner).unwrap() {
        StrategySpec::Adaptive(a) => a,
        other => panic!("not adaptive: {other:?}"),
    }
}

/// Whole adaptive plans, every pass refined both ways, are equal pose for pose (grid-regular
/// coarse poses: many neighbours at exactly equal distances, so ties are broken alike too).
#[test]
fn indexed_dry_runs_equal_the_all_pairs_reference() {
    let planner = Planner::new(&RigConfig::default_rig());
    for (budget, preset) in [(300, "red-plastic"), (1_000, "glossy-black"), (3_000, "red-plastic")]
    {
        let spec = adaptive_spec(budget, &planner);
        let truth = Material::preset(preset).unwrap();
        let new = dry::run(&planner, &spec, &truth, Search::Indexed).unwrap();
        let old = dry::run(&planner, &spec, &truth, Search::AllPairs).unwrap();
        assert!(new.pass_sizes.len() > 1, "{budget}: refined ({:?})", new.pass_sizes);
        assert_eq!(new.pass_sizes, old.pass_sizes, "{budget} {preset}");
        assert!(new.poses == old.poses, "{budget} {preset}: the plans differ");
    }
    // Anisotropic: φd and φi wrap; a brushed metal's values change with φi.
    let planner = Planner::new(&RigConfig::default_rig_four_axes());
    let coarse = GridSpec {
        theta_i_step_deg: 15.0,
        theta_o_step_deg: 15.0,
        phi_d_step_deg: 45.0,
        in_plane: false,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: Some(30.0),
    };
    let spec = AdaptiveSpec { coarse, budget: 2_500, passes: 4 };
    let truth = Material::preset("brushed-aluminium").unwrap();
    let new = dry::run(&planner, &spec, &truth, Search::Indexed).unwrap();
    let old = dry::run(&planner, &spec, &truth, Search::AllPairs).unwrap();
    assert!(new.pass_sizes.len() > 1, "anisotropic: refined ({:?})", new.pass_sizes);
    assert!(new.poses == old.poses, "anisotropic: the plans differ");
}

/// Measured poses as a rig returns them (each angle off by up to 0.4°, some measured twice
/// at the same angles, one with an angle that is not a number) with random values: one
/// refinement both ways, isotropic and anisotropic, over seeds.
#[test]
fn indexed_refinement_equals_the_all_pairs_reference_on_jittered_poses() {
    let three = Planner::new(&RigConfig::default_rig());
    let four = Planner::new(&RigConfig::default_rig_four_axes());
    for seed in 0..12u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(0x5CA1E + seed);
        let anisotropic = seed % 3 == 2;
        let planner = if anisotropic { &four } else { &three };
        let n = rng.random_range(50..1_200);
        let mut measured: Vec<Sample> = Vec::with_capacity(n + 1);
        while measured.len() < n {
            let pose = if measured.len() > 10 && rng.random_bool(0.05) {
                measured[rng.random_range(0..measured.len())].measured
            } else {
                // A grid node (θ every 5°, φi every 15°, φo every 10°), jittered.
                let mut angle = |max: f64, step: f64| {
                    (rng.random_range(0.0..max) / step).round() * step + rng.random_range(-0.4..0.4)
                };
                let (ti, to, po) = (angle(80.0, 5.0), angle(80.0, 5.0), angle(360.0, 10.0));
                let pi = if anisotropic { angle(180.0, 15.0) } else { 0.0 };
                Pose::new(ti, pi, to, po)
            };
            let v = (rng.random_range(-6.0..3.0f64)).exp();
            measured.push(sample(measured.len(), pose, [v, v * 0.9, v * 1.1]));
        }
        if seed % 4 == 1 {
            measured.push(sample(n, Pose::new(f64::NAN, 0.0, 30.0, 90.0), [1.0; 3]));
        }
        let count = rng.random_range(1..n);
        let k = &planner.kinematics;
        let new = adaptive::refine_by(Search::Indexed, &measured, count, k, anisotropic);
        let old = adaptive::refine_by(Search::AllPairs, &measured, count, k, anisotropic);
        assert!(!old.is_empty(), "seed {seed}: something to refine");
        assert!(new == old, "seed {seed} (n {n}, count {count}): the refinements differ");
    }
}

fn sample(i: usize, pose: Pose, brdf: [f64; 3]) -> Sample {
    Sample {
        plan_index: i as u32,
        nominal: pose,
        measured: pose,
        brdf,
        std: [0.0; 3],
        flags: 0,
        rig_time_s: 0.0,
        budget: Default::default(),
    }
}

/// A 100,000-pose adaptive plan (the cells study's largest budget) is made, and every pose is
/// a valid reachable pose, none repeats another, and each refined pose keeps the refinement's
/// spacing from every pose before it (checked by a sweep over θi, not the index).
#[test]
fn a_100k_adaptive_plan_is_made_inside_the_bounds() {
    let planner = Planner::new(&RigConfig::default_rig());
    let spec = adaptive_spec(100_000, &planner);
    let truth = Material::preset("red-plastic").unwrap();
    let run = dry::run(&planner, &spec, &truth, Search::Indexed).unwrap();
    let n = run.poses.len();
    assert!((95_000..=100_000).contains(&n), "{n} poses ({:?})", run.pass_sizes);
    for (i, p) in run.poses.iter().enumerate() {
        assert!(bounds::pose_problem(p).is_none(), "pose {i} {p:?}");
    }
    planner.check(&Plan::from_poses(run.poses.clone())).unwrap();
    assert_eq!(bounds::first_duplicate(&run.poses), None);
    let coarse = run.pass_sizes[0];
    let pts: Vec<metric::Point> = run.poses.iter().map(|p| metric::coords(p, false)).collect();
    let mut by_theta_i: Vec<usize> = (0..n).collect();
    by_theta_i.sort_by(|&a, &b| pts[a][0].total_cmp(&pts[b][0]));
    let mut pairs = 0usize;
    for (s, &a) in by_theta_i.iter().enumerate() {
        for &b in &by_theta_i[s + 1..] {
            if pts[b][0] - pts[a][0] >= MIN_SPACING_DEG {
                break;
            }
            if a.max(b) < coarse || (pts[b][1] - pts[a][1]).abs() >= MIN_SPACING_DEG {
                continue;
            }
            pairs += 1;
            // The refinement spaced the proposal's coordinates; these are recomputed from the
            // pose through its direction vectors, which moves them by rounding (~1e-13°).
            let d = metric::distance(&pts[a], &pts[b], false);
            assert!(d >= MIN_SPACING_DEG - 1e-9, "poses {a} and {b}: {d}°");
        }
    }
    assert!(pairs > 0, "the sweep compared close pairs");
}

/// The cap: the largest budget is accepted, one more is refused with the limit named and why.
#[test]
fn an_adaptive_budget_past_the_cap_names_the_limit() {
    let planner = Planner::new(&RigConfig::default_rig());
    let spec = |budget| AdaptiveSpec { budget, ..AdaptiveSpec::default() };
    assert!(adaptive::check(&spec(MAX_ADAPTIVE_BUDGET)).is_ok());
    let e = planner.plan(&StrategySpec::Adaptive(spec(MAX_ADAPTIVE_BUDGET + 1))).unwrap_err();
    let text = e.to_string();
    assert!(text.contains("budget"), "{text}");
    assert!(text.contains(&MAX_ADAPTIVE_BUDGET.to_string()), "{text}");
    assert!(text.contains(&(MAX_ADAPTIVE_BUDGET + 1).to_string()), "{text}");
    assert!(text.contains("a plan may hold"), "the error says why: {text}");
}
