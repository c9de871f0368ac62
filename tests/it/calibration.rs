//! Stored calibrations: `gonio calibrate --out` once, captures with `--calibration` that use it
//! (same rig constant, recorded in the run's event log and export sidecar), a daemon job with
//! one that never asks the operator; and the refusals — another config's fingerprint, a stale
//! file, an operator who is not at a terminal — each named, each before anything moves. Truth:
//! the closed form K = g·I/d² of the simulated sensor and light, the simulator's servo move
//! counters and torque state, the files on disk.

use std::path::Path;
use std::process::{Command, Stdio};

use gonio::config::RigConfig;
use gonio::daemon::JobState;
use gonio::engine::{
    self, capture_with, CalibrationFile, CaptureJob, JobControl, Setup, StoredCalibration,
};
use gonio::operator;
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::rig::Rig;
use gonio::store::RunStore;

use crate::daemon_support::wait_job;
use crate::operator::{small_patch_rig, submit, InProcess};

fn small_plan(config: &RigConfig) -> Plan {
    Planner::new(config)
        .plan(&StrategySpec::Grid(GridSpec {
            theta_i_step_deg: 30.0,
            theta_o_step_deg: 30.0,
            phi_d_step_deg: 180.0,
            in_plane: true,
            theta_max_deg: Some(60.0),
            phi_i_step_deg: None,
        }))
        .unwrap()
}

/// K = g·I/d² of the rig's simulator.
fn k_closed_form(rig: &Rig) -> f64 {
    let spec = rig.sim().unwrap().spec().clone();
    let d_m = spec.geometry.light_distance_mm / 1000.0;
    spec.sensor.gain * spec.light.intensity_w_sr * rig.config().light.intensity / (d_m * d_m)
}

/// Measures a calibration file on a fresh simulated rig of `config`.
async fn measured_file(config: &RigConfig) -> CalibrationFile {
    let mut rig = Rig::open(config).await.unwrap();
    let mut op = engine::default_operator(&rig);
    let (tx, _rx) = tokio::sync::broadcast::channel(64);
    let cal = engine::calibrate(&mut rig, op.as_mut(), &JobControl::new(), &tx).await.unwrap();
    let k = k_closed_form(&rig);
    for (c, v) in cal.rig_constant.iter().enumerate() {
        assert!(((v - k) / k).abs() < 0.005, "channel {c}: K = {v}, closed form {k}");
    }
    CalibrationFile::new(cal, config)
}

