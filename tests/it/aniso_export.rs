//! Exports of anisotropic runs (issue 18 point 5) against known truth: a small four-axis capture
//! of `brushed-aluminium` on the simulated rig (the stage turns the sample) is refused as MERL
//! (library, CLI) with the reason and the ways out, and binned with `--isotropic-average`, whose
//! account (samples and orientations per bin) is checked against a count made here; the RGL run
//! resampler refuses it too, and so does the daemon's download (422 with the reason); its CSV
//! and JSON carry φi in the sample frame — the truth at the CSV's angles is the CSV's value —
//! and a three-axis run of the same rig is not refused.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use gonio::config::RigConfig;
use gonio::export::{self, AnisotropicRun, ExportError, MerlBinning};
use gonio::store::RunStore;
use gonio_brdf::{Brdf, Material, MeasuredTable};

/// A four-axis `list` plan (φi on the sample, so the stage turns): the light at θi = 40° and
/// φi every 45° over the half circle, the camera at the mirror direction and 15° to each side.
fn turned_plan_csv() -> String {
    let mut csv = String::from("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n");
    for pi in [0.0, 45.0, 90.0, 135.0] {
        for (to, dp) in [(40.0, 0.0), (40.0, 15.0), (40.0, -15.0), (25.0, 0.0)] {
            let po: f64 = pi + 180.0 + dp;
            csv += &format!("40,{pi},{to},{}\n", po.rem_euclid(360.0));
        }
    }
    csv
}

/// Captures `csv` as a list plan on `config` (material brushed-aluminium, noise on, paused
/// clock) into `dir/name`.
fn capture(config: RigConfig, csv: &str, dir: &Path, name: &str) -> PathBuf {
    use gonio::plan::{ListSpec, Planner, StrategySpec};
    let list = dir.join(format!("{name}.csv"));
    std::fs::write(&list, csv).unwrap();
    let spec = StrategySpec::List(ListSpec { path: list.display().to_string(), isotropic: false });
    let plan = Planner::new(&config).plan(&spec).unwrap();
    assert!(plan.rejected.is_empty(), "every pose reachable: {:?}", plan.rejected);
    let out = dir.join(format!("{name}.gonio"));
    crate::capture_support::Capture::new(&config, &plan, &out).run_paused();
    out
}

fn config(four_axes: bool) -> RigConfig {
    let mut c =
        if four_axes { RigConfig::default_rig_four_axes() } else { RigConfig::default_rig() };
    c.sim.material = "brushed-aluminium".into();
    c.sample.size_mm = 5.0;
    c
}

/// The four-axis run and the three-axis one, captured once for every test of this module.
fn runs() -> &'static (PathBuf, PathBuf) {
    static RUNS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let four = capture(config(true), &turned_plan_csv(), &dir, "four");
        let in_plane: String = turned_plan_csv()
            .lines()
            .filter(|l| l.starts_with("theta") || l.starts_with("40,0,"))
            .map(|l| format!("{l}\n"))
            .collect();
        let three = capture(config(false), &in_plane, &dir, "three");
        (four, three)
    })
}

fn gonio(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gonio")).args(args).output().unwrap()
}

