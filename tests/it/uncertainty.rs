//! Issue 15 point 1, the uncertainty budget: the coverage study's quick subset against the
//! acceptance figures (the simulator's ground truth), the budget's columns in the run file and
//! the CSV, and a run file from before the budget (schema 1) still opening and reading with
//! its components unknown.

use gonio::export;
use gonio::pose::Pose;
use gonio::sample::{Budget, Sample};
use gonio::store::{RunInfo, RunStore, SCHEMA_VERSION};
use gonio::tradeoff::coverage::{self, CoverageStudy, CoverageTable};

fn info() -> RunInfo {
    RunInfo {
        material_label: "grey".into(),
        config_toml: "[bus]\nport = \"sim\"\n".into(),
        plan_json: r#"{"strategy":"grid","poses":[]}"#.into(),
        plan_poses: vec![Pose::new(30.0, 0.0, 40.0, 180.0); 2],
    }
}

fn sample(i: u32, budget: Budget) -> Sample {
    Sample {
        plan_index: i,
        nominal: Pose::new(30.0, 0.0, 40.0, 180.0),
        measured: Pose::new(30.01, 0.0, 39.99, 180.0),
        brdf: [0.1, 0.2, 0.3],
        std: budget.independent(),
        flags: 0,
        rig_time_s: 1.0,
        budget,
    }
}

fn measured_budget() -> Budget {
    Budget {
        noise: Some([3e-4, 4e-4, 5e-4]),
        dark: Some([1e-5; 3]),
        calibration: Some([1e-3, 2e-3, 3e-3]),
        angle: Some([2e-4; 3]),
        patch: Some([0.0, 1e-4, 0.0]),
        drift: Some([0.0; 3]),
        backlash: Some([1e-4, 0.0, 2e-4]),
    }
}

#[test]
fn the_budget_round_trips_through_the_store_and_the_csv_ends_with_std_total() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.gonio");
    let b = measured_budget();
    let store = RunStore::create(&path, &info()).unwrap();
    store.commit_sample(&sample(0, b)).unwrap();
    let back = store.samples().unwrap();
    assert_eq!(back[0].budget, b);
    // std_total: every component in quadrature, calibration included; std: all but it.
    let total: [f64; 3] = std::array::from_fn(|c| {
        [b.noise, b.dark, b.calibration, b.angle, b.patch, b.drift, b.backlash]
            .iter()
            .map(|x| x.unwrap()[c].powi(2))
            .sum::<f64>()
            .sqrt()
    });
    assert_eq!(back[0].std_total(), total);
    let csv = String::from_utf8(export::run_csv(&store).unwrap()).unwrap();
    let mut rd = csv::Reader::from_reader(csv.as_bytes());
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(&header[15..], ["flags", "std_total_r", "std_total_g", "std_total_b"]);
    let row = rd.records().next().unwrap().unwrap();
    for c in 0..3 {
        assert_eq!(row[16 + c].parse::<f64>().unwrap(), total[c]);
    }
    // The sidecar lists the components, their models and which are correlated.
    let meta = export::run_metadata(&store).unwrap();
    let comps = meta["uncertainty_budget"]["components"].as_array().unwrap();
    let names: Vec<&str> = comps.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["noise", "dark", "calibration", "angle", "patch", "drift", "backlash"]);
    assert!(comps[2]["correlated"].as_str().unwrap().starts_with("yes"));
    assert!(comps.iter().all(|c| !c["model"].as_str().unwrap().is_empty()));
}

#[test]
fn a_run_file_from_before_the_budget_opens_and_reads_with_the_budget_unknown() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.gonio");
    let b = measured_budget();
    drop({
        let store = RunStore::create(&path, &info()).unwrap();
        store.commit_sample(&sample(0, b)).unwrap();
        store
    });
    // Make it a schema-1 file: the budget columns gone, version 1.
    let raw = rusqlite::Connection::open(&path).unwrap();
    for comp in ["noise", "dark", "calibration", "angle", "patch", "drift", "backlash"] {
        for ch in ["r", "g", "b"] {
            raw.execute_batch(&format!("ALTER TABLE samples DROP COLUMN u_{comp}_{ch};")).unwrap();
        }
    }
    raw.pragma_update(None, "user_version", 1).unwrap();
    drop(raw);
    let store = RunStore::open(&path).unwrap();
    assert_eq!(store.info().unwrap().schema_version, SCHEMA_VERSION);
    let s = &store.samples().unwrap()[0];
    assert_eq!(s.budget, Budget::default(), "unknown, not zero");
    assert!(!s.budget.is_known());
    assert_eq!(s.std_total(), s.std, "no budget: std is all that is known");
    // A new sample in the upgraded file keeps its budget beside the old one's unknown.
    store.commit_sample(&sample(1, b)).unwrap();
    assert_eq!(store.samples().unwrap()[1].budget, b);
    let csv = String::from_utf8(export::run_csv(&store).unwrap()).unwrap();
    let old_row = csv.lines().nth(1).unwrap();
    assert!(old_row.ends_with(",,,"), "std_total of an old sample is empty (unknown): {old_row}");
}

