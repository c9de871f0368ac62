//! The rig's own thread: one `rig::Rig` (and, for port "sim", the in-process simulator) on a
//! dedicated single-threaded tokio runtime, driven by commands (capture, refresh status, stop
//! motion). HTTP load on the daemon's runtime cannot delay the rig's timing, and with a virtual
//! clock (paused tokio time) a simulated capture's rig time is exact and independent of load.
//! An e-stop does not wait for the engine: the capture is cut at its next await point (after a
//! short grace in which the engine stops by itself), then motion is stopped and read back.
//! Owns the thread and its command loop; what the commands mean is `engine` and `rig`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use serde_json::{json, Value};
use tokio::sync::{broadcast, mpsc, oneshot, watch};

use super::backend::RunSummary;
use crate::camera::LastFrame;
use crate::config::RigConfig;
use crate::engine::{
    self, CaptureJob, Command, Event, JobControl, Outcome, Setup, StoredCalibration,
};
use crate::operator::Operator;
use crate::rig::{Rig, RigStatus};
use crate::store::{RunStatus, RunStore};

/// After an e-stop the engine may wind down by itself this long (rig time): while it moves it
/// stops motion at once and returns within a few bus transactions. Past it (the engine is
/// exposing or writing, nothing moves) the capture is cut where it waits.
const CUT_AFTER: Duration = Duration::from_millis(20);

/// How the simulated rig's clock runs (ignored for hardware).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimClock {
    /// Real time × the factor (1 = real time).
    Scaled(f64),
    /// A virtual clock: tokio's paused time on the rig thread, advanced whenever the rig waits.
    /// Captures run as fast as the CPU allows; rig time is exact and deterministic.
    Virtual,
}

/// A command to the rig thread.
pub enum RigCmd {
    Capture {
        job: Box<CaptureJob>,
        /// Who does the operator steps; `None`: the engine's default (the simulator's API).
        operator: Option<Box<dyn Operator>>,
        calibration: Option<Box<StoredCalibration>>,
        control: JobControl,
        events: broadcast::Sender<Event>,
        reply: oneshot::Sender<Result<RunSummary, String>>,
    },
    Refresh {
        reply: oneshot::Sender<Result<RigStatus, String>>,
    },
    /// Stop motion, then read it back until every axis is at rest or `settle_within` (wall
    /// time) has passed. Queued behind a running capture, which an e-stop cuts short.
    Stop {
        settle_within: Duration,
        reply: oneshot::Sender<Result<Value, String>>,
    },
}

/// The handle the daemon keeps: the command channel, the rig's status watch, whether a capture
/// holds the rig, and (simulated rigs) the simulator for ground-truth checks.
pub struct RigThread {
    pub tx: mpsc::UnboundedSender<RigCmd>,
    pub status: watch::Receiver<RigStatus>,
    /// The camera's latest frame (the dashboard's picture of the region of interest).
    pub frame: LastFrame,
    pub busy: Arc<AtomicBool>,
    pub sim: Option<gonio_sim::SimRig>,
}

/// Starts the rig thread and opens the rig on it (nothing moves).
pub async fn start(config: RigConfig, clock: SimClock) -> Result<RigThread, String> {
    let simulated = config.bus.port == "sim";
    if !simulated && clock != SimClock::Scaled(1.0) {
        return Err(format!(
            "a time scale or virtual clock needs the simulated rig (bus.port = \"sim\"), not {:?}",
            config.bus.port
        ));
    }
    let (tx, rx) = mpsc::unbounded_channel();
    let (open_tx, open_rx) = oneshot::channel();
    let busy = Arc::new(AtomicBool::new(false));
    let busy2 = busy.clone();
    std::thread::Builder::new()
        .name("gonio-rig".into())
        .spawn(move || {
            let mut b = tokio::runtime::Builder::new_current_thread();
            b.enable_all();
            if clock == SimClock::Virtual {
                b.start_paused(true);
            }
            let rt = match b.build() {
                Ok(rt) => rt,
                Err(e) => {
                    let _ = open_tx.send(Err(format!("rig runtime: {e}")));
                    return;
                }
            };
            rt.block_on(run(config, clock, rx, open_tx, busy2));
        })
        .map_err(|e| format!("starting the rig thread: {e}"))?;
    let (status, frame, sim) =
        open_rx.await.map_err(|_| "the rig thread died while opening the rig".to_owned())??;
    Ok(RigThread { tx, status, frame, busy, sim })
}

type Opened = Result<(watch::Receiver<RigStatus>, LastFrame, Option<gonio_sim::SimRig>), String>;

