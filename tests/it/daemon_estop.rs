//! The e-stop holds (issue 14 point 5): an in-process daemon on the simulated rig, its clock at
//! 0.1 × real time (so 50 ms of rig time are 500 ms of wall time: load on the machine cannot
//! make the figure), is e-stopped while an arm travels at speed. Truth is the simulator's own
//! joint state, polled from the request until well after the answer: every axis still within
//! 50 ms of rig time of the request, nothing moving after the answer, every servo's goal equal
//! to its present position with torque on, and the answer's positions the simulator's.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use gonio::client::Client;
use gonio::config::RigConfig;
use gonio::daemon::runner::{EngineBackend, SimClock};
use gonio::daemon::{JobState, Options};
use gonio_sim::SimRig;
use serde_json::Value;

use crate::daemon_support::{in_plane_grid, is_final, submit_strategy, wait_job};

/// Rig seconds per wall second.
const SCALE: f64 = 0.1;
/// The target: rig time from the request to every axis still.
const STOP_WITHIN_S: f64 = 0.050;

/// A daemon serving on its own runtime thread; dropped, it shuts down.
pub struct InProcess {
    pub url: String,
    pub token: String,
    /// The dashboard's one-time login URL (`daemon::Ready`).
    pub login_url: String,
    pub sim: SimRig,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl InProcess {
    /// Starts `daemon::serve` over the simulated rig of `config` at `clock` (≤ 60 s to be up).
    pub fn start(state: &std::path::Path, config: RigConfig, clock: SimClock) -> InProcess {
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (stop, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let opts = Options::new("127.0.0.1:0".parse().unwrap(), state.to_owned());
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Runtime::new().unwrap();
            rt.block_on(async move {
                let backend = EngineBackend::open(config, clock).await.unwrap();
                let sim = backend.sim().unwrap().clone();
                let shutdown = async move {
                    let _ = stop_rx.await;
                    "test over".to_owned()
                };
                let ready = |r: gonio::daemon::Ready| ready_tx.send((r, sim)).unwrap();
                gonio::daemon::serve_with(opts, Arc::new(backend), shutdown, ready).await.unwrap();
            });
            rt.shutdown_timeout(Duration::from_millis(100));
        });
        let (ready, sim) = ready_rx.recv_timeout(Duration::from_secs(60)).expect("daemon up");
        let token = std::fs::read_to_string(state.join("token")).unwrap().trim().to_owned();
        InProcess {
            url: format!("http://{}", ready.addr),
            token,
            login_url: ready.login_url,
            sim,
            stop: Some(stop),
            thread: Some(thread),
        }
    }

    pub fn client(&self) -> Client {
        Client::new(&self.url, &self.token)
    }
}

impl Drop for InProcess {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// One look at the simulator: rig time, then each servo's arm angle, goal, present, moving.
#[derive(Clone, Debug)]
struct Look {
    t: f64,
    arm_deg: Vec<f64>,
    goal: Vec<i32>,
    present: Vec<i32>,
    torque: Vec<bool>,
}

fn look(sim: &SimRig) -> Look {
    let t = sim.rig_time_s();
    let s = sim.servos();
    Look {
        t,
        arm_deg: s.iter().map(|x| x.arm_deg).collect(),
        goal: s.iter().map(|x| x.goal).collect(),
        present: s.iter().map(|x| x.present).collect(),
        torque: s.iter().map(|x| x.torque_enabled).collect(),
    }
}

/// The default rig at 0.1 × real time. The controller's bus timeouts are wall time and count
/// the adapter latency; the simulator has none, so a 100 ms latency covers transactions that
/// take ten times their rig time in wall time.
pub fn slow_rig() -> RigConfig {
    let mut c = RigConfig::default_rig();
    c.bus.adapter_latency_ms = 100.0;
    c
}

#[test]
fn estop_mid_move_answers_still_with_positions_within_50_ms_and_nothing_moves_after() {
    let dir = tempfile::tempdir().unwrap();
    let d = InProcess::start(dir.path(), slow_rig(), SimClock::Scaled(SCALE));
    let c = d.client();
    let job = submit_strategy(&c, "e", in_plane_grid(20.0, 60.0));

    // Wait (≤ 120 s wall) until some arm travels at ≥ 20°/s (the arms cruise at 30°/s).
    let t0 = Instant::now();
    let mut prev = look(&d.sim);
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let now = look(&d.sim);
        let dt = now.t - prev.t;
        let fast = now.arm_deg.iter().zip(&prev.arm_deg).any(|(a, b)| (a - b).abs() / dt >= 20.0);
        prev = now;
        if fast {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "no arm ever moved at speed");
    }

