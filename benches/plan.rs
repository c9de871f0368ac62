//! Planner speed and ordering quality on the default rig (DESIGN.md §8, issue 6): prints the
//! ordering study (move time in strategy order vs optimized, a lower bound, the estimate, the
//! planner's wall time) for grid and rusinkiewicz at about 500, 2,000 and 10,000 poses, then
//! times `Planner::plan` for the 10,000-pose plans (goal: under 2 s).

use criterion::{criterion_group, criterion_main, Criterion};
use gonio::config::RigConfig;
use gonio::plan::{study, Planner};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let planner = Planner::new(&RigConfig::default_rig());
    let specs = study::study_specs();
    let rows = study::run(&planner, &specs).expect("study plans");
    eprintln!("{}", study::StudyTable(&rows));

    let mut g = c.benchmark_group("plan_10k");
    g.sample_size(10);
    for (spec, row) in specs.iter().zip(&rows).filter(|(_, r)| r.poses > 5_000) {
        let name = format!("{}_{}_poses", spec.name(), row.poses);
        g.bench_function(name, |b| b.iter(|| black_box(planner.plan(black_box(spec)).unwrap())));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
