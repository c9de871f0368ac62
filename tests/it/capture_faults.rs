//! Captures on a faulty simulated bus (in-process, paused clock). Independent truth: the same
//! plan and seed captured on a clean bus (sample by sample), the simulator's own count of the
//! faults it injected, its servos' registers (torque, hardware error, the arm's physical angle)
//! and the mounted material at the measured angles.
//!
//! - Each reply fault (flip, drop, truncate, late) at 6 % of status packets, and echo: the run
//!   completes with the clean run's values, and its event log counts the retries the faults
//!   caused (each failed attempt has ≥ 1 injected fault, a group read retries ≤ 3 at once).
//! - An overload stops the job with an error naming the axis and the overload, motion stopped
//!   and torque off; resuming REBOOTs the servo, restores its lost multi-turn count and
//!   measures the rest correctly.

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, EngineError, JobControl, Summary};
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::pose::Pose;
use gonio::rig::Rig;
use gonio::sample::Sample;
use gonio::store::{RunStatus, RunStore};
use gonio_brdf::{Brdf, Material};

fn grid_plan(config: &RigConfig) -> Plan {
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 15.0,
        theta_o_step_deg: 5.0,
        phi_d_step_deg: 180.0,
        in_plane: true,
        theta_max_deg: Some(70.0),
        phi_i_step_deg: None,
    });
    Planner::new(config).plan(&spec).unwrap()
}

fn config_with(faults: &str) -> RigConfig {
    let mut c = RigConfig::default_rig();
    c.sample.size_mm = 5.0; // see capture_e2e: truth comparisons need a small patch
    c.sim.faults = faults.to_string();
    c.sim.seed = 7;
    c
}

struct Captured {
    summary: Result<Summary, EngineError>,
    samples: Vec<Sample>,
    store: RunStore,
    rig: Rig,
}

async fn run(config: &RigConfig, plan: &Plan, dir: &std::path::Path, name: &str) -> Captured {
    let mut rig = Rig::open(config).await.unwrap();
    let out = dir.join(name);
    let job = CaptureJob {
        plan: plan.clone(),
        out: out.clone(),
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await;
    let store = RunStore::open(&out).unwrap();
    Captured { summary, samples: store.samples().unwrap(), store, rig }
}

/// Sample by sample: same plan index and encoder angles, values within 4σ of their difference.
fn assert_same_values(a: &[Sample], b: &[Sample], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: sample count");
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.plan_index, y.plan_index);
        assert_eq!(x.measured, y.measured, "{what}: index {} measured angles", x.plan_index);
        for c in 0..3 {
            let s = x.std[c].hypot(y.std[c]);
            assert!(
                (x.brdf[c] - y.brdf[c]).abs() <= 4.0 * s,
                "{what}: index {} channel {c}: {} vs clean {} (σ {s})",
                x.plan_index,
                x.brdf[c],
                y.brdf[c]
            );
        }
    }
}

/// The `finished` event's data, and Σ retries of the per-pose `bus_retry` events.
fn logged_retries(store: &RunStore) -> (serde_json::Value, u64) {
    let events = store.events().unwrap();
    let finished = events.iter().rev().find(|e| e.kind == "finished").expect("finished event");
    let per_pose = events
        .iter()
        .filter(|e| e.kind == "bus_retry")
        .map(|e| e.data["bus"]["retries"].as_u64().unwrap())
        .sum();
    (finished.data.clone(), per_pose)
}

