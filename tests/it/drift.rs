//! Issue 15 point 3: lamp drift and sentinel poses, on the in-process simulated rig (paused
//! clock). The acceptance: with `light_drift` 2 %/h and a sentinel every 20 poses the corrected
//! run's error against the simulator's truth is within 1.2× that of a drift-free run; without
//! sentinels the report says the drift is uncorrected (and its error is then clearly worse, so
//! the comparison can fail); the within-3σ shares are printed for both. Also: the estimate
//! counts the sentinels, resume continues the series, `drift.png` is drawn, the side table
//! keeps what it is given.
//!
//! The rig settles 20 s after every move (a slow, heavy rig): the run then lasts long enough in
//! rig time for a 2 %/h drift to be several times the samples' noise, at no cost in wall time
//! (the clock is paused). The patch is 5 mm, as in `capture_e2e`, so that the patch model's
//! bias at the V-cavity kink stays under the noise.

use gonio::accuracy::{sample_error_calibrated, SampleError};
use gonio::config::{RigConfig, SentinelEvery};
use gonio::engine::{capture, CaptureJob, Event, JobControl, Summary};
use gonio::measure::Calibration;
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::pose::Pose;
use gonio::sample::Sample;
use gonio::store::{drift, RunStore, Sentinel};
use gonio_brdf::Material;

fn slow_rig() -> RigConfig {
    let mut c = RigConfig::default_rig();
    c.sample.size_mm = 5.0;
    for a in &mut c.axes {
        a.settle_ms = 20_000.0;
    }
    c
}

fn grid() -> StrategySpec {
    StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 15.0,
        theta_o_step_deg: 10.0,
        phi_d_step_deg: 180.0,
        in_plane: true,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    })
}

fn drifting(mut c: RigConfig, sentinels: bool) -> RigConfig {
    c.sim.light_drift.rate_pct_per_h = 2.0;
    if sentinels {
        c.capture.sentinel_every = Some(SentinelEvery::Poses(20));
    }
    c
}

struct Run {
    summary: Summary,
    samples: Vec<Sample>,
    raw: Vec<Sample>,
    series: Vec<Sentinel>,
    corrections: Vec<drift::Correction>,
    calibration: Calibration,
    estimate_s: f64,
    sentinel_events: usize,
}

async fn run(config: &RigConfig, plan: &Plan, dir: &std::path::Path, name: &str) -> Run {
    let mut rig = gonio::rig::Rig::open(config).await.unwrap();
    let job = CaptureJob {
        plan: plan.clone(),
        out: dir.join(name),
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, mut rx) = tokio::sync::broadcast::channel(8192);
    let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(summary.outcome, "completed");
    let mut sentinel_events = 0;
    while let Ok(e) = rx.try_recv() {
        sentinel_events += usize::from(matches!(e, Event::Sentinel { .. }));
    }
    let store = RunStore::open(&job.out).unwrap();
    let estimate_s = Planner::new(config).plan(&grid()).unwrap().estimate.unwrap().total_s;
    Run {
        samples: store.samples().unwrap(),
        raw: store.samples_raw().unwrap(),
        series: store.sentinels().unwrap(),
        corrections: store.drift_corrections().unwrap(),
        calibration: store.calibration().unwrap().unwrap(),
        summary,
        estimate_s,
        sentinel_events,
    }
}

fn error(r: &Run, samples: &[Sample]) -> SampleError {
    let truth = Material::preset("red-plastic").unwrap();
    sample_error_calibrated(samples, &truth, r.calibration.scale_std_rel())
}

/// The samples with the drift correction's residual folded into `std` (what the uncertainty
/// budget's `drift` component will carry).
fn with_residual(r: &Run) -> Vec<Sample> {
    let k = drift::correct(&r.raw, &r.series);
    assert_eq!(k, r.corrections, "RunStore::drift_corrections is drift::correct of the run");
    r.samples
        .iter()
        .zip(k)
        .map(|(s, k)| {
            let mut s = s.clone();
            for c in 0..3 {
                s.std[c] = s.std[c].hypot(k.residual[c]);
            }
            s
        })
        .collect()
}

