//! Adaptive planning time against its budget (issue 19: the cells study's adaptive budgets):
//! a whole adaptive plan — the coarse plan, then its refinement passes from red-plastic's
//! values at the nominal poses (`plan::adaptive::dry`) — at 3,000, 10,000, 20,000 and 100,000
//! poses on the cells study's rig (default rig, 40 mm sample, camera at 200 mm), its passes
//! refined with the bucket index and with every pair (the algorithm before it), both in this
//! run; prints the table with their ratio and whether the plans are equal pose for pose. Then
//! criterion times one refinement pass (`adaptive::refine_by`) of the 20,000-pose plan both
//! ways. `PLAN_SCALE_BUDGETS=3000,…` sets the budgets; `PLAN_SCALE_ALL_PAIRS_MAX` (default
//! 100000) skips the all-pairs runs above it.

use criterion::{criterion_group, criterion_main, Criterion};
use gonio::config::RigConfig;
use gonio::plan::adaptive::{self, dry, Search};
use gonio::plan::{AdaptiveSpec, Planner, StrategySpec};
use gonio::sample::Sample;
use gonio::tradeoff::budget::spec_for_budget;
use gonio::tradeoff::StrategyKind;
use gonio_brdf::Material;
use std::hint::black_box;

const BUDGETS: [u32; 4] = [3_000, 10_000, 20_000, 100_000];

/// A whole-number setting from the environment.
fn env_numbers(name: &str) -> Option<Vec<u32>> {
    let v = std::env::var(name).ok()?;
    v.split(',').map(|x| x.trim().parse().ok()).collect()
}

fn planner() -> Planner {
    let mut c = RigConfig::default_rig();
    c.sample.size_mm = 40.0;
    c.camera.distance_mm = 200.0;
    Planner::new(&c)
}

fn spec(budget: u32, planner: &Planner) -> AdaptiveSpec {
    match spec_for_budget(StrategyKind::Adaptive, budget, planner).expect("adaptive spec") {
        StrategySpec::Adaptive(a) => a,
        other => panic!("not adaptive: {other:?}"),
    }
}

fn table(planner: &Planner, truth: &Material) {
    let budgets = env_numbers("PLAN_SCALE_BUDGETS").unwrap_or(BUDGETS.to_vec());
    let all_pairs_max =
        env_numbers("PLAN_SCALE_ALL_PAIRS_MAX").and_then(|v| v.first().copied()).unwrap_or(100_000);
    eprintln!(
        "{:>8} {:>7} {:>22} {:>9} {:>10} {:>12} {:>8} {:>6}",
        "budget", "poses", "passes", "coarse s", "indexed s", "all pairs s", "ratio", "equal"
    );
    for budget in budgets {
        let a = spec(budget, planner);
        let new = dry::run(planner, &a, truth, Search::Indexed).expect("indexed dry run");
        let old = (budget <= all_pairs_max)
            .then(|| dry::run(planner, &a, truth, Search::AllPairs).expect("all-pairs dry run"));
        let (old_s, ratio, equal) = match &old {
            Some(o) => (
                format!("{:.3}", o.passes_s),
                format!("{:.1}×", o.passes_s / new.passes_s),
                (o.poses == new.poses).to_string(),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        let passes = new.pass_sizes.iter().map(|n| n.to_string()).collect::<Vec<_>>().join("+");
        eprintln!(
            "{budget:>8} {:>7} {passes:>22} {:>9.3} {:>10.3} {old_s:>12} {ratio:>8} {equal:>6}",
            new.poses.len(),
            new.coarse_s,
            new.passes_s
        );
    }
    eprintln!(
        "passes s: the refinement passes (refine + order of each pass); coarse s: the coarse \
         plan (grid, order, estimate), the same either way; ratio: all pairs / indexed"
    );
}

fn bench(c: &mut Criterion) {
    let planner = planner();
    let truth = Material::preset("red-plastic").expect("preset");
    table(&planner, &truth);

    // The last pass's input of the 20,000-pose plan: everything but that pass measured.
    let a = spec(20_000, &planner);
    let run = dry::run(&planner, &a, &truth, Search::Indexed).expect("dry run");
    let before_last: usize = run.pass_sizes.iter().rev().skip(1).sum();
    let measured: Vec<Sample> = run.poses[..before_last]
        .iter()
        .enumerate()
        .map(|(i, p)| dry::sample(i, p, &truth))
        .collect();
    let count = run.pass_sizes.last().copied().unwrap_or(0);
    let mut g = c.benchmark_group(format!("refine_20k_last_pass_{}_measured", measured.len()));
    g.sample_size(10);
    for (name, search) in [("indexed", Search::Indexed), ("all_pairs", Search::AllPairs)] {
        g.bench_function(name, |b| {
            b.iter(|| {
                black_box(adaptive::refine_by(
                    search,
                    black_box(&measured),
                    count,
                    &planner.kinematics,
                    false,
                ))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
