//! Operator steps through the daemon: an in-process daemon on the simulated rig (virtual clock)
//! whose jobs ask the operator as on hardware (`EngineBackend::asking_the_operator`: the
//! simulator mounts nothing itself). The test plays the operator: when the job is
//! `waiting_for_operator` it mounts the white reference or the sample through the simulator's
//! API and POSTs `continue`. Truth: the simulator's own state (light intensity, servo moves and
//! positions), its ground-truth BRDF at each sample's actual angles, and the closed form of the
//! rig constant K = g·I/d² — which only comes out right if the white reference was mounted.

use std::sync::Arc;
use std::time::Duration;

use gonio::client::{Client, ClientError, ControlVerb};
use gonio::config::RigConfig;
use gonio::daemon::runner::{EngineBackend, SimClock};
use gonio::daemon::{JobRequest, JobState, JobView, Options};
use gonio::operator::Step;
use gonio::store::RunStore;
use gonio_brdf::{Brdf, Material};
use serde_json::Value;

use crate::daemon_support::{follow, in_plane_grid, wait_job};

/// A daemon serving on a thread of its own, with the simulator behind it.
pub struct InProcess {
    pub client: Client,
    pub url: String,
    pub sim: gonio_sim::SimRig,
    pub state: std::path::PathBuf,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    _dir: tempfile::TempDir,
}

impl InProcess {
    /// Starts the daemon on `config` (port "sim", virtual clock); `ask` makes its jobs ask
    /// the operator instead of mounting through the simulator's API.
    pub fn start(config: RigConfig, ask: bool) -> InProcess {
        let dir = tempfile::tempdir().unwrap();
        let state = dir.path().join("state");
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (stop, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let st = state.clone();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let mut backend = EngineBackend::open(config, SimClock::Virtual).await.unwrap();
                if ask {
                    backend = backend.asking_the_operator();
                }
                let sim = backend.sim().cloned().unwrap();
                let opts = Options::new("127.0.0.1:0".parse().unwrap(), st);
                let shutdown = async move {
                    let _ = stop_rx.await;
                    "the test ended".to_string()
                };
                let on_ready = move |addr| ready_tx.send((addr, sim)).unwrap();
                gonio::daemon::serve(opts, Arc::new(backend), shutdown, on_ready).await.unwrap();
            });
        });
        let (addr, sim) = ready_rx.recv_timeout(Duration::from_secs(60)).expect("daemon up");
        let token = std::fs::read_to_string(state.join("token")).unwrap();
        let url = format!("http://{addr}");
        let client = Client::new(&url, token.trim());
        InProcess { client, url, sim, state, stop: Some(stop), thread: Some(thread), _dir: dir }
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

/// The rig the truth comparisons use: the default rig with a 5 mm patch (capture_e2e.rs says
/// why: the V-cavity kink and a 20 mm patch).
pub fn small_patch_rig() -> RigConfig {
    let mut config = RigConfig::default_rig();
    config.sample.size_mm = 5.0;
    config
}

pub fn submit(c: &Client, name: &str, step_deg: f64, calibration: Option<Value>) -> JobView {
    c.submit(&JobRequest {
        name: name.into(),
        label: Some("red-plastic".into()),
        plan: None,
        strategy: Some(in_plane_grid(step_deg, 75.0)),
        calibration,
    })
    .unwrap()
}

/// Waits until the job waits for `step`; checks the view and `/v1/status` carry the step and
/// its instruction.
fn wait_for_step(c: &Client, id: &str, step: Step) -> JobView {
    let j = wait_job(c, id, "waited for the operator", |j| {
        let waits = j.operator.as_ref().map(|w| w.step);
        (j.state == JobState::WaitingForOperator && waits == Some(step)) || j.state.is_final()
    });
    assert_eq!(j.state, JobState::WaitingForOperator, "{j:?}");
    let w = j.operator.clone().expect("the view names the step");
    assert_eq!(w.step, step, "{j:?}");
    assert_eq!(w.instruction, step.instruction());
    let status = c.status().unwrap();
    assert_eq!(status["job"]["state"], "waiting_for_operator", "{status}");
    assert_eq!(status["job"]["operator"]["step"], step.as_str(), "{status}");
    j
}

/// While the job waits: the light is off and no servo moves, read back from the simulator
/// twice, some wall time apart (the engine would have had time to move).
pub fn assert_still_and_dark(sim: &gonio_sim::SimRig, what: &str) {
    let before = sim.servos();
    assert_eq!(sim.truth().intensity_w_sr, 0.0, "{what}: the light is on");
    std::thread::sleep(Duration::from_millis(300));
    let after = sim.servos();
    assert_eq!(sim.truth().intensity_w_sr, 0.0, "{what}: the light came on");
    for (b, a) in before.iter().zip(&after) {
        assert!(!a.moving, "{what}: servo {} moving", a.id);
        assert_eq!((b.moves, b.goal, b.present), (a.moves, a.goal, a.present), "{what}: {a:?}");
    }
}

/// The HTTP status and body of a refused request.
pub fn refusal(e: ClientError) -> (u16, String) {
    match e {
        ClientError::Api { status, body, .. } => (status, body.to_string()),
        other => panic!("expected an API refusal, got {other}"),
    }
}

