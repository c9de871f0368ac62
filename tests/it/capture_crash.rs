//! SIGKILL the real `gonio capture` at random (seeded) moments, at least 20 times over one
//! capture (over a new run when a child got through the rest of its run inside its window),
//! resuming after each (DESIGN §6: killing the process at any instant loses at most
//! the pose in flight; resume continues at the first unmeasured plan index — never a duplicate,
//! never a gap). Independent truth: the run file itself, read by the store after every kill,
//! and SQLite's own integrity check at the end.
//!
//! Each child runs the in-process simulated rig (paused clock), so every resume starts a fresh
//! simulator with the arms at home; the rig re-prepares. Kills land 50–400 ms after the spawn —
//! during start-up, run-file creation, calibration or the capture loop — and the upper bound is
//! lowered as the run nears its end so that 20 kills always fit in one capture.
//!
//! The same over a capture whose job asks for `Durability::ProcessCrash` (a trade-off study's
//! scratch run, no fsync per pose): the child is this test binary running the capture
//! (`capture_crash::process_crash_child`), and every session's logged durability is NORMAL.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, JobControl};
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::store::{Durability, RunStatus, RunStore};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const KILLS: usize = 20;

/// `process_crash_child`'s plan and run file.
const CHILD_PLAN_ENV: &str = "GONIO_CAPTURE_CRASH_PLAN";
const CHILD_OUT_ENV: &str = "GONIO_CAPTURE_CRASH_OUT";

/// A child: `gonio capture` (resuming once the run file exists), the default durability.
fn spawn(plan: &Path, out: &Path) -> std::process::Child {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gonio"));
    cmd.arg("capture").arg("--plan").arg(plan).arg("--out").arg(out).arg("--quiet");
    if out.exists() {
        cmd.arg("--resume");
    }
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null());
    cmd.spawn().expect("spawn gonio capture")
}

/// A child: this test binary's `process_crash_child`, capturing with `ProcessCrash`.
fn spawn_process_crash(plan: &Path, out: &Path) -> std::process::Child {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args(["--exact", "capture_crash::process_crash_child", "--ignored", "--test-threads", "1"])
        .env(CHILD_PLAN_ENV, plan)
        .env(CHILD_OUT_ENV, out);
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null());
    cmd.spawn().expect("spawn the capture child")
}

/// Child side of `sigkill_a_process_crash_capture_…`: captures the plan into the run file as
/// `gonio capture` does on the simulated rig (a paused clock; resuming once the file exists),
/// with `Durability::ProcessCrash`. Run only by that test (ignored otherwise).
#[test]
#[ignore = "child process of the capture crash test; runs only when spawned by it"]
fn process_crash_child() {
    let (Some(plan), Some(out)) =
        (std::env::var_os(CHILD_PLAN_ENV), std::env::var_os(CHILD_OUT_ENV))
    else {
        return;
    };
    let out = std::path::PathBuf::from(out);
    let job = CaptureJob {
        plan: Plan::load(plan).unwrap(),
        resume: out.exists(),
        out,
        label: "red-plastic".into(),
        durability: Durability::ProcessCrash,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .unwrap();
    let summary = rt.block_on(async {
        let mut rig = gonio::rig::Rig::open(&RigConfig::default_rig()).await.unwrap();
        let (tx, _) = tokio::sync::broadcast::channel(16);
        capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap()
    });
    assert_eq!(summary.outcome.as_str(), "completed");
}

/// The measured plan indices, which must always be 0..n (no gap) with n ≤ plan length.
fn measured_prefix(out: &Path, plan_len: usize) -> usize {
    if !out.exists() {
        return 0;
    }
    let store =
        RunStore::open(out).unwrap_or_else(|e| panic!("run file unreadable after a kill: {e}"));
    let got = store.measured_indices().unwrap();
    let n = got.len();
    assert!(n <= plan_len);
    assert_eq!(got, (0..n as u32).collect::<Vec<_>>(), "a gap or a stray index after a kill");
    assert_eq!(store.samples().unwrap().len(), n);
    n
}

#[test]
fn sigkill_at_random_moments_then_resume_measures_every_index_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = kill_and_resume(dir.path(), spawn, 0x5EED_0005);
    assert!(sessions_durability(&out).iter().all(|s| s == "FULL"));
}

/// As above with `Durability::ProcessCrash`: a kill loses at most the pose in flight too, and
/// every session logs that its commits were NORMAL (read back from SQLite).
#[test]
fn sigkill_a_process_crash_capture_then_resume_measures_every_index_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = kill_and_resume(dir.path(), spawn_process_crash, 0x5EED_0006);
    let sessions = sessions_durability(&out);
    assert!(!sessions.is_empty());
    assert!(sessions.iter().all(|s| s == "NORMAL"), "{sessions:?}");
}