#[tokio::test(start_paused = true)]
async fn sentinels_every_20_poses_bring_a_2_percent_per_hour_drift_within_1_2x_of_none() {
    let dir = tempfile::tempdir().unwrap();
    let base = slow_rig();
    let plan = Planner::new(&base).plan(&grid()).unwrap();
    assert!(plan.poses.len() >= 50, "plan too small: {}", plan.poses.len());
    // The drift-free and the corrected run on three seeds each (one run's error carries its
    // calibration's and first sentinel's common scale errors: a single pair is a coin toss
    // at the 10 % level), pooled; the uncorrected run on the first seed.
    let (mut pooled_free, mut pooled_corr, mut runs) = ((0.0, 0), (0.0, 0), Vec::new());
    let mut per_seed = Vec::new();
    for seed in 1..=3 {
        let mut config = base.clone();
        config.sim.seed = seed;
        let free = run(&config, &plan, dir.path(), &format!("free{seed}.gonio")).await;
        let corr =
            run(&drifting(config, true), &plan, dir.path(), &format!("corr{seed}.gonio")).await;
        let (e_free, e_corr) = (error(&free, &free.samples), error(&corr, &corr.samples));
        eprintln!(
            "seed {seed}: rms relative error drift-free {:.4} %, corrected {:.4} % ({:.2}×)",
            100.0 * e_free.rms_relative,
            100.0 * e_corr.rms_relative,
            e_corr.rms_relative / e_free.rms_relative
        );
        // Each seed's corrected run within 1.2× of its drift-free one (measured with 16 brackets
        // per sentinel: 0.97×, 1.05×, 1.14×; with 8: 1.01×, 1.06×, 1.24×).
        per_seed.push((seed, e_corr.rms_relative / e_free.rms_relative));
        for (pool, e) in [(&mut pooled_free, e_free), (&mut pooled_corr, e_corr)] {
            pool.0 += e.rms_relative.powi(2) * e.values as f64;
            pool.1 += e.values;
        }
        runs.push((free, corr));
    }
    let (free, corrected) = runs.swap_remove(0);
    let uncorrected = run(&drifting(base.clone(), false), &plan, dir.path(), "unc.gonio").await;
    let pooled = |p: (f64, usize)| (p.0 / p.1 as f64).sqrt();
    let (rms_free, rms_corr) = (pooled(pooled_free), pooled(pooled_corr));

    let (e_free, e_corr, e_unc) = (
        error(&free, &free.samples),
        error(&corrected, &corrected.samples),
        error(&uncorrected, &uncorrected.samples),
    );
    let e_corr_budget = error(&corrected, &with_residual(&corrected));
    let hours = corrected.summary.rig_time_s / 3600.0;
    eprintln!(
        "drift 2 %/h over {hours:.2} h, {} poses, {} sentinels (report: {})",
        plan.poses.len(),
        corrected.series.len(),
        corrected.summary.drift
    );
    eprintln!(
        "rms relative error, 3 seeds pooled: drift-free {:.4} %, corrected {:.4} % ({:.2}×); \
         seed 1 uncorrected {:.4} % ({:.2}× its drift-free)",
        100.0 * rms_free,
        100.0 * rms_corr,
        rms_corr / rms_free,
        100.0 * e_unc.rms_relative,
        e_unc.rms_relative / e_free.rms_relative,
    );
    eprintln!(
        "within 3σ (seed 1): drift-free {:.1} %, corrected {:.1} % (σ ⊕ drift residual: {:.1} %), \
         uncorrected {:.1} %",
        100.0 * e_free.within_3_sigma,
        100.0 * e_corr.within_3_sigma,
        100.0 * e_corr_budget.within_3_sigma,
        100.0 * e_unc.within_3_sigma
    );
    assert!(rms_corr <= 1.2 * rms_free, "corrected {rms_corr} vs drift-free {rms_free}");
    assert!(
        per_seed.iter().all(|(_, r)| *r <= 1.2),
        "corrected / drift-free per seed: {per_seed:?}"
    );
    // The drift matters at this length: uncorrected, the error is well beyond 1.2×.
    assert!(
        e_unc.rms_relative > 1.5 * e_free.rms_relative,
        "uncorrected {e_unc:?} vs drift-free {e_free:?}"
    );

    // The report: corrected with the sentinels' count, or uncorrected; the raw values kept.
    let n_sentinels = plan.poses.len().div_ceil(20) + 1;
    assert_eq!(corrected.series.len(), n_sentinels);
    assert_eq!(corrected.sentinel_events, n_sentinels);
    assert!(corrected.summary.drift.corrected());
    let line = corrected.summary.drift_line();
    assert!(line.contains(&format!("corrected by {n_sentinels} sentinels")), "{line}");
    // A 2 %/h lamp over the run: the last sentinel's ratio is 1 + 2 %/h × its time after the
    // first (to within the sentinels' noise).
    let (first, last) = (&corrected.series[0], corrected.series.last().unwrap());
    let want = (last.rig_time_s - first.rig_time_s) / 3600.0 * 0.02;
    let got = corrected.summary.drift.largest_change;
    assert!((got - want).abs() < 0.1 * want, "largest change {got} vs {want}");
    let line = uncorrected.summary.drift_line();
    assert!(line.contains("uncorrected") && line.contains("no sentinel"), "{line}");
    assert!(!free.summary.drift.corrected() && uncorrected.series.is_empty());
    for (s, r) in corrected.samples.iter().zip(&corrected.raw) {
        assert_eq!((s.plan_index, s.rig_time_s), (r.plan_index, r.rig_time_s));
        assert!(s.brdf[1] < r.brdf[1], "a brightening lamp: corrected values are lower");
    }
    assert_eq!(free.samples, free.raw, "no sentinels: samples() is the stored rows");

    // The estimate counts the sentinel visits and stays within its 2 % of rig time.
    for (what, r) in [("drift-free", &free), ("with sentinels", &corrected)] {
        let (est, rig) = (r.estimate_s, r.summary.rig_time_s);
        eprintln!(
            "estimate {what}: {est:.1} s vs rig {rig:.1} s ({:+.2} %)",
            100.0 * (est - rig) / rig
        );
        assert!(((est - rig) / rig).abs() < 0.02, "{what}: estimate {est:.1} s vs rig {rig:.1} s");
    }
    assert!(corrected.estimate_s > free.estimate_s);
}

