//! Run store (DESIGN §6): create/commit/reopen round trip, duplicate refusal, resume semantics,
//! schema/foreign-file checks, and durability under SIGKILL of a committing child process.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use gonio::pose::Pose;
use gonio::sample::{flags, Sample};
use gonio::store::{Durability, RunInfo, RunStatus, RunStore, StoreError, SCHEMA_VERSION};
use rand::{Rng, SeedableRng};
use serde_json::json;

fn info(n: usize) -> RunInfo {
    RunInfo {
        material_label: "red-plastic".into(),
        config_toml: "[bus]\nport = \"sim\"\n".into(),
        plan_json: r#"{"strategy":"grid","poses":[]}"#.into(),
        plan_poses: (0..n).map(|k| Pose::new(k as f64, 0.0, 30.0, 180.0)).collect(),
    }
}

/// A sample whose every field is a distinct, exactly representable-or-not function of `i`, so
/// a value stored under the wrong index or torn by a crash is detected.
fn sample(i: u32) -> Sample {
    let x = f64::from(i);
    Sample {
        plan_index: i,
        nominal: Pose::new(x * 0.1, 0.0, 45.0 + x / 7.0, 180.0),
        measured: Pose::new(x * 0.1 + 1e-3 / 3.0, -0.01, 45.0 + x / 7.0 - 0.013, 179.99),
        brdf: [1.0 / (x + 3.0), std::f64::consts::PI * x, 1e-300 * (x + 1.0)],
        std: [0.1 / (x + 1.0), 0.2, x.sqrt()],
        flags: i % 32,
        rig_time_s: 1.5 * x + 0.1,
        budget: Default::default(),
    }
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

#[test]
fn create_commit_reopen_round_trips_every_field() {
    let dir = tmp();
    let path = dir.path().join("run.gonio");
    let poses = info(5).plan_poses;
    {
        let store = RunStore::create(&path, &info(5)).unwrap();
        assert_eq!(store.status().unwrap(), RunStatus::Created);
        store.set_calibration(&json!({"rig_constant": [1.25, 1.5, 1.75], "white": 0.99})).unwrap();
        for i in [3, 0, 1] {
            store.commit_sample(&sample(i)).unwrap();
        }
        store.log_event("retry", "CRC error on ID 2", &json!({"attempt": 1})).unwrap();
        store.log_event("note", "no data", &serde_json::Value::Null).unwrap();
        store.set_status(RunStatus::Interrupted).unwrap();
    }
    let mut store = RunStore::open(&path).unwrap();
    let h = store.info().unwrap();
    assert_eq!(h.material_label, "red-plastic");
    assert_eq!(h.config_toml, "[bus]\nport = \"sim\"\n");
    assert_eq!(h.schema_version, SCHEMA_VERSION);
    assert_eq!(h.gonio_version, env!("CARGO_PKG_VERSION"));
    assert_eq!(h.status, RunStatus::Interrupted);
    // RFC 3339 UTC, e.g. 2026-12-13T13:55:08Z.
    assert_eq!(h.created_utc.len(), 20, "{}", h.created_utc);
    assert!(h.created_utc.ends_with('Z') && &h.created_utc[10..11] == "T");
    assert_eq!(store.plan_json().unwrap(), r#"{"strategy":"grid","poses":[]}"#);
    assert_eq!(store.plan_poses().unwrap(), poses);
    assert_eq!(
        store.calibration().unwrap(),
        Some(json!({"rig_constant": [1.25, 1.5, 1.75], "white": 0.99}))
    );
    // Bit-exact floats, ordered by plan index whatever the commit order.
    assert_eq!(store.samples().unwrap(), vec![sample(0), sample(1), sample(3)]);
    assert_eq!(store.sample(3).unwrap(), Some(sample(3)));
    assert_eq!(store.sample(2).unwrap(), None);
    assert_eq!(store.measured_indices().unwrap(), vec![0, 1, 3]);
    let ev = store.events().unwrap();
    assert_eq!(ev.len(), 2);
    assert_eq!((ev[0].kind.as_str(), ev[0].message.as_str()), ("retry", "CRC error on ID 2"));
    assert_eq!(ev[0].data, json!({"attempt": 1}));
    assert_eq!(ev[1].data, serde_json::Value::Null);
    assert!(ev[0].id < ev[1].id);

    // An adaptive pass appends poses at the next indices with the next pass number.
    let added = store.append_plan_poses(&[Pose::new(10.0, 0.0, 10.0, 180.0); 3]).unwrap();
    assert_eq!(added, 5..8);
    assert_eq!(store.plan_len().unwrap(), 8);
    assert_eq!(store.plan_passes().unwrap(), vec![0, 0, 0, 0, 0, 1, 1, 1]);
    store.set_plan_json(r#"{"strategy":"adaptive"}"#).unwrap();
    assert_eq!(store.plan_json().unwrap(), r#"{"strategy":"adaptive"}"#);
    store.integrity_check().unwrap();
}

#[test]
fn create_refuses_to_overwrite() {
    let dir = tmp();
    let path = dir.path().join("run.gonio");
    RunStore::create(&path, &info(2)).unwrap().commit_sample(&sample(0)).unwrap();
    let err = RunStore::create(&path, &info(2)).unwrap_err();
    assert!(matches!(err, StoreError::AlreadyExists { .. }), "{err}");
    assert!(err.to_string().contains("run.gonio"), "{err}");
    // The existing run is untouched.
    assert_eq!(RunStore::open(&path).unwrap().samples().unwrap(), vec![sample(0)]);
    // Any file counts, not just runs.
    let other = dir.path().join("notes.txt");
    std::fs::write(&other, "keep me").unwrap();
    assert!(matches!(RunStore::create(&other, &info(1)), Err(StoreError::AlreadyExists { .. })));
    assert_eq!(std::fs::read_to_string(&other).unwrap(), "keep me");
}

#[test]
fn duplicate_plan_index_is_refused_and_changes_nothing() {
    let dir = tmp();
    let store = RunStore::create(dir.path().join("run.gonio"), &info(3)).unwrap();
    store.commit_sample(&sample(1)).unwrap();
    let mut other = sample(5);
    other.plan_index = 1;
    let err = store.commit_sample(&other).unwrap_err();
    assert!(matches!(err, StoreError::DuplicateSample { plan_index: 1, .. }), "{err}");
    assert!(err.to_string().contains("plan index 1"), "{err}");
    assert_eq!(store.samples().unwrap(), vec![sample(1)]);
}

#[test]
fn non_finite_values_are_refused_by_name() {
    let dir = tmp();
    let store = RunStore::create(dir.path().join("run.gonio"), &info(3)).unwrap();
    let mut s = sample(2);
    s.std[1] = f64::NAN;
    let err = store.commit_sample(&s).unwrap_err();
    assert!(matches!(err, StoreError::InvalidValue { .. }), "{err}");
    assert!(err.to_string().contains("std_g"), "{err}");
    s = sample(2);
    s.measured.theta_o_deg = f64::INFINITY;
    assert!(store.commit_sample(&s).unwrap_err().to_string().contains("theta_o_meas_deg"));
    assert!(store.samples().unwrap().is_empty());
    let mut bad = info(1);
    bad.plan_json = "{not json".into();
    let err = RunStore::create(dir.path().join("b.gonio"), &bad).unwrap_err();
    assert!(err.to_string().contains("plan JSON"), "{err}");
}

#[test]
fn first_unmeasured_is_smallest_missing_index_below_plan_len() {
    let dir = tmp();
    let store = RunStore::create(dir.path().join("run.gonio"), &info(0)).unwrap();
    assert_eq!(store.first_unmeasured(0).unwrap(), None);
    assert_eq!(store.first_unmeasured(4).unwrap(), Some(0));
    for i in [1, 2, 4] {
        store.commit_sample(&sample(i)).unwrap();
    }
    assert_eq!(store.first_unmeasured(6).unwrap(), Some(0), "gap at 0");
    store.commit_sample(&sample(0)).unwrap();
    assert_eq!(store.first_unmeasured(6).unwrap(), Some(3), "gap after a run of indices");
    assert_eq!(store.first_unmeasured(3).unwrap(), None, "0..3 all measured");
    store.commit_sample(&sample(3)).unwrap();
    assert_eq!(store.first_unmeasured(6).unwrap(), Some(5));
    assert_eq!(store.first_unmeasured(5).unwrap(), None);
    // Samples beyond plan_len do not hide the end.
    store.commit_sample(&sample(9)).unwrap();
    assert_eq!(store.first_unmeasured(9).unwrap(), Some(5));
    // Brute-force check against the definition on a random pattern.
    let dir2 = tmp();
    let s2 = RunStore::create(dir2.path().join("r.gonio"), &info(0)).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut set = BTreeSet::new();
    for _ in 0..60 {
        let i = rng.random_range(0..40u32);
        if set.insert(i) {
            s2.commit_sample(&sample(i)).unwrap();
        }
        for len in [0, 1, 10, 39, 40, 41] {
            let want = (0..len).find(|i| !set.contains(i));
            assert_eq!(s2.first_unmeasured(len).unwrap(), want, "len {len}, set {set:?}");
        }
    }
}

#[test]
fn status_round_trips_every_value() {
    let dir = tmp();
    let path = dir.path().join("run.gonio");
    let store = RunStore::create(&path, &info(0)).unwrap();
    for st in RunStatus::ALL {
        store.set_status(st).unwrap();
        assert_eq!(RunStore::open(&path).unwrap().status().unwrap(), st);
    }
}

#[test]
fn newer_schema_is_a_clear_error() {
    let dir = tmp();
    let path = dir.path().join("run.gonio");
    drop(RunStore::create(&path, &info(1)).unwrap());
    let raw = rusqlite::Connection::open(&path).unwrap();
    raw.pragma_update(None, "user_version", SCHEMA_VERSION + 1).unwrap();
    drop(raw);
    let err = RunStore::open(&path).unwrap_err();
    match &err {
        StoreError::NewerSchema { found, supported, .. } => {
            assert_eq!((*found, *supported), (SCHEMA_VERSION + 1, SCHEMA_VERSION));
        }
        other => panic!("expected NewerSchema, got {other}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("run.gonio") && msg.contains("upgrade gonio"), "{msg}");
}

#[test]
fn foreign_files_are_not_gonio_runs() {
    let dir = tmp();
    // Plain text.
    let text = dir.path().join("readme.gonio");
    std::fs::write(&text, "this is not a database, just some text that is long enough ".repeat(20))
        .unwrap();
    let err = RunStore::open(&text).unwrap_err();
    assert!(matches!(err, StoreError::NotAGonioRun { .. }), "{err}");
    assert!(err.to_string().contains("readme.gonio"), "{err}");
    // Someone else's SQLite database.
    let other = dir.path().join("other.db");
    let raw = rusqlite::Connection::open(&other).unwrap();
    raw.execute_batch("CREATE TABLE t (x INTEGER); INSERT INTO t VALUES (1);").unwrap();
    drop(raw);
    let err = RunStore::open(&other).unwrap_err();
    assert!(matches!(err, StoreError::NotAGonioRun { .. }), "{err}");
    // The foreign database is left as it was (still readable, same content).
    let raw = rusqlite::Connection::open(&other).unwrap();
    let x: i64 = raw.query_row("SELECT x FROM t", [], |r| r.get(0)).unwrap();
    assert_eq!(x, 1);
    // An empty file and a missing file.
    let empty = dir.path().join("empty.gonio");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(RunStore::open(&empty), Err(StoreError::NotAGonioRun { .. })));
    let missing = dir.path().join("missing.gonio");
    assert!(matches!(RunStore::open(&missing), Err(StoreError::NotFound { .. })));
    assert!(!missing.exists(), "open must not create a file");
}

#[test]
fn run_store_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<RunStore>();
    assert_send::<StoreError>();
}

/// `atomically`: one step's writes commit whole or not at all — a failing step, a failing
/// nested step, a duplicate inside it and a panic leave nothing behind; a step that succeeds
/// commits its sample and its event together.
#[test]
fn atomically_commits_a_step_whole_or_not_at_all() {
    let dir = tmp();
    let path = dir.path().join("run.gonio");
    let store = RunStore::create(&path, &info(8)).unwrap();
    let refused = |what: &str| StoreError::InvalidValue {
        path: path.clone(),
        what: what.into(),
        reason: "refused by the test".into(),
    };
    let r = store.atomically(|st| {
        st.commit_sample(&sample(0))?;
        st.log_event("pose", "0", &json!({"i": 0}))?;
        st.atomically(|inner| inner.commit_sample(&sample(1)))?;
        Err::<(), _>(refused("step"))
    });
    assert!(r.unwrap_err().to_string().contains("refused by the test"));
    let r = store.atomically(|st| {
        st.commit_sample(&sample(2))?;
        st.commit_sample(&sample(2))
    });
    assert!(matches!(r, Err(StoreError::DuplicateSample { plan_index: 2, .. })), "{r:?}");
    let panicked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        store.atomically(|st| -> Result<(), StoreError> {
            st.commit_sample(&sample(3)).unwrap();
            panic!("a step that panics");
        })
    }));
    assert!(panicked.is_err());
    store
        .atomically(|st| {
            st.commit_sample(&sample(4))?;
            st.log_event("pose", "4", &json!({"i": 4}))
        })
        .unwrap();
    drop(store);
    // Another connection sees only what was committed.
    let store = RunStore::open(&path).unwrap();
    assert_eq!(store.measured_indices().unwrap(), vec![4]);
    let events: Vec<_> = store.events().unwrap().into_iter().map(|e| e.message).collect();
    assert_eq!(events, vec!["4"]);
    store.integrity_check().unwrap();
}

/// The durability is SQLite's own `synchronous`, read back: FULL on every open, NORMAL once
/// asked for, for that connection only.
#[test]
fn durability_is_read_back_from_sqlite_and_is_per_connection() {
    let dir = tmp();
    let path = dir.path().join("run.gonio");
    let store = RunStore::create(&path, &info(2)).unwrap();
    assert_eq!(store.durability().unwrap(), Durability::PowerLoss);
    store.set_durability(Durability::ProcessCrash).unwrap();
    assert_eq!(store.durability().unwrap(), Durability::ProcessCrash);
    let other = RunStore::open(&path).unwrap();
    assert_eq!(other.durability().unwrap(), Durability::PowerLoss);
    store.set_durability(Durability::PowerLoss).unwrap();
    assert_eq!(store.durability().unwrap(), Durability::PowerLoss);
}

// ---- crash test -------------------------------------------------------------------------------

const CHILD_ENV: &str = "GONIO_STORE_CRASH_CHILD";
/// Set (to anything) to run the child with `Durability::ProcessCrash`.
const CHILD_RELAXED_ENV: &str = "GONIO_STORE_CRASH_RELAXED";
const CRASH_PLAN_LEN: u32 = 400;

/// Child side of `sigkill_at_random_moments_loses_nothing_and_duplicates_nothing`: resumes the
/// run named by the env var and commits the remaining samples, one transaction each, until done
/// or killed. Run only by that test (ignored otherwise).
#[test]
#[ignore = "child process of the crash test; runs only when spawned by it"]
fn crash_child() {
    let Some(path) = std::env::var_os(CHILD_ENV) else { return };
    let store = RunStore::open(PathBuf::from(path)).unwrap();
    if std::env::var_os(CHILD_RELAXED_ENV).is_some() {
        store.set_durability(Durability::ProcessCrash).unwrap();
    }
    store.set_status(RunStatus::Running).unwrap();
    println!("\nGONIO_CHILD_READY");
    let mut first = true;
    while let Some(i) = store.first_unmeasured(CRASH_PLAN_LEN).unwrap() {
        store.commit_sample(&sample(i)).unwrap();
        if std::mem::take(&mut first) {
            // The parent kills from here on: a loaded machine may take longer than the whole
            // kill window to schedule a child between READY and its first commit.
            println!("GONIO_CHILD_COMMITTING");
        }
        if i % 16 == 0 {
            store.log_event("progress", &format!("{i} committed"), &json!({"i": i})).unwrap();
        }
        // At most 14 commits per run (kills land within 25 ms of the first), so 25 kills leave the
        // plan unfinished.
        std::thread::sleep(Duration::from_millis(2));
    }
    store.set_status(RunStatus::Completed).unwrap();
}

fn spawn_child(path: &Path, durability: Durability) -> std::process::Child {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args(["--exact", "store::crash_child", "--ignored", "--nocapture", "--test-threads", "1"])
        .env(CHILD_ENV, path);
    if durability == Durability::ProcessCrash {
        cmd.env(CHILD_RELAXED_ENV, "1");
    }
    cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap()
}

/// DESIGN §6: killing the process at any instant loses at most the pose in flight, and resume
/// continues at the first unmeasured index — never a duplicate, never a gap.
#[test]
fn sigkill_at_random_moments_loses_nothing_and_duplicates_nothing() {
    crash_test(Durability::PowerLoss, 0x5eed);
}

/// The relaxed durability of scratch runs still survives the process being killed.
#[test]
fn sigkill_with_process_crash_durability_loses_nothing_either() {
    crash_test(Durability::ProcessCrash, 0xbeef);
}

fn crash_test(durability: Durability, seed: u64) {
    use std::io::{BufRead, BufReader};
    let dir = tmp();
    let path = dir.path().join("crash.gonio");
    drop(RunStore::create(&path, &info(CRASH_PLAN_LEN as usize)).unwrap());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut kills_mid_run = 0;
    let mut attempts = 0;
    let mut last_done = 0;
    let mut kills_after_progress = 0;
    while kills_mid_run < 25 {
        attempts += 1;
        assert!(attempts < 200, "could not land 25 kills in 200 attempts");
        let mut child = spawn_child(&path, durability);
        let mut out = BufReader::new(child.stdout.take().unwrap());
        // Wait until the child is inside its commit loop (its first commit of this run is
        // made), then kill it at a random moment.
        let mut line = String::new();
        let ready = loop {
            line.clear();
            if out.read_line(&mut line).unwrap() == 0 {
                break false;
            }
            if line.contains("GONIO_CHILD_COMMITTING") {
                break true;
            }
        };
        assert!(ready, "child exited before its first commit");
        std::thread::sleep(Duration::from_micros(rng.random_range(0..25_000)));
        let was_running = child.try_wait().unwrap().is_none();
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();
        if was_running {
            kills_mid_run += 1;
        }
        // After every kill: the measured set is exactly 0..first_unmeasured, values intact.
        let store = RunStore::open(&path).unwrap();
        let done = store.first_unmeasured(CRASH_PLAN_LEN).unwrap().unwrap_or(CRASH_PLAN_LEN);
        let got = store.measured_indices().unwrap();
        assert_eq!(got, (0..done).collect::<Vec<_>>(), "gap or stray index after kill {attempts}");
        assert!(done >= last_done, "a committed sample was lost");
        if was_running && done > last_done {
            kills_after_progress += 1;
        }
        last_done = done;
        assert!(done < CRASH_PLAN_LEN, "plan finished before 25 kills; slow the child down");
    }
    // The kills landed inside the commit loop, not only before the first commit.
    assert!(
        kills_after_progress >= 10,
        "only {kills_after_progress} kills interrupted a committing child"
    );
    println!("{kills_mid_run} kills in {attempts} runs, {kills_after_progress} after progress; {last_done} committed before the final resume");
    // Resume to completion without a kill.
    let mut child = spawn_child(&path, durability);
    assert!(child.wait().unwrap().success());
    let store = RunStore::open(&path).unwrap();
    assert_eq!(store.status().unwrap(), RunStatus::Completed);
    let samples = store.samples().unwrap();
    assert_eq!(samples.len(), CRASH_PLAN_LEN as usize);
    for (k, s) in samples.iter().enumerate() {
        assert_eq!(*s, sample(k as u32), "index {k} exactly once, bit-exact");
    }
    assert_eq!(store.first_unmeasured(CRASH_PLAN_LEN).unwrap(), None);
    store.integrity_check().unwrap();
    // The flags column carries every flag bit unchanged.
    assert!(samples.iter().any(|s| s.flags & flags::POSITION_WARNING != 0));
}