/// Captures `plan` with `stored` on a fresh rig of `config`: the result, and whether anything
/// moved or had torque (from the simulator) and the run file exists.
async fn capture_stored(
    config: &RigConfig,
    stored: &StoredCalibration,
    out: &Path,
) -> (Result<engine::Summary, engine::EngineError>, bool) {
    let mut rig = Rig::open(config).await.unwrap();
    let mut op = engine::default_operator(&rig);
    let job = CaptureJob {
        plan: small_plan(config),
        out: out.into(),
        label: "x".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let setup = Setup { operator: op.as_mut(), calibration: Some(stored) };
    let r = capture_with(&mut rig, &job, setup, &JobControl::new(), &tx).await;
    let still = rig.sim().unwrap().servos().iter().all(|s| s.moves == 0 && !s.torque_enabled);
    (r, still)
}

#[tokio::test(start_paused = true)]
async fn one_calibration_serves_two_captures_with_the_same_rig_constant_and_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_patch_rig();
    let file = measured_file(&config).await;
    let path = dir.path().join("white.json");
    std::fs::write(&path, file.to_json()).unwrap();
    let stored = StoredCalibration::load(&path).unwrap();
    assert_eq!(stored.file, file, "the file reads back as written");
    for name in ["a.gonio", "b.gonio"] {
        let out = dir.path().join(name);
        let (r, _) = capture_stored(&config, &stored, &out).await;
        let summary = r.unwrap();
        assert_eq!(summary.outcome, engine::Outcome::Completed);
        assert_eq!(summary.calibration, Some(file.calibration.clone()), "{name}");
        assert_eq!(summary.calibration_source["name"], path.display().to_string());
        let store = RunStore::open(&out).unwrap();
        let in_run =
            gonio::measure::Calibration::from_stored(&store.calibration().unwrap().unwrap());
        assert_eq!(in_run.unwrap(), file.calibration);
        let source = store.calibration_source().unwrap().unwrap();
        assert_eq!(source["kind"], "stored");
        assert_eq!(source["fingerprint"], file.fingerprint.hash);
        let sidecar = gonio::export::run_metadata(&store).unwrap();
        assert_eq!(sidecar["calibration_source"]["name"], path.display().to_string());
    }
    // A resumed run keeps its own calibration and says the given one is not used.
    let mut rig = Rig::open(&config).await.unwrap();
    let mut op = engine::default_operator(&rig);
    let out = dir.path().join("a.gonio");
    let job = CaptureJob {
        plan: small_plan(&config),
        out: out.clone(),
        label: "x".into(),
        resume: true,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let setup = Setup { operator: op.as_mut(), calibration: Some(&stored) };
    let summary = capture_with(&mut rig, &job, setup, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(summary.calibration, Some(file.calibration.clone()));
    let events = RunStore::open(&out).unwrap().events().unwrap();
    assert!(events.iter().any(|e| e.kind == "warning" && e.message.contains("is not used")));
}

#[tokio::test(start_paused = true)]
async fn another_configs_or_a_stale_calibration_is_refused_by_name_and_nothing_moves() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_patch_rig();
    let file = measured_file(&config).await;
    let named = |file: CalibrationFile| StoredCalibration { name: "white.json".into(), file };

    let mut other = config.clone();
    other.camera.distance_mm += 10.0;
    other.light.intensity *= 0.5;
    let out = dir.path().join("other.gonio");
    let (r, still) = capture_stored(&other, &named(file.clone()), &out).await;
    let e = r.unwrap_err().to_string();
    assert!(e.contains("white.json") && e.contains("another rig config"), "{e}");
    assert!(e.contains("camera.distance_mm") && e.contains("light.intensity"), "{e}");
    assert!(!e.contains("sample."), "only what differs is named: {e}");
    assert!(still && !out.exists(), "{e}: something moved or a run was created");

    let mut stale = file.clone();
    stale.calibration.when_unix_s -= 25.0 * 3600.0;
    let out = dir.path().join("stale.gonio");
    let (r, still) = capture_stored(&config, &named(stale.clone()), &out).await;
    let e = r.unwrap_err().to_string();
    assert!(e.contains("white.json") && e.contains("25.0 h old"), "{e}");
    assert!(e.contains("calibration_max_age_h = 24"), "{e}");
    assert!(still && !out.exists(), "{e}");
    // A longer allowance in the config accepts the same file.
    let mut lenient = config.clone();
    lenient.sample.calibration_max_age_h = 48.0;
    let (r, _) = capture_stored(&lenient, &named(stale), &dir.path().join("ok.gonio")).await;
    assert_eq!(r.unwrap().outcome, engine::Outcome::Completed);

    // Not a calibration file, or a future version: named too.
    let e = StoredCalibration::from_value("x.json".into(), serde_json::json!({"format": "csv"}))
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.json") && e.contains("gonio-calibration"), "{e}");
    let mut v = serde_json::to_value(&file).unwrap();
    v["version"] = 2.into();
    let e = StoredCalibration::from_value("x.json".into(), v).unwrap_err().to_string();
    assert!(e.contains("x.json") && e.contains("version 2"), "{e}");
}

#[tokio::test(start_paused = true)]
async fn a_rig_without_an_operator_is_refused_before_anything_moves() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_patch_rig();
    let mut rig = Rig::open(&config).await.unwrap();
    let out = dir.path().join("run.gonio");
    let job = CaptureJob {
        plan: small_plan(&config),
        out: out.clone(),
        label: "x".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(64);
    let mut op = operator::Absent { why: "nobody is at the rig".into() };
    let setup = Setup { operator: &mut op, calibration: None };
    let e = capture_with(&mut rig, &job, setup, &JobControl::new(), &tx).await.unwrap_err();
    let e = e.to_string();
    assert!(e.contains("mount_white_reference") && e.contains("nobody is at the rig"), "{e}");
    assert!(e.contains("nothing moved"), "{e}");
    for s in rig.sim().unwrap().servos() {
        assert!(s.moves == 0 && !s.torque_enabled, "{e}: {s:?}");
    }
    assert!(!out.exists());
}

fn gonio(args: &[&str], dir: &Path) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text = |b: Vec<u8>| String::from_utf8_lossy(&b).into_owned();
    (o.status.success(), text(o.stdout), text(o.stderr))
}