fn small_plan(config: &RigConfig) -> Plan {
    Planner::new(config)
        .plan(&StrategySpec::Grid(GridSpec {
            theta_i_step_deg: 30.0,
            theta_o_step_deg: 20.0,
            phi_d_step_deg: 180.0,
            in_plane: true,
            theta_max_deg: Some(60.0),
            phi_i_step_deg: None,
        }))
        .unwrap()
}

#[tokio::test(start_paused = true)]
async fn a_resumed_run_continues_the_series_and_draws_drift_png() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = drifting(RigConfig::default_rig(), true);
    config.capture.sentinel_every = Some(SentinelEvery::Poses(3));
    let plan = small_plan(&config);
    assert!(plan.poses.len() >= 8, "{}", plan.poses.len());
    let out = dir.path().join("run.gonio");
    let job = |resume| CaptureJob {
        plan: plan.clone(),
        out: out.clone(),
        label: "x".into(),
        resume,
        durability: gonio::store::Durability::PowerLoss,
    };

    // First session: aborted after the fourth sample.
    let mut rig = gonio::rig::Rig::open(&config).await.unwrap();
    let control = JobControl::new();
    let (tx, mut rx) = tokio::sync::broadcast::channel(4096);
    let c = control.clone();
    let stopper = tokio::spawn(async move {
        let mut n = 0;
        while let Ok(e) = rx.recv().await {
            n += usize::from(matches!(e, Event::Sample(_)));
            if n == 4 {
                c.abort();
            }
        }
    });
    let s = capture(&mut rig, &job(false), &control, &tx).await.unwrap();
    drop(tx);
    stopper.await.unwrap();
    assert_eq!((s.outcome.as_str(), s.done), ("aborted", 4));
    let before = RunStore::open(&out).unwrap().sentinels().unwrap();
    assert_eq!(before.len(), 2, "after calibration and after 3 poses; none closing an abort");
    drop(rig);

    // Resumed on a fresh rig: a new session continues the sequence, then closes it.
    let mut rig = gonio::rig::Rig::open(&config).await.unwrap();
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let s = capture(&mut rig, &job(true), &JobControl::new(), &tx).await.unwrap();
    assert_eq!((s.outcome.as_str(), s.done), ("completed", plan.poses.len()));
    let store = RunStore::open(&out).unwrap();
    let series = store.sentinels().unwrap();
    let seqs: Vec<u32> = series.iter().map(|x| x.seq).collect();
    assert_eq!(seqs, (0..series.len() as u32).collect::<Vec<_>>());
    assert_eq!(&series[..2], &before[..]);
    assert!(series[2..].iter().all(|x| x.session == 1) && series[2].after_poses == 4);
    assert!(series.windows(2).all(|w| w[0].rig_time_s < w[1].rig_time_s), "one clock");
    let events = store.events().unwrap();
    assert_eq!(events.iter().filter(|e| e.kind == "sentinel").count(), series.len());
    assert!(s.drift.corrected());

    let samples = store.samples().unwrap();
    let made =
        gonio::chart::run_charts(&samples, &series, None, &dir.path().join("charts")).unwrap();
    assert!(made.written.iter().any(|p| p.ends_with("drift.png")), "{made:?}");
    let made = gonio::chart::run_charts(&samples, &[], None, &dir.path().join("c2")).unwrap();
    assert!(made.skipped.iter().any(|(n, why)| n == "drift" && why.contains("sentinel")));
}