#[test]
fn a_merl_export_of_a_four_axis_run_is_refused_with_the_reason_and_the_ways_out() {
    let (four, _) = runs();
    let store = RunStore::open(four).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("four.binary");
    let e = export::write_merl_from_samples(&store, &out, MerlBinning::default()).unwrap_err();
    let ExportError::Format { format: "MERL", reason, .. } = &e else { panic!("{e:?}") };
    for needed in [
        "anisotropic",
        "12 of its 16 measured poses",
        "45°",
        "--isotropic-average",
        "--rgl-azimuths",
    ] {
        assert!(reason.contains(needed), "{needed:?} missing from: {reason}");
    }
    assert!(!out.exists(), "nothing written");
    // The CLI says the same and fails.
    let o = gonio(&[
        "export",
        four.to_str().unwrap(),
        "--format",
        "merl",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("anisotropic") && stderr.contains("--isotropic-average"), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn isotropic_average_bins_the_run_and_says_what_it_averaged() {
    let (four, _) = runs();
    let store = RunStore::open(four).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("four.binary");
    let w = export::write_merl_from_run(
        &store,
        &out,
        MerlBinning::default(),
        AnisotropicRun::IsotropicAverage,
    )
    .unwrap();
    let a = w.isotropic_average.expect("an account of the average");
    // The account against a count made here: each sample's MERL bin and its orientation (φi on
    // the sample, folded by a half turn).
    let samples = store.samples().unwrap();
    let mut bins: BTreeMap<usize, (usize, BTreeSet<i64>)> = BTreeMap::new();
    for s in &samples {
        let idx = MeasuredTable::bin_index_of(s.measured.wi(), s.measured.wo()).unwrap();
        let e = bins.entry(idx).or_default();
        e.0 += 1;
        e.1.insert((s.measured.phi_i_deg.rem_euclid(180.0) / 45.0).round() as i64 % 4);
    }
    assert_eq!(a.bins, bins.len());
    assert_eq!(w.fill.bins_with_samples, bins.len());
    assert_eq!(a.samples_per_bin.max, bins.values().map(|b| b.0).max().unwrap());
    let mixing = bins.values().filter(|b| b.1.len() > 1).count();
    assert_eq!(a.bins_mixing_orientations, mixing);
    // Off the mirror direction a pose turned about the normal keeps (θh, θd, φd), only φh
    // turns: those bins mix the four orientations (45° apart in φh; a measured angle a hair
    // across a bin edge may leave one out), and φh spreads over them.
    assert!(a.orientations_per_bin.max >= 3, "{a:?}");
    assert!(mixing >= 3 && a.max_phi_h_spread_deg >= 89.0, "{a:?}");
    assert!(a.azimuths.anisotropic && a.azimuths.samples_off_plane == 12);
    // The table holds the bin means of the samples: the mirror bins' mean over orientations.
    let t = MeasuredTable::read_merl_path(&out).unwrap();
    for (&idx, _) in bins.iter().filter(|(_, b)| b.1.len() > 1) {
        let in_bin: Vec<&gonio::sample::Sample> = samples
            .iter()
            .filter(|s| MeasuredTable::bin_index_of(s.measured.wi(), s.measured.wo()) == Some(idx))
            .collect();
        let mean = in_bin.iter().map(|s| s.brdf[1]).sum::<f64>() / in_bin.len() as f64;
        let got = t.get_bin(idx).unwrap()[1];
        assert!((got - mean).abs() <= 1e-6 * mean.abs().max(1e-9) + 1e-9, "{got} vs {mean}");
    }
    // The sidecar carries the statement.
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(export::sidecar_path(&out)).unwrap())
            .unwrap();
    let avg = &side["merl_source"]["isotropic_average"];
    assert_eq!(avg["bins_mixing_orientations"], mixing);
    assert!(avg["statement"].as_str().unwrap().contains("over φh"), "{avg}");
    assert!(avg["averaged_over"].as_str().unwrap().contains("phi_h"));
    assert_eq!(side["sample_azimuths"]["anisotropic"], true);
    // The CLI prints the statement.
    let o = gonio(&[
        "export",
        four.to_str().unwrap(),
        "--format",
        "merl",
        "--isotropic-average",
        "--out",
        dir.path().join("cli.binary").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("isotropic average") && stdout.contains("over φh"), "{stdout}");
}

#[test]
fn the_rgl_run_resampler_refuses_a_four_axis_run() {
    let (four, three) = runs();
    let store = RunStore::open(four).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("four.bsdf");
    let fit = Material::preset("brushed-aluminium").unwrap();
    let res = export::rgl::RglResolution { theta_i: 3, warp: 4, ..Default::default() };
    let e = export::write_rgl_from_run(&store, &fit, None, res, 2.0, &out).unwrap_err();
    let ExportError::Format { reason, .. } = &e else { panic!("{e:?}") };
    assert!(reason.contains("anisotropic") && reason.contains("--rgl-azimuths"), "{reason}");
    assert!(!out.exists());
    // The CLI refuses before fitting (no --fit given).
    let o = gonio(&[
        "export",
        four.to_str().unwrap(),
        "--format",
        "rgl",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("anisotropic"));
    // A three-axis run of the same sample is not refused (one orientation).
    let store3 = RunStore::open(three).unwrap();
    let out3 = dir.path().join("three.bsdf");
    export::write_rgl_from_run(&store3, &fit, None, res, 2.0, &out3).unwrap();
    assert!(out3.exists());
}

#[test]
fn a_three_axis_run_exports_to_merl_without_the_flag() {
    let (_, three) = runs();
    let store = RunStore::open(three).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("three.binary");
    let fill = export::write_merl_from_samples(&store, &out, MerlBinning::default()).unwrap();
    assert_eq!(fill.samples_used, 4);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(export::sidecar_path(&out)).unwrap())
            .unwrap();
    assert_eq!(side["sample_azimuths"]["anisotropic"], false);
    assert!(side["merl_source"].get("isotropic_average").is_none());
}

#[test]
fn csv_and_json_carry_phi_i_in_the_sample_frame() {
    let (four, _) = runs();
    let store = RunStore::open(four).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("four.csv");
    export::write_csv(&store, &out).unwrap();
    let truth = Material::preset("brushed-aluminium").unwrap();
    let mut rd = csv::Reader::from_path(&out).unwrap();
    let h: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let mut azimuths = BTreeSet::new();
    let mut rel = Vec::new();
    for rec in rd.records() {
        let rec = rec.unwrap();
        let f = |name: &str| rec[col(name)].parse::<f64>().unwrap();
        // The nominal φi is the plan's, on the sample; the measured one within a stage tick.
        let (nominal, measured) = (f("phi_i_deg"), f("phi_i_meas_deg"));
        let d = (measured - nominal + 540.0).rem_euclid(360.0) - 180.0;
        assert!(d.abs() < 0.2, "φi nominal {nominal} vs measured {measured}");
        azimuths.insert(nominal.round() as i64);
        // The truth at the CSV's measured angles is the CSV's value: the angles are on the
        // sample (the stage's turn taken out), or the brushed highlight would be elsewhere.
        let pose = gonio::pose::Pose::new(
            f("theta_i_meas_deg"),
            measured,
            f("theta_o_meas_deg"),
            f("phi_o_meas_deg"),
        );
        let t = truth.eval(pose.wi(), pose.wo())[1];
        rel.push(((f("brdf_g") - t) / t).abs());
        // In the rig's frame (the light arm at azimuth 0, the stage's turn put back) the
        // truth differs, off the mirror direction (where h = z sees no turn).
        let rig = gonio::pose::Pose::new(
            pose.theta_i_deg,
            0.0,
            pose.theta_o_deg,
            pose.phi_o_deg - measured,
        );
        let mirror = (pose.theta_o_deg - pose.theta_i_deg).abs() < 1.0
            && ((pose.phi_o_deg - measured).rem_euclid(360.0) - 180.0).abs() < 1.0;
        if nominal.rem_euclid(180.0) > 1.0 && !mirror {
            let wrong = truth.eval(rig.wi(), rig.wo())[1];
            assert!((wrong / t - 1.0).abs() > 0.05, "φi {nominal}: {wrong} vs {t}");
        }
    }
    assert_eq!(azimuths, BTreeSet::from([0, 45, 90, 135]));
    rel.sort_by(f64::total_cmp);
    assert!(rel[rel.len() / 2] < 0.01, "median |rel. error| {}", rel[rel.len() / 2]);
    // JSON: the same angles as the store's samples (which the fit uses).
    let v = export::run_json(&store).unwrap();
    let samples = store.samples().unwrap();
    for (js, s) in v["samples"].as_array().unwrap().iter().zip(&samples) {
        assert_eq!(js["measured"]["phi_i_deg"].as_f64().unwrap(), s.measured.phi_i_deg);
        assert_eq!(js["nominal"]["phi_i_deg"].as_f64().unwrap(), s.nominal.phi_i_deg);
    }
    assert_eq!(v["sample_azimuths"]["anisotropic"], true);
}

#[test]
fn the_dashboard_download_refuses_the_merl_table_of_a_four_axis_run_with_the_reason() {
    use crate::daemon_support::{browser::Browser, Daemon};
    let (four, _) = runs();
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let d = Daemon::start(&state, &["--virtual-clock"]);
    // The run as a finished job of this daemon leaves it: a file in its runs directory.
    let runs_dir = state.join("runs");
    std::fs::create_dir_all(&runs_dir).unwrap();
    for ext in ["", "-wal", "-shm"] {
        let from = PathBuf::from(format!("{}{ext}", four.display()));
        if from.exists() {
            std::fs::copy(&from, runs_dir.join(format!("turned.gonio{ext}"))).unwrap();
        }
    }
    let b = Browser::login(&d.url, &d.printed_login_url());
    let (s, body) = b.request("GET", "/v1/runs/turned/download/merl", None);
    let text = String::from_utf8_lossy(&body);
    assert_eq!(s, 422, "{text}");
    assert!(text.contains("anisotropic") && text.contains("--isotropic-average"), "{text}");
    let (s, body) = b.request("GET", "/v1/runs/turned/download/csv", None);
    assert_eq!(s, 200, "{}", String::from_utf8_lossy(&body));
    assert_eq!(String::from_utf8_lossy(&body).lines().count(), 1 + 16);
}
