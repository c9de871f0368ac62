//! Load, loopback only and bounded: while the real `gonio daemon` captures on the simulated rig
//! (virtual clock: rig time is exact and deterministic), 50 concurrent clients poll
//! `GET /v1/status` and follow the job's events; every one gets answers, and the capture's rig
//! time is that of the same capture on an unloaded daemon started the same way: every pose's rig
//! time equal (to float rounding), the total equal up to the simulator's 1 ms timer tick. Truth:
//! the rig time the engine reports and the run file's per-sample rig times.

use crate::daemon_support;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use daemon_support::*;
use gonio::daemon::JobState;
use gonio::store::RunStore;

const CLIENTS: usize = 50;

fn spec() -> serde_json::Value {
    in_plane_grid(5.0, 75.0)
}

/// Runs the capture on a fresh daemon; returns (engine rig time, samples' rig times, plan size).
fn capture(dir: &std::path::Path, load: bool) -> (f64, Vec<f64>, usize) {
    let d = Daemon::start(dir, &["--virtual-clock"]);
    let c = d.client();
    // Both runs read the rig's status once before submitting (a bus read, like any client's).
    assert!(c.status().unwrap()["rig"]["axes"].is_array());
    let job = submit_strategy(&c, "load", spec());
    let mut report = None;
    if load {
        let done = Arc::new(AtomicBool::new(false));
        let handles: Vec<_> = (0..CLIENTS)
            .map(|k| {
                let (c, id, done) = (d.client(), job.id.clone(), done.clone());
                std::thread::spawn(move || {
                    if k % 2 == 0 {
                        // A poller: status until the job is over (bounded).
                        let (mut answers, mut running) = (0u32, 0u32);
                        let t0 = Instant::now();
                        while !done.load(Ordering::SeqCst)
                            && t0.elapsed() < Duration::from_secs(120)
                        {
                            let s = c.status().expect("status answered under load");
                            answers += 1;
                            running += u32::from(s["job"]["id"] == id.as_str());
                        }
                        (answers, running, 0u64, None)
                    } else {
                        // A follower: the job's events to the end.
                        let f = follow(&c, &id);
                        (f.kinds.len() as u32, 0, f.lagged, f.last_state)
                    }
                })
            })
            .collect();
        let f = follow(&c, &job.id);
        done.store(true, Ordering::SeqCst);
        let results: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        report = Some((f, results));
    }
    let j = wait_job(&c, &job.id, "finished", is_final);
    assert_eq!(j.state, JobState::Completed, "{j:?}");
    if let Some((f, results)) = report {
        assert_eq!(f.last_state.unwrap().state, JobState::Completed);
        let mut polls = 0;
        for (k, (answers, running, lagged, last)) in results.iter().enumerate() {
            if k % 2 == 0 {
                assert!(
                    *answers > 0 && *running > 0,
                    "poller {k}: {answers} answers, {running} while running"
                );
                polls += answers;
            } else {
                let last = last.as_ref().unwrap_or_else(|| panic!("follower {k} got no state"));
                assert_eq!(last.state, JobState::Completed, "follower {k}");
                assert!(*answers > 0);
                if *lagged > 0 {
                    eprintln!("follower {k} lagged by {lagged} events");
                }
            }
        }
        eprintln!("{polls} status answers to {} pollers during the capture", CLIENTS / 2);
    }
    let rig = j.rig_time_s.unwrap();
    let samples = RunStore::open(d.state.join("runs/load.gonio")).unwrap().samples().unwrap();
    let mut times: Vec<(u32, f64)> = samples.iter().map(|s| (s.plan_index, s.rig_time_s)).collect();
    times.sort_by_key(|t| t.0);
    (rig, times.into_iter().map(|t| t.1).collect(), j.total)
}

#[test]
fn fifty_clients_polling_and_following_get_answers_and_the_rig_time_is_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let (quiet, quiet_samples, n) = capture(&dir.path().join("quiet"), false);
    let (loaded, loaded_samples, n2) = capture(&dir.path().join("loaded"), true);
    assert_eq!(n, n2);
    assert!(n > 200, "{n} poses");
    eprintln!("rig time {quiet} s unloaded, {loaded} s under load ({n} poses)");
    // Every pose took the same rig time under load as without: the virtual clock advances only
    // when the rig thread waits, whatever the HTTP load (differences are float rounding only).
    let steps = |t: &[f64]| t.windows(2).map(|w| w[1] - w[0]).collect::<Vec<f64>>();
    for (k, (a, b)) in steps(&quiet_samples).iter().zip(steps(&loaded_samples)).enumerate() {
        assert!((a - b).abs() < 1e-9, "pose {k}→{}: {a} s unloaded, {b} s under load", k + 1);
    }
    // The whole capture, start to finish: equal up to one tick of the simulator's 1 ms timer
    // grid — a status read that reaches the bus just before the capture starts (a poller's)
    // shifts the phase at which its first transaction lands on that grid, nothing more.
    assert!((loaded - quiet).abs() <= 1e-3 + 1e-9, "rig time {loaded} s under load vs {quiet} s");
}