#[test]
fn the_sentinel_table_keeps_what_it_is_given_and_refuses_repeats() {
    let dir = tempfile::tempdir().unwrap();
    let info = gonio::store::RunInfo {
        material_label: "x".into(),
        config_toml: String::new(),
        plan_json: "{}".into(),
        plan_poses: vec![Pose::new(10.0, 0.0, 20.0, 180.0)],
    };
    let store = RunStore::create(dir.path().join("r.gonio"), &info).unwrap();
    assert!(store.sentinels().unwrap().is_empty());
    let p = Pose::new(40.0, 0.0, 20.0, 0.0);
    let s = Sentinel {
        seq: 0,
        session: 0,
        rig_time_s: 12.5,
        after_poses: 0,
        nominal: p,
        measured: Pose::new(40.01, 0.0, 19.99, 0.0),
        value: [0.11, 0.05, 0.03],
        std: [1e-4, 2e-4, 3e-4],
        flags: 0,
    };
    store.commit_sentinel(&s).unwrap();
    let e = store.commit_sentinel(&s).unwrap_err().to_string();
    assert!(e.contains("sentinel 0") && e.contains("sequence"), "{e}");
    let bad = Sentinel { seq: 1, rig_time_s: f64::NAN, ..s.clone() };
    assert!(store.commit_sentinel(&bad).unwrap_err().to_string().contains("finite"));
    drop(store);
    assert_eq!(RunStore::open(dir.path().join("r.gonio")).unwrap().sentinels().unwrap(), vec![s]);
}

#[tokio::test(start_paused = true)]
async fn sentinels_every_so_many_minutes_follow_rig_time_and_an_unreachable_one_moves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = RigConfig::default_rig();
    config.capture.sentinel_every = Some(SentinelEvery::Minutes(0.2));
    let plan = small_plan(&config);
    let estimate = plan.estimate.clone().unwrap();
    let out = dir.path().join("run.gonio");
    let job = CaptureJob {
        plan: plan.clone(),
        out: out.clone(),
        label: "x".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let mut rig = gonio::rig::Rig::open(&config).await.unwrap();
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let s = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(s.outcome, "completed");
    let store = RunStore::open(&out).unwrap();
    let (series, samples) = (store.sentinels().unwrap(), store.samples_raw().unwrap());
    // Each sentinel but the closing one follows the first sample committed ≥ 12 s after the
    // sentinel before (the schedule is checked before every pose, at the last commit's time).
    for w in series.windows(2).take(series.len().saturating_sub(2)) {
        let between: Vec<f64> = samples
            .iter()
            .map(|x| x.rig_time_s)
            .filter(|&t| t > w[0].rig_time_s && t < w[1].rig_time_s)
            .collect();
        let (last, rest) = between.split_last().unwrap();
        assert!(*last - w[0].rig_time_s >= 12.0, "{w:?} {between:?}");
        assert!(rest.iter().all(|t| t - w[0].rig_time_s < 12.0), "{w:?} {between:?}");
    }
    assert!(series.len() >= 3, "{} sentinels in {:.0} s", series.len(), s.rig_time_s);
    eprintln!(
        "every 0.2 min: {} sentinels in {:.1} s of rig time; the estimate counted {} ({:.1} s)",
        series.len(),
        s.rig_time_s,
        estimate.sentinels,
        estimate.total_s
    );
    assert!(estimate.sentinels.abs_diff(series.len()) <= 1, "{}", estimate.sentinels);

    // A sentinel pose the rig cannot reach: refused before anything moves, no run file.
    let mut bad = config.clone();
    bad.capture.sentinel_pose = Pose::new(40.0, 0.0, 88.0, 0.0);
    let mut rig = gonio::rig::Rig::open(&bad).await.unwrap();
    let job = CaptureJob { out: dir.path().join("bad.gonio"), ..job };
    let e = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap_err().to_string();
    assert!(e.contains("sentinel_pose") && e.contains("nothing moved"), "{e}");
    assert!(!job.out.exists());
    assert_eq!(rig.sim().unwrap().servos().iter().map(|s| s.moves).sum::<u32>(), 0);
}
