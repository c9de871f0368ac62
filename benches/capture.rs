//! Capture speed (DESIGN.md §8, issue 5): a 1,000-pose capture on the in-process simulated rig
//! (paused clock) — its rig time against the plan's motion-limited lower bound (Σ slowest-axis
//! trapezoid + settle + exposure), the controller's overhead in %, where the rest of the rig
//! time goes, and wall time against rig time. The same plan is then captured again with the
//! store's `Durability::ProcessCrash` (synchronous=NORMAL: no fsync per commit), so that one run
//! shows what the default's fsync per pose costs, and where each capture's wall time went (the
//! engine's timers around its steps, `Summary::wall`). Printed once as a table; then criterion
//! times the wall clock of a 100-pose capture.
//!
//! `cargo bench --features bench --bench capture` (add `-- --quick` for a shorter criterion run;
//! `target/release/deps/capture-* --bench nomatch` prints the table alone).

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, JobControl, Summary};
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::rig::Rig;
use gonio::store::Durability;

/// The first `n` reachable poses of a dense full grid, ordered and estimated by the planner.
fn plan_of(config: &RigConfig, n: usize) -> Plan {
    let planner = Planner::new(config);
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 5.0,
        theta_o_step_deg: 5.0,
        phi_d_step_deg: 30.0,
        in_plane: false,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    });
    let (candidates, _) = planner.candidates(&spec).expect("grid");
    let reachable: Vec<_> =
        candidates.into_iter().filter(|p| planner.kinematics.check(p).is_ok()).take(n).collect();
    assert_eq!(reachable.len(), n, "grid too small");
    planner.plan_poses(StrategySpec::Poses, reachable).expect("plan")
}

