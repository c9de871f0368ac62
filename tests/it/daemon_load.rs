//! Load, loopback only and bounded: while the real `gonio daemon` captures a 400-pose plan on
//! the simulated rig (virtual clock: rig time is exact and deterministic), 50 concurrent clients
//! poll `GET /v1/status` and follow the job's events, and 10 browser-like dashboards (a session
//! each: the page and its assets, the daemon's snapshot stream and the job's events) stay live;
//! every one gets answers, and the capture's rig time is that of the same capture on an
//! unloaded daemon started the same way: every pose's rig time equal (to float rounding), the
//! total equal up to the simulator's 1 ms timer tick. Truth: the rig time the engine reports
//! and the run file's per-sample rig times. Reports the daemon's CPU and memory with the 10
//! dashboards open.

use crate::daemon_support;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use daemon_support::browser::{mint_login_url, Browser};
use daemon_support::*;
use gonio::daemon::JobState;
use gonio::store::RunStore;

const CLIENTS: usize = 50;
/// Browser-like dashboard clients (issue 17 acceptance 2).
const DASHBOARDS: usize = 10;
/// Poses the loaded capture must have at least.
const POSES: usize = 400;
/// How long the daemon's cost with the dashboards open is measured (a report, not a test).
const COST_WINDOW: Duration = Duration::from_secs(4);

fn spec() -> serde_json::Value {
    in_plane_grid(5.0, 75.0)
}

/// What one dashboard saw: snapshots in all, snapshots showing the job running, the job's
/// final state from its event stream, the page's bytes.
type Seen = (u32, u32, Option<String>, usize);

/// A dashboard: logs in with its own link, loads the page, then follows the snapshot stream
/// (until `closed`) and the job's events (to the end) at once, as the page does.
fn dashboard(url: String, link: String, job: String, closed: Arc<AtomicBool>) -> Seen {
    let b = Browser::login(&url, &link);
    let mut bytes = 0;
    for path in ["/", "/assets/app.js", "/assets/charts.js", "/assets/style.css"] {
        let (s, body) = b.request("GET", path, None);
        assert_eq!(s, 200, "{path}");
        bytes += body.len();
    }
    let snapshots = {
        let (b, job) = (b.clone(), job.clone());
        std::thread::spawn(move || {
            let (mut all, mut running) = (0u32, 0u32);
            b.follow_sse("/v1/events", |kind, v| {
                assert_eq!(kind, "snapshot");
                all += 1;
                running += u32::from(v["status"]["job"]["id"] == job.as_str());
                !closed.load(Ordering::SeqCst)
            });
            (all, running)
        })
    };
    let mut last = None;
    b.follow_sse(&format!("/v1/jobs/{job}/events"), |kind, v| {
        if kind == "state" {
            last = v["job"]["state"].as_str().map(str::to_owned);
        }
        true
    });
    let (all, running) = snapshots.join().unwrap();
    (all, running, last, bytes)
}

/// The daemon process's CPU seconds (user + system of every thread, exited ones too; clock
/// ticks) and resident memory (kB), from /proc.
fn cost(pid: u32) -> (f64, u64) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat.rsplit_once(')').unwrap().1.split_whitespace().collect();
    // After the command name: state is field 3, utime 14 and stime 15 (1-based, proc(5)).
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    (ticks / clock_ticks_per_s(), rss)
}

fn clock_ticks_per_s() -> f64 {
    // SAFETY: sysconf reads a system constant; no memory is touched.
    unsafe { libc::sysconf(libc::_SC_CLK_TCK) as f64 }
}

/// Share of one core the daemon `pid` used over [`COST_WINDOW`], and its resident kB after.
fn cpu_over_window(pid: u32) -> (f64, u64) {
    let (cpu0, _) = cost(pid);
    std::thread::sleep(COST_WINDOW);
    let (cpu1, rss_kb) = cost(pid);
    (100.0 * (cpu1 - cpu0) / COST_WINDOW.as_secs_f64(), rss_kb)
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
        let closed = Arc::new(AtomicBool::new(false));
        let mut links = vec![d.printed_login_url()];
        links.extend((1..DASHBOARDS).map(|_| mint_login_url(&d.url, &d.token())));
        let dashboards: Vec<_> = links
            .into_iter()
            .map(|link| {
                let (url, id, closed) = (d.url.clone(), job.id.clone(), closed.clone());
                std::thread::spawn(move || dashboard(url, link, id, closed))
            })
            .collect();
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
        // The daemon's cost with the 10 dashboards open on an idle rig (they keep their
        // snapshot streams until `closed`).
        let pid = d.child.id();
        let (open_cpu, open_kb) = cpu_over_window(pid);
        closed.store(true, Ordering::SeqCst);
        let seen: Vec<Seen> = dashboards.into_iter().map(|h| h.join().unwrap()).collect();
        let (none_cpu, none_kb) = cpu_over_window(pid);
        eprintln!(
            "idle daemon over {} s: {DASHBOARDS} dashboards open {open_cpu:.2} % of one core, \
             {} kB resident; none open {none_cpu:.2} %, {} kB (CPU resolution {:.2} %)",
            COST_WINDOW.as_secs(),
            open_kb,
            none_kb,
            100.0 / clock_ticks_per_s() / COST_WINDOW.as_secs_f64()
        );
        report = Some((f, results, seen));
    }
    let j = wait_job(&c, &job.id, "finished", is_final);
    assert_eq!(j.state, JobState::Completed, "{j:?}");
    if let Some((f, results, seen)) = report {
        for (k, (all, running, last, bytes)) in seen.iter().enumerate() {
            assert_eq!(last.as_deref(), Some("completed"), "dashboard {k}'s job events");
            assert!(*running >= 1, "dashboard {k}: {all} snapshots, none with the job running");
            assert!(*bytes > 0);
        }
        eprintln!(
            "dashboards: {:?} snapshots each ({:?} with the job running)",
            seen.iter().map(|s| s.0).collect::<Vec<_>>(),
            seen.iter().map(|s| s.1).collect::<Vec<_>>()
        );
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
fn fifty_clients_and_ten_dashboards_get_answers_and_the_rig_time_is_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let (quiet, quiet_samples, n) = capture(&dir.path().join("quiet"), false);
    let (loaded, loaded_samples, n2) = capture(&dir.path().join("loaded"), true);
    assert_eq!(n, n2);
    assert!(n >= POSES, "{n} poses");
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
