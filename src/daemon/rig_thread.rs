//! The rig's own thread: one `rig::Rig` (and, for port "sim", the in-process simulator) on a
//! dedicated single-threaded tokio runtime, driven by commands (capture, refresh status, stop
//! motion). HTTP load on the daemon's runtime cannot delay the rig's timing, and with a virtual
//! clock (paused tokio time) a simulated capture's rig time is exact and independent of load.
//! Owns the thread and its command loop; what the commands mean is `engine` and `rig`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use gonio_protocol::table::x_series;
use serde_json::{json, Value};
use tokio::sync::{broadcast, mpsc, oneshot, watch};

use crate::config::RigConfig;
use crate::engine::{self, CaptureJob, Event, JobControl, Setup, StoredCalibration, Summary};
use crate::operator::Operator;
use crate::rig::{Rig, RigStatus};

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
        reply: oneshot::Sender<Result<Summary, String>>,
    },
    Refresh {
        reply: oneshot::Sender<Result<RigStatus, String>>,
    },
    /// Stop motion, then read it back until every axis is at rest or `settle_within` (wall
    /// time) has passed.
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
    let (status, sim) =
        open_rx.await.map_err(|_| "the rig thread died while opening the rig".to_owned())??;
    Ok(RigThread { tx, status, busy, sim })
}

type Opened = Result<(watch::Receiver<RigStatus>, Option<gonio_sim::SimRig>), String>;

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
    if open_tx.send(Ok((rig.status_watch(), rig.sim().cloned()))).is_err() {
        return;
    }
    while let Some(cmd) = rx.recv().await {
        match cmd {
            RigCmd::Capture { job, operator, calibration, control, events, reply } => {
                busy.store(true, Ordering::SeqCst);
                let mut operator = operator.unwrap_or_else(|| engine::default_operator(&rig));
                let setup =
                    Setup { operator: operator.as_mut(), calibration: calibration.as_deref() };
                let r = engine::capture_with(&mut rig, &job, setup, &control, &events).await;
                busy.store(false, Ordering::SeqCst);
                drop(events); // the daemon's forwarder ends when every sender is gone
                let _ = reply.send(r.map_err(|e| e.to_string()));
            }
            RigCmd::Refresh { reply } => {
                let _ = reply.send(rig.refresh_status().await.map_err(|e| e.to_string()));
            }
            RigCmd::Stop { settle_within, reply } => {
                let _ = reply.send(stop_and_read_back(&mut rig, settle_within).await);
            }
        }
    }
}

/// Goal := present on every axis, then reads Goal Position, Present Position and Moving back
/// from each servo (the devices' own registers, not the rig's bookkeeping) until every axis is
/// at rest — a profile decelerates past the stop point and returns — or `settle_within` of wall
/// time has passed. Each axis also says whether it was still moving right after the stop.
async fn stop_and_read_back(rig: &mut Rig, settle_within: Duration) -> Result<Value, String> {
    let t0 = std::time::Instant::now();
    let rig_t0 = rig.now_s();
    rig.stop_motion().await.map_err(|e| e.to_string())?;
    let ids: Vec<u8> = rig.config().axes.iter().map(|a| a.id).collect();
    let names: Vec<String> = rig.config().axes.iter().map(|a| a.name.clone()).collect();
    let mut moving_at_stop: Option<Vec<bool>> = None;
    loop {
        let (goal, present, moving) = read_axes(rig, &ids).await?;
        let first = moving_at_stop.get_or_insert_with(|| moving.clone()).clone();
        if !moving.iter().any(|m| *m) || t0.elapsed() >= settle_within {
            let axes: Vec<Value> = (0..ids.len())
                .map(|i| {
                    json!({
                        "name": names[i],
                        "id": ids[i],
                        "goal_ticks": goal[i],
                        "present_ticks": present[i],
                        "moving": moving[i],
                        "moving_at_stop": first[i],
                    })
                })
                .collect();
            return Ok(json!({ "axes": axes, "settle_rig_s": rig.now_s() - rig_t0 }));
        }
        rig.sleep(Duration::from_millis(10)).await;
    }
}

/// Goal Position, Present Position and Moving of each axis, from the devices.
async fn read_axes(rig: &mut Rig, ids: &[u8]) -> Result<(Vec<i32>, Vec<i32>, Vec<bool>), String> {
    let bus = rig.bus();
    let goal =
        bus.sync_read_i32(x_series::GOAL_POSITION.addr, ids).await.map_err(|e| e.to_string())?;
    let present =
        bus.sync_read_i32(x_series::PRESENT_POSITION.addr, ids).await.map_err(|e| e.to_string())?;
    let mut moving = Vec::with_capacity(ids.len());
    for id in ids {
        moving.push(bus.read_u8(*id, x_series::MOVING.addr).await.map_err(|e| e.to_string())? != 0);
    }
    Ok((
        goal.into_iter().map(|g| g.1).collect(),
        present.into_iter().map(|p| p.1).collect(),
        moving,
    ))
}
