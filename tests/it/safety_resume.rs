//! Issue 14, points 3 and 6: runs are consistent by construction. A resume with a config that
//! measures differently (`[light] intensity = 0.5` gave samples at 0.5× the earlier ones) or
//! with another plan is refused by name before anything moves; a second writer is refused at
//! once (another `gonio capture` on the same run file); an export of a run cut short says so on
//! stderr and in the sidecar; a stop during the calibration leaves the run interrupted, not
//! failed. Independent truth: the run file's sample count, the simulated servos' move
//! counters, the process's exit status and stderr, the sidecar JSON.

use std::path::Path;

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, EngineError, Event, JobControl, Summary};
use gonio::plan::Plan;
use gonio::pose::Pose;
use gonio::rig::Rig;
use gonio::store::{RunStatus, RunStore};

fn plan() -> Plan {
    Plan::from_poses(vec![
        Pose::new(20.0, 0.0, 40.0, 180.0),
        Pose::new(30.0, 0.0, 50.0, 180.0),
        Pose::new(40.0, 0.0, 30.0, 0.0),
    ])
}

/// Captures `plan` into `out` (or resumes it) on a fresh simulated rig of `config`; `stop_on`
/// e-stops the job at the first event it accepts.
async fn run(
    config: &RigConfig,
    plan: Plan,
    out: &Path,
    resume: bool,
    stop_on: fn(&Event) -> bool,
) -> (Result<Summary, EngineError>, u32) {
    let mut rig = Rig::open(config).await.unwrap();
    let job = CaptureJob {
        plan,
        out: out.to_path_buf(),
        label: "red-plastic".into(),
        resume,
        durability: gonio::store::Durability::PowerLoss,
    };
    let control = JobControl::new();
    let (tx, mut rx) = tokio::sync::broadcast::channel(4096);
    let c = control.clone();
    let stopper = tokio::spawn(async move {
        while let Ok(e) = rx.recv().await {
            if stop_on(&e) {
                c.estop();
            }
        }
    });
    let r = capture(&mut rig, &job, &control, &tx).await;
    drop(tx);
    stopper.await.unwrap();
    let moves = rig.sim().unwrap().servos().iter().map(|s| s.moves).sum();
    (r, moves)
}

fn never(_: &Event) -> bool {
    false
}

#[tokio::test(start_paused = true)]
async fn resume_refuses_another_setup_or_plan_and_takes_the_same_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.gonio");
    let config = RigConfig::default_rig();
    let (r, _) = run(&config, plan(), &out, false, |e| matches!(e, Event::Sample(_))).await;
    assert_eq!(r.unwrap().outcome, "stopped");
    let measured = RunStore::open(&out).unwrap().measured_count().unwrap();
    assert!((1..3).contains(&measured), "{measured}");

    // The case: the light at half intensity.
    let mut dim = config.clone();
    dim.light.intensity = 0.5;
    let (r, moves) = run(&dim, Plan::from_poses(Vec::new()), &out, true, never).await;
    let e = r.unwrap_err().to_string();
    assert!(e.contains("[light]") && e.contains("mix data") && e.contains("new run"), "{e}");
    assert_eq!(moves, 0, "something moved: {e}");
    // The camera and the sample size, named together.
    let mut other = config.clone();
    other.camera.distance_mm += 10.0;
    other.sample.size_mm = 5.0;
    let (r, _) = run(&other, Plan::from_poses(Vec::new()), &out, true, never).await;
    let e = r.unwrap_err().to_string();
    assert!(e.contains("[camera]") && e.contains("[sample]") && !e.contains("[light]"), "{e}");
    // Another plan: one pose changed.
    let mut changed = plan();
    changed.poses[2].phi_o_deg = 90.0;
    let (r, moves) = run(&config, changed, &out, true, never).await;
    let e = r.unwrap_err().to_string();
    assert!(e.contains("plan pose 2 differs") && e.contains("own plan"), "{e}");
    assert_eq!(moves, 0);
    let (r, _) =
        run(&config, Plan::from_poses(plan().poses[..2].to_vec()), &out, true, never).await;
    assert!(r.unwrap_err().to_string().contains("3 poses, the given plan 2"));
    assert_eq!(RunStore::open(&out).unwrap().measured_count().unwrap(), measured);

    // What does not change the values may change: a slower camera turntable.
    let mut slower = config.clone();
    slower.axes[2].profile_velocity_deg_s *= 0.5;
    let (r, _) = run(&slower, plan(), &out, true, never).await;
    let s = r.unwrap();
    assert_eq!((s.outcome.as_str(), s.done), ("completed", 3));
}

#[tokio::test(start_paused = true)]
async fn a_stop_during_the_calibration_leaves_the_run_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.gonio");
    // E-stop (what SIGTERM does) as soon as the job has started: inside the calibration.
    let (r, _) =
        run(&RigConfig::default_rig(), plan(), &out, false, |e| matches!(e, Event::Started { .. }))
            .await;
    let s = r.expect("a stop is not a failure");
    assert_eq!(s.outcome, "stopped");
    assert!(s.calibration.is_none());
    let store = RunStore::open(&out).unwrap();
    assert_eq!(store.status().unwrap(), RunStatus::Interrupted);
    assert_eq!(store.measured_count().unwrap(), 0);
}

#[test]
fn a_second_writer_is_refused_at_once_and_an_incomplete_export_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.gonio");
    let plan_file = dir.path().join("plan.json");
    plan().save(&plan_file).unwrap();
    let bin = env!("CARGO_BIN_EXE_gonio");
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build();
    let (r, _) = rt.unwrap().block_on(run(&RigConfig::default_rig(), plan(), &out, false, |e| {
        matches!(e, Event::Sample(_))
    }));
    assert_eq!(r.unwrap().outcome, "stopped");

    // Another writer holds the run: `gonio capture --resume` is refused, nothing changes.
    let mut holder = RunStore::open(&out).unwrap();
    holder.lock_for_writing().unwrap();
    let before = holder.measured_count().unwrap();
    let o = std::process::Command::new(bin)
        .args(["capture", "--resume", "--quiet", "--plan"])
        .arg(&plan_file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("another process is writing this run"), "{err}");
    let mut second = RunStore::open(&out).unwrap();
    assert!(second.lock_for_writing().unwrap_err().to_string().contains("locked"));
    assert_eq!(holder.measured_count().unwrap(), before);
    drop(holder);
    second.lock_for_writing().expect("the lock is free once its holder is gone");
    drop(second);

    // The export of the stopped run: a warning on stderr, `complete: false` in the sidecar.
    let csv = dir.path().join("run.csv");
    let o = std::process::Command::new(bin)
        .args(["export"])
        .arg(&out)
        .args(["--format", "csv", "--out"])
        .arg(&csv)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&format!("incomplete: {before} of 3 plan poses measured")), "{err}");
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run.csv.json")).unwrap())
            .unwrap();
    assert_eq!(side["complete"], false);
    assert!(side["incomplete"].as_str().unwrap().contains("status interrupted"), "{side}");

    // Completed by a resume of its own plan: no warning, `complete: true`.
    let o = std::process::Command::new(bin)
        .args(["capture", "--resume", "--quiet", "--plan"])
        .arg(&plan_file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = std::process::Command::new(bin)
        .args(["export"])
        .arg(&out)
        .args(["--format", "csv", "--out"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(!String::from_utf8_lossy(&o.stderr).contains("incomplete"));
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("run.csv.json")).unwrap())
            .unwrap();
    assert_eq!(side["complete"], true);
}