#[tokio::test(start_paused = true)]
async fn every_reply_fault_kind_leaves_the_values_unchanged_and_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let clean_config = config_with("");
    let plan = grid_plan(&clean_config);
    assert!(plan.poses.len() >= 100, "{}", plan.poses.len());
    let clean = run(&clean_config, &plan, dir.path(), "clean.gonio").await;
    let clean_summary = clean.summary.unwrap();
    assert_eq!((clean_summary.outcome.as_str(), clean_summary.retries), ("completed", 0));

    for kind in ["flip", "drop", "truncate", "late"] {
        let config = config_with(&format!("{kind}=0.06"));
        let got = run(&config, &plan, dir.path(), &format!("{kind}.gonio")).await;
        let summary = got.summary.unwrap_or_else(|e| panic!("{kind}: {e}"));
        assert_eq!(summary.outcome, "completed", "{kind}");
        assert_same_values(&got.samples, &clean.samples, kind);

        let stats = got.rig.sim().unwrap().stats();
        let injected = stats.reply_faults();
        assert!(injected >= 20, "{kind}: only {injected} faults injected: {stats:?}");
        let (finished, per_pose) = logged_retries(&got.store);
        let retries = finished["bus_retries"].as_u64().unwrap();
        assert_eq!(retries, summary.retries, "{kind}");
        assert_eq!(finished["bus"]["retries"].as_u64(), Some(retries));
        // Every failed attempt carried ≥ 1 injected fault; one attempt of a group read can carry
        // up to 3 (one per axis). So injected/3 ≤ retries ≤ injected.
        assert!(
            retries <= injected && 3 * retries >= injected,
            "{kind}: {retries} retries for {injected} injected faults"
        );
        // The per-pose events account for the retries made while measuring poses (the rest
        // happened in bring-up and calibration).
        assert!(per_pose > 0 && per_pose <= retries, "{kind}: {per_pose} of {retries}");
        let timeouts = finished["bus_timeouts"].as_u64().unwrap();
        eprintln!("{kind}: {injected} faults injected, {retries} retries ({per_pose} while measuring poses), {timeouts} timeouts");
        match kind {
            "drop" | "late" | "truncate" => assert!(timeouts > 0, "{kind}: no timeouts logged"),
            _ => assert!(
                finished["bus"]["crc_errors"].as_u64().unwrap() > 0,
                "{kind}: no CRC errors"
            ),
        }
    }

    // Echo: every instruction byte comes back; the client skips the echoes, nothing is retried.
    let got = run(&config_with("echo"), &plan, dir.path(), "echo.gonio").await;
    let summary = got.summary.unwrap();
    assert_eq!((summary.outcome.as_str(), summary.retries), ("completed", 0));
    assert_same_values(&got.samples, &clean.samples, "echo");
    let (finished, _) = logged_retries(&got.store);
    assert!(finished["bus"]["echoes"].as_u64().unwrap() > 100, "{finished}");
    assert!(got.rig.sim().unwrap().stats().echoed > 100);
}

/// A plan with the light arm on the far side (θi < 0 at the arm) where an ambiguous motor turn
/// matters: at −60° the servo reads +60° after a REBOOT (one motor turn = 120° of arm).
/// An overload of the light arm on its move to pose 3 of [`far_side_plan`] (see
/// `an_overload_stops_the_job_and_the_run_resumes_after_reboot_on_the_right_turn`).
const LIGHT_ARM_AT_POSE_3: &str = "overload=light-arm@3";

fn far_side_plan() -> Plan {
    Plan::from_poses(vec![
        Pose::new(60.0, 180.0, 30.0, 0.0),
        Pose::new(60.0, 180.0, 45.0, 0.0),
        Pose::new(60.0, 180.0, 20.0, 0.0),
        Pose::new(45.0, 180.0, 30.0, 0.0),
        Pose::new(30.0, 180.0, 50.0, 0.0),
        Pose::new(30.0, 0.0, 30.0, 180.0),
        Pose::new(45.0, 0.0, 20.0, 0.0),
    ])
}

#[allow(clippy::needless_range_loop)] // three channels indexed in step
fn assert_matches_truth(samples: &[Sample], what: &str) {
    let truth = Material::preset("red-plastic").unwrap();
    for s in samples {
        // The encoders show the commanded pose (to a tick), and the value is the material's there.
        let d = (s.measured.wi().dot(s.nominal.wi()).min(1.0).acos()).to_degrees();
        assert!(d < 0.05, "{what}: index {} light {d}° off", s.plan_index);
        let f = truth.eval(s.measured.wi(), s.measured.wo());
        for c in 0..3 {
            let z = (s.brdf[c] - f[c]) / s.std[c];
            assert!(
                z.abs() < 4.5,
                "{what}: index {} ch {c}: {} vs truth {} (z {z:.1})",
                s.plan_index,
                s.brdf[c],
                f[c]
            );
        }
    }
}