#[test]
fn a_daemon_job_waits_for_the_operator_and_measures_the_truth_after_continue() {
    let config = small_patch_rig();
    let d = InProcess::start(config.clone(), true);
    let c = &d.client;
    let job = submit(c, "operated", 15.0, None);
    assert!(job.total > 20, "{job:?}");

    wait_for_step(c, &job.id, Step::MountWhiteReference);
    assert_still_and_dark(&d.sim, "waiting for the white reference");
    d.sim.mount_resolved("white-reference").unwrap();
    c.control(&job.id, ControlVerb::Continue).unwrap();

    wait_for_step(c, &job.id, Step::MountSample);
    assert_still_and_dark(&d.sim, "waiting for the sample");
    d.sim.mount_resolved("red-plastic").unwrap();
    // This time as a user would: `gonio continue JOB`.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["continue", &job.id, "--daemon", &d.url, "--token-file"])
        .arg(d.state.join("token"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("continue requested"), "{text}");

    let end = wait_job(c, &job.id, "ended", |j| j.state.is_final());
    assert_eq!(end.state, JobState::Completed, "{end:?}");
    assert_eq!(end.operator, None);

    // `continue` on a job that is not waiting: 409, naming the state.
    let (status, body) = refusal(c.control(&job.id, ControlVerb::Continue).unwrap_err());
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("completed") && body.contains("not waiting_for_operator"), "{body}");

    // The event stream carried both waits, each followed by its `operator_done`.
    let f = follow(c, &job.id);
    let waits = f.kinds.iter().filter(|k| *k == "waiting_for_operator").count();
    let dones = f.kinds.iter().filter(|k| *k == "operator_done").count();
    assert_eq!((waits, dones), (2, 2), "{:?}", f.kinds);

    // K against the closed form of the simulated sensor and light: right only if the white
    // reference (albedo 0.99) was on the stage when it was measured.
    let store = RunStore::open(d.state.join("runs/operated.gonio")).unwrap();
    let cal =
        gonio::measure::Calibration::from_stored(&store.calibration().unwrap().unwrap()).unwrap();
    let spec = d.sim.spec().clone();
    let d_m = spec.geometry.light_distance_mm / 1000.0;
    let k_true =
        spec.sensor.gain * spec.light.intensity_w_sr * config.light.intensity / (d_m * d_m);
    for (ch, k) in cal.rig_constant.iter().enumerate() {
        assert!(((k - k_true) / k_true).abs() < 0.005, "channel {ch}: K = {k}, truth {k_true}");
    }
    // Every value against the truth at its actual angles (σ: own noise and the scale error).
    let truth = Material::preset("red-plastic").unwrap();
    let samples = store.samples().unwrap();
    assert_eq!(samples.len(), job.total);
    let (mut within, mut n) = (0, 0);
    for s in &samples {
        let f = truth.eval(s.measured.wi(), s.measured.wo());
        let sigma = cal.total_std(s.brdf, s.std);
        for ch in 0..3 {
            n += 1;
            within += usize::from(((s.brdf[ch] - f[ch]) / sigma[ch]).abs() <= 3.0);
        }
    }
    assert!(within as f64 >= 0.99 * n as f64, "{within} of {n} values within 3σ of the truth");
    let source = store.calibration_source().unwrap().unwrap();
    assert_eq!(source["kind"], "measured");
}

#[test]
fn abort_while_waiting_for_the_operator_stops_the_job_with_nothing_moved() {
    let d = InProcess::start(small_patch_rig(), true);
    let c = &d.client;
    let job = submit(c, "abandoned", 35.0, None);
    wait_for_step(c, &job.id, Step::MountWhiteReference);
    let moves: Vec<u32> = d.sim.servos().iter().map(|s| s.moves).collect();
    assert_still_and_dark(&d.sim, "waiting");
    // Pause and resume are not for a waiting job; abort is.
    let (status, body) = refusal(c.control(&job.id, ControlVerb::Pause).unwrap_err());
    assert_eq!(status, 409, "{body}");
    c.control(&job.id, ControlVerb::Abort).unwrap();
    let end = wait_job(c, &job.id, "ended", |j| j.state.is_final());
    assert_eq!(end.state, JobState::Aborted, "{end:?}");
    assert_eq!(end.done, 0);
    let after: Vec<u32> = d.sim.servos().iter().map(|s| s.moves).collect();
    assert_eq!(moves, after, "a servo moved after the abort");
    assert_eq!(d.sim.truth().intensity_w_sr, 0.0);
    let (status, body) = refusal(c.control(&job.id, ControlVerb::Continue).unwrap_err());
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("aborted"), "{body}");
}

#[test]
fn continue_on_a_queued_or_unknown_job_is_refused_by_name() {
    let d = InProcess::start(small_patch_rig(), true);
    let c = &d.client;
    let first = submit(c, "first", 35.0, None);
    let second = submit(c, "second", 35.0, None);
    wait_for_step(c, &first.id, Step::MountWhiteReference);
    let (status, body) = refusal(c.control(&second.id, ControlVerb::Continue).unwrap_err());
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("queued") && body.contains("not waiting_for_operator"), "{body}");
    let (status, body) = refusal(c.control("999", ControlVerb::Continue).unwrap_err());
    assert_eq!(status, 404, "{body}");
    c.control(&first.id, ControlVerb::Abort).unwrap();
    wait_job(c, &first.id, "ended", |j| j.state.is_final());
}