#[test]
fn the_cli_calibrates_once_captures_with_it_and_refuses_a_non_terminal_operator() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    small_plan(&RigConfig::default_rig()).save(d.join("plan.json")).unwrap();

    // The operator asked on a terminal that is not one: refused, nothing written.
    let (ok, _, err) = gonio(&["calibrate", "--ask-operator", "--out", "w.json"], d);
    assert!(!ok && err.contains("stdin is not a terminal"), "{err}");
    assert!(!d.join("w.json").exists());
    let args = ["capture", "--ask-operator", "--plan", "plan.json", "--out", "r.gonio"];
    let (ok, _, err) = gonio(&args, d);
    assert!(
        !ok && err.contains("stdin is not a terminal") && err.contains("nothing moved"),
        "{err}"
    );
    assert!(!d.join("r.gonio").exists());

    let (ok, out, err) = gonio(&["calibrate", "--out", "white.json"], d);
    assert!(ok, "{err}");
    assert!(out.contains("fingerprint"), "{out}");
    let file = StoredCalibration::load(&d.join("white.json")).unwrap().file;
    let (ok, _, err) = gonio(&["calibrate", "--out", "white.json"], d);
    assert!(!ok && err.contains("already exists"), "{err}");
    for run in ["a.gonio", "b.gonio"] {
        let args = ["capture", "--plan", "plan.json", "--out", run, "--calibration", "white.json"];
        let (ok, out, err) = gonio(&args, d);
        assert!(ok, "{err}");
        assert!(out.contains("outcome:    completed"), "{out}");
        let store = RunStore::open(d.join(run)).unwrap();
        let cal = gonio::measure::Calibration::from_stored(&store.calibration().unwrap().unwrap());
        assert_eq!(cal.unwrap(), file.calibration, "{run}");
    }
    // Stale on disk: refused by the CLI with the reason, no run.
    let mut stale = file.clone();
    stale.calibration.when_unix_s -= 30.0 * 3600.0;
    std::fs::write(d.join("stale.json"), stale.to_json()).unwrap();
    let args =
        ["capture", "--plan", "plan.json", "--out", "s.gonio", "--calibration", "stale.json"];
    let (ok, _, err) = gonio(&args, d);
    assert!(!ok && err.contains("stale.json") && err.contains("h old"), "{err}");
    assert!(!d.join("s.gonio").exists());
}

#[test]
fn a_daemon_job_with_a_stored_calibration_never_waits_and_a_bad_one_is_refused() {
    let config = small_patch_rig();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build();
    let file = rt.unwrap().block_on(measured_file(&config));
    // The daemon asks the operator, so a job that needs no step proves the stored one is used.
    let d = InProcess::start(config, true);
    let c = &d.client;
    let job = submit(c, "stored", 35.0, Some(serde_json::to_value(&file).unwrap()));
    let end = wait_job(c, &job.id, "ended", |j| {
        j.state.is_final() || j.state == JobState::WaitingForOperator
    });
    assert_eq!(end.state, JobState::Completed, "{end:?}");
    let store = RunStore::open(d.state.join("runs/stored.gonio")).unwrap();
    let cal = gonio::measure::Calibration::from_stored(&store.calibration().unwrap().unwrap());
    assert_eq!(cal.unwrap(), file.calibration);
    assert_eq!(store.calibration_source().unwrap().unwrap()["name"], "inline");

    let mut stale = file.clone();
    stale.calibration.when_unix_s -= 25.0 * 3600.0;
    let path = d.state.join("stale.json");
    std::fs::write(&path, stale.to_json()).unwrap();
    let req = gonio::daemon::JobRequest {
        name: "refused".into(),
        label: None,
        plan: None,
        strategy: Some(crate::daemon_support::in_plane_grid(35.0, 75.0)),
        calibration: Some(path.display().to_string().into()),
    };
    let (status, body) = crate::operator::refusal(c.submit(&req).unwrap_err());
    assert_eq!(status, 422, "{body}");
    assert!(body.contains("stale.json") && body.contains("h old"), "{body}");
    assert!(c.jobs().unwrap().iter().all(|j| j.name != "refused"));
}