#[tokio::test(start_paused = true)]
async fn an_overload_stops_the_job_and_the_run_resumes_after_reboot_on_the_right_turn() {
    let dir = tempfile::tempdir().unwrap();
    let plan = far_side_plan();
    let clean = run(&config_with(""), &plan, dir.path(), "clean.gonio").await;
    clean.summary.unwrap();
    assert_matches_truth(&clean.samples, "clean");

    // The light arm's moves: 1 = to the calibration pose, 2 = to pose 0 (θi −60° at the arm;
    // poses 1 and 2 keep it there), 3 = to pose 3 → the overload latches there, the arm stays
    // at −60°.
    let config = config_with(LIGHT_ARM_AT_POSE_3);
    let mut rig = Rig::open(&config).await.unwrap();
    let out = dir.path().join("overload.gonio");
    let job = CaptureJob {
        plan: plan.clone(),
        out: out.clone(),
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let err = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap_err().to_string();
    assert!(err.contains("light-arm") && err.contains("overload"), "{err}");
    // The last instructions (goal := present, torque off) have no reply: let them arrive.
    tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    let sim = rig.sim().unwrap().clone();
    let arm = sim.servo(1).unwrap();
    assert_eq!(arm.hardware_error & 0x20, 0x20, "{arm:?}");
    assert!((arm.arm_deg + 60.0).abs() < 0.05, "the overloaded arm stays where it was: {arm:?}");
    for s in sim.servos() {
        assert!(!s.torque_enabled, "torque still on after the error: {s:?}");
        assert!(!s.moving, "still moving after the error: {s:?}");
    }
    let store = RunStore::open(&out).unwrap();
    assert_eq!(store.status().unwrap(), RunStatus::Failed);
    assert_eq!(store.measured_indices().unwrap(), vec![0, 1, 2]);
    let logged = store.events().unwrap();
    assert!(logged.iter().any(|e| e.kind == "error" && e.message.contains("overload")));
    drop(store);

    // Resume: REBOOT clears the alert; the servo now reads +60° (its multi-turn count is lost)
    // and the rig must put it back on −60° before moving.
    let resume = CaptureJob { resume: true, ..job };
    let summary = capture(&mut rig, &resume, &JobControl::new(), &tx).await.unwrap();
    assert_eq!((summary.outcome.as_str(), summary.done), ("completed", plan.poses.len()));
    let samples = RunStore::open(&out).unwrap().samples().unwrap();
    assert_matches_truth(&samples, "resumed");
    assert_same_values(&samples[3..], &clean.samples[3..], "resumed vs clean");
    let arm = sim.servo(1).unwrap();
    assert_eq!(arm.hardware_error, 0);
    // The arm physically where the rig believes it is.
    let status = rig.status_watch().borrow().clone();
    assert!((status.axes[0].position_deg - arm.arm_deg).abs() < 0.05, "{status:?} vs {arm:?}");
}

#[tokio::test(start_paused = true)]
async fn a_turntable_overload_names_it_and_the_resumed_run_keeps_the_cable_within_limits() {
    let dir = tempfile::tempdir().unwrap();
    // φo 0 → 180 goes the short way to −180° (one turn below the servo's single-turn range);
    // the overload hits on the move to pose 2: the turntable's moves are 1 and 2 = a quarter
    // turn aside and back on the way to pose 0 (straight, the camera arm would sweep through the
    // light parked at 30°: `kinematics::path`), 3 = to pose 1, 4 = to pose 2.
    let plan = Plan::from_poses(vec![
        Pose::new(30.0, 0.0, 40.0, 0.0),
        Pose::new(30.0, 0.0, 40.0, 180.0),
        Pose::new(30.0, 0.0, 40.0, 90.0),
        Pose::new(30.0, 0.0, 40.0, 270.0),
        Pose::new(30.0, 0.0, 60.0, 180.0),
    ]);
    let clean = run(&config_with(""), &plan, dir.path(), "clean.gonio").await;
    clean.summary.unwrap();
    let config = config_with("overload=camera-turntable@4");
    let mut rig = Rig::open(&config).await.unwrap();
    let out = dir.path().join("run.gonio");
    let job = CaptureJob {
        plan: plan.clone(),
        out,
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let err = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap_err().to_string();
    assert!(err.contains("camera-turntable") && err.contains("overload"), "{err}");
    tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    let sim = rig.sim().unwrap().clone();
    let table = sim.servo(3).unwrap();
    assert!((table.arm_deg + 180.0).abs() < 0.05, "{table:?}");
    assert!(sim.servos().iter().all(|s| !s.torque_enabled));

    let resume = CaptureJob { resume: true, ..job };
    let summary = capture(&mut rig, &resume, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(summary.outcome, "completed");
    let samples = RunStore::open(&resume.out).unwrap().samples().unwrap();
    assert_same_values(&samples[2..], &clean.samples[2..], "resumed vs clean");
    // Believed and physical turntable angles agree (not one turn apart) and inside the limits.
    let table = sim.servo(3).unwrap();
    let believed = rig.status_watch().borrow().axes[2].position_deg;
    assert!((believed - table.arm_deg).abs() < 0.05, "rig {believed}° vs servo {}°", table.arm_deg);
    assert!((-180.05..=540.05).contains(&table.arm_deg), "{table:?}");
}

/// E-stop and abort mid-move: the servos stop where they are (goal = present, not moving,
/// between the two poses), the run is left resumable, and resuming measures every pose once.
#[tokio::test(start_paused = true)]
async fn estop_and_abort_mid_move_stop_the_arms_and_leave_the_run_resumable() {
    use gonio::engine::Event;
    use std::time::Duration;
    for (word, status) in [("stopped", RunStatus::Interrupted), ("aborted", RunStatus::Aborted)] {
        let dir = tempfile::tempdir().unwrap();
        let plan = Plan::from_poses(vec![
            Pose::new(10.0, 0.0, 30.0, 180.0),
            Pose::new(70.0, 0.0, 20.0, 180.0), // the light arm travels 60°: ~2.5 s
            Pose::new(40.0, 0.0, 20.0, 0.0),
        ]);
        let mut rig = Rig::open(&config_with("")).await.unwrap();
        let job = CaptureJob {
            plan: plan.clone(),
            out: dir.path().join("run.gonio"),
            label: "red-plastic".into(),
            resume: false,
            durability: gonio::store::Durability::PowerLoss,
        };
        let (tx, _keep) = tokio::sync::broadcast::channel(4096);
        let control = JobControl::new();
        let (stopper, mut events) = (control.clone(), tx.subscribe());
        let stop = async move {
            while let Ok(e) = events.recv().await {
                if matches!(e, Event::Sample(_)) {
                    break;
                }
            }
            tokio::time::sleep(Duration::from_millis(800)).await; // mid-way to pose 1
            if word == "stopped" {
                stopper.estop()
            } else {
                stopper.abort()
            }
        };
        let (summary, ()) = tokio::join!(capture(&mut rig, &job, &control, &tx), stop);
        let summary = summary.unwrap();
        assert_eq!((summary.outcome.as_str(), summary.done), (word, 1));
        // Let the arms decelerate from the stop, then look at the servos themselves.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let sim = rig.sim().unwrap().clone();
        for s in sim.servos() {
            assert!(!s.moving && s.goal == s.present, "{word}: {s:?}");
        }
        let arm = sim.servo(1).unwrap().arm_deg;
        assert!(arm > 12.0 && arm < 68.0, "{word}: light arm at {arm}°, not stopped mid-way");
        let store = RunStore::open(&job.out).unwrap();
        assert_eq!(store.status().unwrap(), status, "{word}");
        drop(store);
        let resume = CaptureJob { resume: true, ..job };
        let summary = capture(&mut rig, &resume, &JobControl::new(), &tx).await.unwrap();
        assert_eq!((summary.outcome.as_str(), summary.measured_now), ("completed", 2));
        let store = RunStore::open(&resume.out).unwrap();
        assert_eq!(store.measured_indices().unwrap(), vec![0, 1, 2]);
    }
}

/// After an overload the controller restarts (a new `Rig` on the same, still alerted servos,
/// knowing nothing of the first): it reads the shut-down servo's position before the REBOOT
/// (the Alert bit flags the error, the read still answers) and restores its motor turn, so the
/// light arm at −60° is not taken for +60°.
#[tokio::test(start_paused = true)]
async fn a_restarted_controller_resumes_after_an_overload_on_the_right_turn() {
    let dir = tempfile::tempdir().unwrap();
    let plan = far_side_plan();
    let config = config_with(LIGHT_ARM_AT_POSE_3);
    let mut first = Rig::open(&config).await.unwrap();
    let sim = first.sim().unwrap().clone();
    let out = dir.path().join("run.gonio");
    let job = CaptureJob {
        plan: plan.clone(),
        out: out.clone(),
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(4096);
    let err = capture(&mut first, &job, &JobControl::new(), &tx).await.unwrap_err().to_string();
    assert!(err.contains("light-arm") && err.contains("overload"), "{err}");
    drop(first);

    // Without --resume (no REBOOT asked for) the new controller refuses, naming the alert.
    let mut second = Rig::with_sim(&config, sim.clone(), 1.0).unwrap();
    let e = second.prepare(false).await.unwrap_err().to_string();
    assert!(e.contains("light-arm") && e.contains("overload") && e.contains("REBOOT"), "{e}");
    assert!(!sim.servo(1).unwrap().torque_enabled);

    let resume = CaptureJob { resume: true, ..job };
    let summary = capture(&mut second, &resume, &JobControl::new(), &tx).await.unwrap();
    assert_eq!((summary.outcome.as_str(), summary.done), ("completed", plan.poses.len()));
    assert_matches_truth(&RunStore::open(&out).unwrap().samples().unwrap(), "restarted");
    let arm = sim.servo(1).unwrap();
    let believed = second.status_watch().borrow().axes[0].position_deg;
    assert!((believed - arm.arm_deg).abs() < 0.05, "rig {believed}° vs servo {}°", arm.arm_deg);
}