/// The `synchronous` level every capture session of the run logged (`session` events).
fn sessions_durability(out: &Path) -> Vec<String> {
    let events = RunStore::open(out).unwrap().events().unwrap();
    let sessions = events.iter().filter(|e| e.kind == "session");
    sessions.map(|e| e.data["synchronous"].as_str().unwrap().to_string()).collect()
}

/// SIGKILLs children of `spawn` at seeded random moments over one capture in `dir`, checking
/// the run after each kill, then lets the last one finish and checks it whole; the run file.
fn kill_and_resume(
    dir: &Path,
    spawn: fn(&Path, &Path) -> std::process::Child,
    seed: u64,
) -> std::path::PathBuf {
    let config = RigConfig::default_rig();
    let plan = Planner::new(&config)
        .plan(&StrategySpec::Grid(GridSpec {
            theta_i_step_deg: 10.0,
            theta_o_step_deg: 5.0,
            phi_d_step_deg: 30.0,
            in_plane: false,
            theta_max_deg: Some(70.0),
            phi_i_step_deg: None,
        }))
        .unwrap();
    let n = plan.poses.len();
    assert!(n >= 500, "{n}");
    let plan_path = dir.join("plan.json");
    plan.save(&plan_path).unwrap();
    let out = dir.join("run.gonio");

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut kills, mut spawns, mut kills_mid_loop, mut restarts) = (0, 0, 0, 0);
    let mut done = 0;
    // Wall seconds per pose of a child, an upper bound learnt as we go (start-up included).
    let mut per_pose = f64::INFINITY;
    // Wall ms a child needs before it commits a pose, learnt as we go: a loaded machine can
    // take longer than the whole window to start a process, so a kill that found no progress
    // waits longer next time (up to 10 s) instead of landing in start-up again and again.
    let mut lead_ms: f64 = 0.0;
    while kills < KILLS {
        spawns += 1;
        assert!(spawns < 200, "could not land {KILLS} kills");
        // Spread the work left over the kills still to come (at half the observed speed).
        let guess = if per_pose.is_finite() { 0.5 * per_pose } else { 0.001 };
        let room_ms = 50.0 + 1e3 * guess * (n - done) as f64 / (KILLS - kills + 1) as f64;
        let delay_ms = lead_ms + rng.random_range(50.0..room_ms.clamp(60.0, 400.0));
        let started = Instant::now();
        let mut child = spawn(&plan_path, &out);
        std::thread::sleep(Duration::from_secs_f64(delay_ms / 1e3));
        let finished = child.try_wait().unwrap();
        if finished.is_none() {
            child.kill().unwrap(); // SIGKILL
            kills += 1;
        }
        let _status = child.wait().unwrap();
        let elapsed = started.elapsed().as_secs_f64();
        let now = measured_prefix(&out, n);
        if now > done {
            per_pose = per_pose.min(elapsed / (now - done) as f64);
            kills_mid_loop += usize::from(done > 0);
        } else if finished.is_none() {
            lead_ms = (lead_ms + 100.0).max(1.5 * lead_ms).min(10_000.0);
        }
        done = now;
        if let Some(status) = finished {
            // The child ran the rest of the capture inside its window (a quick moment of a
            // loaded machine after a long start-up had raised `lead_ms`): that run is checked
            // as the last one is below, and the kills go on over a new run.
            assert!(status.success(), "a child failed on its own: {status:?}");
            check_completed(&out, &plan);
            gonio::store::remove_run_files(&out).unwrap();
            (done, restarts, lead_ms) = (0, restarts + 1, 0.0);
        }
    }
    // Kills landed inside the capture loop, not only during start-up.
    assert!(kills_mid_loop >= 5, "only {kills_mid_loop} kills interrupted a capturing child");
    assert!(done < n, "finished before the last kill");

    // The last resume runs to the end.
    let status = spawn(&plan_path, &out).wait().unwrap();
    assert!(status.success(), "{status:?}");
    check_completed(&out, &plan);
    eprintln!(
        "{kills} kills ({kills_mid_loop} mid-capture) over {spawns} spawns; {n} poses; \
         {restarts} runs finished inside a window and were started again"
    );
    out
}

/// A run that a resume completed: every plan index exactly once, at its plan pose, with a
/// finite value; status completed; SQLite's integrity check; the calibration stored.
fn check_completed(out: &Path, plan: &gonio::plan::Plan) {
    let n = plan.poses.len();
    let store = RunStore::open(out).unwrap();
    assert_eq!(store.measured_indices().unwrap(), (0..n as u32).collect::<Vec<_>>());
    let samples = store.samples().unwrap();
    assert_eq!(samples.len(), n);
    for (k, s) in samples.iter().enumerate() {
        assert_eq!(s.plan_index as usize, k);
        assert_eq!(s.nominal, plan.poses[k], "index {k}: the run's plan pose");
        assert!(s.brdf.iter().all(|v| v.is_finite()));
    }
    assert_eq!(store.status().unwrap(), RunStatus::Completed);
    store.integrity_check().unwrap();
    assert!(store.calibration::<gonio::measure::Calibration>().unwrap().is_some());
}