async fn run(
    config: RigConfig,
    clock: SimClock,
    mut rx: mpsc::UnboundedReceiver<RigCmd>,
    open_tx: oneshot::Sender<Opened>,
    busy: Arc<AtomicBool>,
) {
    let scale = match clock {
        SimClock::Scaled(s) => s,
        SimClock::Virtual => 1.0,
    };
    let mut rig = match Rig::open_scaled(&config, scale).await {
        Ok(r) => r,
        Err(e) => {
            let _ = open_tx.send(Err(e.to_string()));
            return;
        }
    };
    if open_tx.send(Ok((rig.status_watch(), rig.last_frame(), rig.sim().cloned()))).is_err() {
        return;
    }
    // Rig time at which the last capture saw its e-stop (the stop's request time).
    let mut estop_seen: Option<f64> = None;
    while let Some(cmd) = rx.recv().await {
        match cmd {
            RigCmd::Capture { job, operator, calibration, control, events, reply } => {
                busy.store(true, Ordering::SeqCst);
                let mut operator = operator.unwrap_or_else(|| engine::default_operator(&rig));
                let setup =
                    Setup { operator: operator.as_mut(), calibration: calibration.as_deref() };
                let (r, seen) = capture(&mut rig, &job, setup, &control, &events, scale).await;
                estop_seen = seen;
                busy.store(false, Ordering::SeqCst);
                drop(events); // the daemon's forwarder ends when every sender is gone
                let _ = reply.send(r);
            }
            RigCmd::Refresh { reply } => {
                let _ = reply.send(rig.refresh_status().await.map_err(|e| e.to_string()));
            }
            RigCmd::Stop { settle_within, reply } => {
                let requested = estop_seen.take().unwrap_or_else(|| rig.now_s());
                let within = settle_within.mul_f64(scale);
                let _ = reply.send(stop_and_read_back(&mut rig, requested, within).await);
            }
        }
    }
}

/// Runs one capture; an e-stop cuts it (see [`CUT_AFTER`]). Returns how it ended and the rig
/// time the e-stop was seen at, if one came.
async fn capture(
    rig: &mut Rig,
    job: &CaptureJob,
    setup: Setup<'_>,
    control: &JobControl,
    events: &broadcast::Sender<Event>,
    scale: f64,
) -> (Result<RunSummary, String>, Option<f64>) {
    let clock = rig.clock();
    let (rig_start, wall_start) = (clock.now_s(), std::time::Instant::now());
    let mut rx = control.subscribe();
    let mut seen = None;
    let ended = {
        let cap = engine::capture_with(rig, job, setup, control, events);
        tokio::pin!(cap);
        tokio::select! {
            r = &mut cap => Some(r),
            Ok(_) = rx.wait_for(|c| *c == Command::EStop) => {
                seen = Some(clock.now_s());
                tokio::time::timeout(CUT_AFTER.div_f64(scale), &mut cap).await.ok()
            }
        }
    };
    let rig_time_s = clock.now_s() - rig_start;
    let wall_time_s = wall_start.elapsed().as_secs_f64();
    let stopped = |message: Option<String>| {
        let (done, total) = run_counts(job);
        RunSummary { outcome: Outcome::Stopped, done, total, rig_time_s, wall_time_s, message }
    };
    let end = match ended {
        Some(Ok(s)) => Ok(RunSummary {
            outcome: s.outcome,
            done: s.done,
            total: s.total,
            rig_time_s: s.rig_time_s,
            wall_time_s: s.wall_time_s,
            message: None,
        }),
        // Stopped by the e-stop, then an error on the way out (e.g. a run stopped before its
        // calibration was measured): still an e-stop, resumable.
        Some(Err(e)) if seen.is_some() => Ok(stopped(Some(format!("e-stop ({e})")))),
        Some(Err(e)) => Err(e.to_string()),
        None => {
            let message = "e-stop: the capture was cut while nothing moved; the pose in \
                           flight is measured again on resume";
            cut_capture(rig, job).await;
            let end = stopped(Some(message.to_owned()));
            let _ = events.send(Event::Finished {
                outcome: end.outcome,
                done: end.done,
                total: end.total,
                rig_time_s,
                wall_time_s,
                message: end.message.clone(),
            });
            Ok(end)
        }
    };
    (end, seen)
}

/// After cutting a capture: motion stopped (it was not moving, but make sure), light off, the
/// run file marked interrupted (resumable).
async fn cut_capture(rig: &mut Rig, job: &CaptureJob) {
    if let Err(e) = rig.stop_motion().await {
        tracing::error!("e-stop: stopping motion: {e}");
    }
    let (_, mut light) = rig.optics();
    if let Err(e) = crate::measure::Light::set_on(&mut light, false).await {
        tracing::error!("e-stop: switching the light off: {e}");
    }
    if let Err(e) = RunStore::open(&job.out).and_then(|s| s.set_status(RunStatus::Interrupted)) {
        tracing::warn!("e-stop: marking {} interrupted: {e}", job.out.display());
    }
}

/// Measured plan indices and plan length of the job's run file (0, the plan's length if it
/// does not open).
fn run_counts(job: &CaptureJob) -> (usize, usize) {
    let store = RunStore::open(&job.out).ok();
    let done = store.as_ref().and_then(|s| s.measured_count().ok()).unwrap_or(0) as usize;
    let total = store.as_ref().and_then(|s| s.plan_len().ok()).map(|n| n as usize);
    (done, total.unwrap_or(job.plan.poses.len()))
}

/// Stops motion ([`Rig::stop_motion`]) and reads it back until every axis is still
/// ([`Rig::hold_still`], at most `within` of rig time). `requested` is the rig time of the
/// request; the report gives it, the stop, and the read that found the rig still.
async fn stop_and_read_back(
    rig: &mut Rig,
    requested: f64,
    within: Duration,
) -> Result<Value, String> {
    let stop_rig_s = rig.now_s();
    rig.stop_motion().await.map_err(|e| e.to_string())?;
    let r = rig.hold_still(within).await.map_err(|e| e.to_string())?;
    Ok(json!({
        "axes": r.axes,
        "still": r.still,
        "request_rig_s": requested,
        "stop_rig_s": stop_rig_s,
        "still_rig_s": r.still_rig_s,
        "stop_ms": (r.still_rig_s - requested) * 1e3,
        "settle_rig_s": r.still_rig_s - stop_rig_s,
        "reads": r.reads,
    }))
}