/// The quick coverage study (the issue's plastic and a Lambert grey on a small grid, noise
/// on) against issue 15's acceptance: ≥ 99 % within 3 std_total, spread 0.9…1.15, no
/// unflagged sample beyond 5σ — on a simulated drive whose arms stop 0.02° (1σ) off where the
/// encoder reads them, so the budget's angle part carries its share.
///
/// Over 5 seeds pooled, as the study's own acceptance is stated (`gonio coverage --seeds 5`).
/// One seed is too few: the z of a run share its white calibration's scale error (a seed's
/// mean z reaches ±0.9), so over 40 seeds (20 with overlapped exposure, 20 without: the same
/// distributions) one seed alone missed a bound in about 1 in 4 (within 3σ 0.980…1.000,
/// spread 0.86…1.12 with sd 0.06, worst 2.4…4.1σ). Five pooled, resampled from those seeds:
/// within 3σ 0.996–0.997 ± 0.002, spread 0.97–1.00 ± 0.025, worst 3.5–3.7 ± 0.2σ, so about
/// 1 draw in 100 misses a bound (the spread's lower one, 2.8 sd away, most often).
#[test]
fn reported_uncertainties_cover_the_simulators_truth() {
    let dir = tempfile::tempdir().unwrap();
    let study = CoverageStudy {
        config: gonio::config::RigConfig::default_rig(),
        cases: coverage::cases(true),
        seeds: 5,
        fit: false,
        out: dir.path().to_path_buf(),
        backlash_deg: 0.0,
        repeatability_deg: 0.02,
    };
    let rows = coverage::run(&study, &mut |_| {}).unwrap();
    eprintln!("{}", CoverageTable(&rows));
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert!(r.error.is_none(), "{}: {:?}", r.case, r.error);
        assert!(r.samples > 5 * 20, "{}: {} samples", r.case, r.samples);
        assert!(
            r.within_3_sigma >= 0.99,
            "{}: {:.1} % within 3σ",
            r.case,
            100.0 * r.within_3_sigma
        );
        assert!((0.9..=1.15).contains(&r.spread), "{}: spread {:.2}", r.case, r.spread);
        assert!(r.worst_unflagged_z <= 5.0, "{}: unflagged at {:.1}σ", r.case, r.worst_unflagged_z);
    }
}

/// The sharpest case of the coverage study — a Walter-normalized Fresnel-weighted plastic of
/// m 0.07 on a Rusinkiewicz plan, dense near the specular peak, where the patch estimate's bias
/// is 2–3 σ and its quartic check as noisy as the value — against the same acceptance.
#[test]
fn a_sharp_lobe_on_a_rusinkiewicz_plan_is_covered_too() {
    let dir = tempfile::tempdir().unwrap();
    let cases =
        coverage::select(coverage::cases(false), &["walter-fw-m0.07 / rusinkiewicz".into()]);
    assert_eq!(cases.len(), 1);
    let study = CoverageStudy {
        config: gonio::config::RigConfig::default_rig(),
        cases,
        seeds: 1,
        fit: false,
        out: dir.path().to_path_buf(),
        backlash_deg: coverage::DEFAULT_BACKLASH_DEG,
        repeatability_deg: coverage::DEFAULT_REPEATABILITY_DEG,
    };
    let rows = coverage::run(&study, &mut |_| {}).unwrap();
    eprintln!("{}", CoverageTable(&rows));
    let r = &rows[0];
    assert!(r.error.is_none(), "{:?}", r.error);
    assert!(r.within_3_sigma >= 0.99, "{:.1} % within 3σ", 100.0 * r.within_3_sigma);
    assert!((0.9..=1.15).contains(&r.spread), "spread {:.2}", r.spread);
    assert!(r.worst_unflagged_z <= 5.0, "unflagged at {:.1}σ", r.worst_unflagged_z);
}

/// The white calibration's scale error ε_c covers the truth: over seeds of the simulated rig
/// (noise on), z = (K − K_true)/σ_K with K_true = g·I/d², the closed form of the simulated
/// sensor and light (no noise, no patch effect at the white's own pose). Its mean and spread
/// per channel are printed; the spread must lie in 0.7…1.4 (20 seeds: the spread's own
/// sampling error is ≈ 16 %) and the mean within ±3/√n·spread of 0.
#[tokio::test(start_paused = true)]
async fn the_white_calibrations_scale_error_covers_the_closed_form_rig_constant() {
    use gonio::engine::{self, JobControl};
    use gonio::rig::Rig;
    let seeds = 20u64;
    let mut z: [Vec<f64>; 3] = Default::default();
    let mut eps = [0.0f64; 3];
    for seed in 0..seeds {
        let mut config = gonio::config::RigConfig::default_rig();
        config.sim.noise = gonio::config::SimNoise::On;
        config.sim.seed = 1000 + seed;
        let mut rig = Rig::open(&config).await.unwrap();
        let spec = rig.sim().unwrap().spec().clone();
        let d_m = spec.geometry.light_distance_mm / 1000.0;
        let k_true =
            spec.sensor.gain * spec.light.intensity_w_sr * config.light.intensity / (d_m * d_m);
        let mut op = engine::default_operator(&rig);
        let (tx, _rx) = tokio::sync::broadcast::channel(64);
        let cal = engine::calibrate(&mut rig, op.as_mut(), &JobControl::new(), &tx).await.unwrap();
        for c in 0..3 {
            z[c].push((cal.rig_constant[c] - k_true) / cal.rig_constant_std[c]);
            eps[c] = cal.scale_std_rel()[c];
        }
    }
    for c in 0..3 {
        let n = z[c].len() as f64;
        let mean = z[c].iter().sum::<f64>() / n;
        let spread = (z[c].iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        eprintln!("channel {c}: ε {:.2e}, z mean {mean:+.2}, spread {spread:.2}", eps[c]);
        assert!((0.7..=1.4).contains(&spread), "channel {c}: spread {spread:.2} ({:?})", z[c]);
        assert!(mean.abs() <= 3.0 * spread / n.sqrt(), "channel {c}: mean {mean:+.2}");
    }
}