/// One capture on a fresh simulated rig under a paused clock, its run file in a temporary
/// directory (the system's, on this disk) written with `durability`; the summary and the wall
/// time.
fn run(config: &RigConfig, plan: &Plan, durability: Durability) -> (Summary, f64) {
    let dir = tempfile::tempdir().expect("tempdir");
    let job = CaptureJob {
        plan: plan.clone(),
        out: dir.path().join("run.gonio"),
        label: "red-plastic".into(),
        resume: false,
        durability,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .expect("runtime");
    let t0 = Instant::now();
    let summary = rt.block_on(async {
        let mut rig = Rig::open(config).await.expect("rig");
        let (tx, _rx) = tokio::sync::broadcast::channel(16);
        capture(&mut rig, &job, &JobControl::new(), &tx).await.expect("capture")
    });
    (summary, t0.elapsed().as_secs_f64())
}

fn study(config: &RigConfig) {
    let plan = plan_of(config, 1000);
    let est = plan.estimate.clone().expect("estimate");
    let (s, wall) = run(config, &plan, Durability::default());
    let n = s.done as f64;
    let setup_s = s.rig_time_s - s.motion_s - s.measure_s;
    let motion_bound = est.travel_s + est.settle_s;
    let actual_bound = motion_bound + s.exposure_s;
    let over = |x: f64, of: f64| format!("{:+.2} %", 100.0 * (x - of) / of);
    let row = |what: &str, secs: f64, note: String| println!("  {what:<48} {secs:>8.1} s  {note}");
    println!("capture of {} poses, default simulated rig (red-plastic, noise on)", s.done);
    let model = &est.exposure_model;
    row(
        "plan lower bound: travel + settle + exposure",
        est.lower_bound_s,
        format!(
            "= {:.1} + {:.1} + {:.1} ({} frames × {} ms per pose)",
            est.travel_s,
            est.settle_s,
            est.exposure_s,
            model.frames_per_pose,
            1e3 * model.mean_exposure_s
        ),
    );
    row(
        "plan estimate (all of a fresh run)",
        est.total_s,
        format!(
            "+ readout {:.1}, darks {:.1}, light {:.1}, bus {:.1}, white {:.1}, bring-up {:.2}, \
             − {:.1} under the next move",
            est.camera_overhead_s,
            est.dark_s,
            est.light_s,
            est.bus_s,
            est.calibration_s,
            est.bring_up_s,
            est.overlap_s
        ),
    );
    row(
        "rig time of the capture",
        s.rig_time_s,
        format!(
            "{} over the bound, estimate {} off",
            over(s.rig_time_s, est.lower_bound_s),
            over(est.total_s, s.rig_time_s)
        ),
    );
    row("  bring-up + white calibration", setup_s, String::new());
    row(
        "  moving + settling",
        s.motion_s,
        format!(
            "{} over travel + settle ({:.2} polls per move, {:.1} ms per move)",
            over(s.motion_s, motion_bound),
            s.polls as f64 / n,
            1e3 * (s.motion_s - motion_bound) / n
        ),
    );
    row("  measuring", s.measure_s, String::new());
    row(
        "    shutter open (Σ exposures)",
        s.exposure_s,
        format!(
            "{} lit frames ({:.2} per pose), {} dark",
            s.frames,
            s.frames as f64 / n,
            s.dark_frames
        ),
    );
    row(
        "    readout, light, bus (beside the moves)",
        s.measure_s - s.exposure_s,
        "the last frame of a pose reads out during the next move".into(),
    );
    row(
        "bound with the actual exposures",
        actual_bound,
        format!("controller + camera overhead {}", over(s.rig_time_s, actual_bound)),
    );
    println!(
        "  bus: {} transactions ({:.2} per pose), {} retries",
        s.bus.transactions,
        s.bus.transactions as f64 / n,
        s.retries
    );
    println!(
        "  wall time {wall:.2} s for {:.0} s of rig time: {:.0}× real time ({:.2} ms per pose)",
        s.rig_time_s,
        s.rig_time_s / wall,
        1e3 * wall / n
    );
    wall_split(&s, wall, Durability::default());
    let (r, relaxed) = run(config, &plan, Durability::ProcessCrash);
    println!(
        "  the same plan again, durability {:?} (synchronous={}): wall time {relaxed:.2} s for \
         {:.0} s of rig time: {:.0}× real time ({:.2} ms per pose)",
        Durability::ProcessCrash,
        Durability::ProcessCrash.synchronous(),
        r.rig_time_s,
        r.rig_time_s / relaxed,
        1e3 * relaxed / r.done as f64
    );
    wall_split(&r, relaxed, Durability::ProcessCrash);
    println!(
        "  fsync cost per pose (synchronous=FULL − NORMAL): {:.3} ms of wall time, {:.3} ms of \
         it in the store's commits",
        1e3 * (wall / n - relaxed / r.done as f64),
        1e3 * (s.wall.store_s / n - r.wall.store_s / r.done as f64)
    );
}

/// Where one capture's wall time went, ms per pose, by the engine's timers (`Summary::wall`).
fn wall_split(s: &Summary, wall: f64, durability: Durability) {
    let w = &s.wall;
    let per_pose = |x: f64| 1e3 * x / s.done as f64;
    let rest = wall - w.motion_s - w.measure_s - w.value_s - w.store_s;
    println!(
        "    wall ms per pose, {durability:?}: moves {:.3} (bus + simulated servos), brackets \
         {:.3} (light, frames: the simulator renders them, darks, merge), values {:.3} \
         (calibration, budget), store {:.3} (commits), rest {:.3} (bring-up, white, loop)",
        per_pose(w.motion_s),
        per_pose(w.measure_s),
        per_pose(w.value_s),
        per_pose(w.store_s),
        per_pose(rest)
    );
}

fn bench(c: &mut Criterion) {
    let config = RigConfig::default_rig();
    study(&config);
    let plan = plan_of(&config, 100);
    let mut g = c.benchmark_group("capture");
    g.sample_size(10);
    g.bench_function("100_poses_wall", |b| {
        b.iter(|| black_box(run(&config, &plan, Durability::default())))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