    // The truth, polled as fast as the machine allows from before the request until 0.3 s of
    // rig time after the answer.
    let done = Arc::new(AtomicBool::new(false));
    let poller = {
        let (sim, done) = (d.sim.clone(), done.clone());
        std::thread::spawn(move || {
            let mut looks = Vec::new();
            while !done.load(Ordering::SeqCst) {
                looks.push(look(&sim));
                std::thread::sleep(Duration::from_micros(200));
            }
            looks
        })
    };
    std::thread::sleep(Duration::from_millis(50));
    let before = look(&d.sim);
    let t_req = before.t;
    let answer = c.estop().unwrap();
    let t_ans = d.sim.rig_time_s();
    std::thread::sleep(Duration::from_secs_f64(0.3 / SCALE));
    done.store(true, Ordering::SeqCst);
    let looks = poller.join().unwrap();
    let last = looks.last().unwrap().clone();

    let stopped = &answer["motion"]["stopped"];
    assert_eq!(answer["stopped_job"], job.id.as_str(), "{answer}");
    assert_eq!(stopped["still"], true, "the answer comes after a still read-back: {answer}");
    let axes = stopped["axes"].as_array().unwrap_or_else(|| panic!("{answer}"));
    assert_eq!(axes.len(), 3, "{answer}");

    // The arms were moving at the request: the truth saw them travel just before it.
    let moving_before = looks
        .iter()
        .filter(|l| l.t <= t_req)
        .collect::<Vec<_>>()
        .windows(2)
        .any(|w| w[0].arm_deg.iter().zip(&w[1].arm_deg).any(|(a, b)| (a - b).abs() > 1e-6));
    assert!(moving_before, "the e-stop must land mid-move");

    // No axis moved after the answer (exact: at rest a servo sits on its target).
    for l in looks.iter().filter(|l| l.t >= t_ans) {
        assert_eq!(l.arm_deg, last.arm_deg, "an axis moved after the answer (rig {:.4} s)", l.t);
    }
    // Rig time from the request to still, from the truth: the first look after which nothing
    // changed (an upper bound: the looks are discrete).
    let k = looks.iter().rposition(|l| l.arm_deg != last.arm_deg).map_or(0, |i| i + 1);
    let still_at = looks[k].t;
    let stop_s = still_at - t_req;
    let travel: f64 =
        before.arm_deg.iter().zip(&last.arm_deg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!(
        "e-stop: still {:.1} ms of rig time after the request (truth; {} looks, controller \
         says {:.1} ms from when the rig thread saw it); {:.3}° of travel after the request; \
         answer at {:.1} ms",
        stop_s * 1e3,
        looks.len(),
        stopped["stop_ms"].as_f64().unwrap_or(f64::NAN),
        travel,
        (t_ans - t_req) * 1e3,
    );
    assert!(stop_s <= STOP_WITHIN_S, "still {:.1} ms after the request", stop_s * 1e3);
    assert!(still_at <= t_ans, "the answer came before the rig was still");

    // Every servo holds: goal = present, torque on; the answer's positions are the devices'.
    assert_eq!(last.goal, last.present, "goal = present on every axis");
    assert!(last.torque.iter().all(|t| *t), "torque stays on: {:?}", last.torque);
    let answered: Vec<(i64, i64)> = axes
        .iter()
        .map(|a| (a["goal_ticks"].as_i64().unwrap(), a["present_ticks"].as_i64().unwrap()))
        .collect();
    let truth: Vec<(i64, i64)> =
        last.goal.iter().zip(&last.present).map(|(g, p)| (*g as i64, *p as i64)).collect();
    assert_eq!(answered, truth, "the answer's positions are the simulator's");
    assert!(axes.iter().all(|a: &Value| a["moving"] == false), "{answer}");

    // The job is interrupted (resumable), not failed; nothing starts by itself.
    let j = wait_job(&c, &job.id, "final", is_final);
    assert_eq!(j.state, JobState::Interrupted, "{j:?}");
    let again = look(&d.sim);
    assert_eq!(again.arm_deg, last.arm_deg, "nothing moved afterwards");
}
