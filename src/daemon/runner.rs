//! `EngineBackend`: the daemon's `Backend` over the real instrument — `plan` for requests,
//! `engine::capture` on one `rig::Rig` for jobs, `store` for run files and `export` for their
//! CSV/JSON. The only daemon module that knows those modules' APIs; the rig itself runs on
//! `rig_thread`.

use std::path::Path;
use std::sync::atomic::Ordering;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use futures::future::BoxFuture;
use serde_json::{json, Value};
use tokio::sync::oneshot;

use super::backend::{
    Attempt, Backend, ExportFormat, Outcome, PlanSource, PrepareError, Prepared, RunSummary,
};
pub use super::rig_thread::SimClock;
use super::rig_thread::{self, RigCmd, RigThread};
use crate::config::RigConfig;
use crate::engine::{CaptureJob, StoredCalibration};
use crate::operator::Operator;
use crate::plan::{Plan, Planner, StrategySpec};
use crate::store::RunStore;

/// Why the rig could not be opened.
#[derive(Debug, thiserror::Error)]
#[error("opening the rig: {0}")]
pub struct OpenError(String);

/// Status reads from the bus at most this often; in between (and during a capture) the rig's
/// last published status is returned.
const REFRESH_EVERY: Duration = Duration::from_millis(200);
const REFRESH_TIMEOUT: Duration = Duration::from_secs(2);

/// The real instrument: the rig on its own thread and a planner for its config.
pub struct EngineBackend {
    config: RigConfig,
    planner: Planner,
    rig: RigThread,
    last_refresh: Mutex<Option<Instant>>,
    /// Operator steps wait for `continue` (hardware; a simulated rig when asked), rather than
    /// the simulator mounting through its API.
    ask_operator: bool,
}

impl EngineBackend {
    /// Opens the rig of `config` on its own thread (for port "sim", the in-process simulator
    /// with `clock`). Nothing moves.
    pub async fn open(config: RigConfig, clock: SimClock) -> Result<Self, OpenError> {
        let planner = Planner::new(&config);
        let ask_operator = config.bus.port != "sim";
        let rig = rig_thread::start(config.clone(), clock).await.map_err(OpenError)?;
        Ok(Self { config, planner, rig, last_refresh: Mutex::new(None), ask_operator })
    }

    /// On a simulated rig: the jobs' operator steps wait for `continue` as on hardware (the
    /// simulator does not mount the white reference itself), so a test or a rehearsal plays
    /// the operator. Hardware always asks.
    pub fn asking_the_operator(mut self) -> Self {
        self.ask_operator = true;
        self
    }

    /// The in-process simulator behind a simulated rig (its ground truth), if any.
    pub fn sim(&self) -> Option<&gonio_sim::SimRig> {
        self.rig.sim.as_ref()
    }

    fn cached_status(&self, read: &str) -> Result<Option<Value>, String> {
        let mut v = serde_json::to_value(&*self.rig.status.borrow()).map_err(|e| e.to_string())?;
        v["read"] = json!(read);
        Ok(Some(v))
    }

    /// Every unreachable pose of `plan`, with index, pose, rule and reason.
    fn unreachable(&self, plan: &Plan) -> Vec<Value> {
        plan.poses
            .iter()
            .enumerate()
            .filter_map(|(index, pose)| {
                self.planner.kinematics.check(pose).err().map(|r| {
                    json!({"index": index, "pose": pose, "rule": r.rule(), "reason": r.to_string()})
                })
            })
            .collect()
    }
}

impl Backend for EngineBackend {
    fn prepare(&self, source: &PlanSource) -> Result<Prepared, PrepareError> {
        let invalid = |e: &dyn std::fmt::Display| PrepareError::Invalid(e.to_string());
        let plan = match source {
            PlanSource::Plan(v) => {
                let mut plan =
                    Plan::from_json_str(&v.to_string(), "`plan`").map_err(|e| invalid(&e))?;
                let bad = self.unreachable(&plan);
                if !bad.is_empty() {
                    return Err(PrepareError::Unreachable(bad));
                }
                if plan.estimate.is_none() {
                    let home = self.planner.kinematics.home_ticks();
                    plan.estimate = self.planner.estimate(&plan.poses, &home).ok();
                }
                plan
            }
            PlanSource::Strategy(v) => {
                let spec: StrategySpec = serde_json::from_value(v.clone())
                    .map_err(|e| invalid(&format!("`strategy`: {e}")))?;
                if matches!(spec, StrategySpec::List(_) | StrategySpec::Poses) {
                    return Err(invalid(&format!(
                        "`strategy` kind {:?} reads poses from a file; send them as `plan` instead",
                        spec.name()
                    )));
                }
                let plan = self.planner.plan(&spec).map_err(|e| invalid(&e))?;
                if plan.poses.is_empty() && !plan.rejected.is_empty() {
                    let reasons = plan
                        .rejected
                        .iter()
                        .enumerate()
                        .map(|(index, r)| {
                            json!({"index": index, "pose": r.pose, "rule": r.reason.rule(), "reason": r.reason.to_string()})
                        })
                        .collect();
                    return Err(PrepareError::Unreachable(reasons));
                }
                plan
            }
        };
        if plan.poses.is_empty() {
            return Err(PrepareError::Invalid("the plan has no poses".into()));
        }
        let estimate_rig_s = plan.estimate.as_ref().map(|e| e.total_s);
        let total = plan.poses.len();
        let plan = serde_json::to_value(&plan).map_err(|e| invalid(&e))?;
        Ok(Prepared { plan, total, estimate_rig_s })
    }

    fn run<'a>(&'a self, attempt: Attempt<'a>) -> BoxFuture<'a, Result<RunSummary, String>> {
        let Attempt { req, control, events } = attempt;
        Box::pin(async move {
            let plan: Plan = serde_json::from_value(req.plan.clone())
                .map_err(|e| format!("the job's stored plan does not parse: {e}"))?;
            let job = CaptureJob {
                plan,
                out: req.out.clone(),
                label: req.label.clone(),
                resume: req.resume && req.out.exists(),
                durability: crate::store::Durability::PowerLoss,
            };
            let operator =
                self.ask_operator.then(|| Box::new(req.operator.clone()) as Box<dyn Operator>);
            let (reply, rx) = oneshot::channel();
            let cmd = RigCmd::Capture {
                job: Box::new(job),
                operator,
                calibration: req.calibration.clone().map(Box::new),
                control: control.clone(),
                events: events.clone(),
                reply,
            };
            self.rig.tx.send(cmd).map_err(|_| "the rig thread has stopped".to_owned())?;
            let mut s =
                rx.await.map_err(|_| "the rig thread stopped during the capture".to_owned())??;
            if s.message.is_none() && s.outcome == Outcome::Failed {
                s.message = Some("the engine failed".to_owned());
            }
            Ok(s)
        })
    }

    fn check_calibration(&self, calibration: &StoredCalibration) -> Result<(), String> {
        calibration.check(&self.config, crate::engine::unix_now_s()).map_err(|e| e.to_string())
    }

    fn status(&self) -> BoxFuture<'_, Result<Option<Value>, String>> {
        Box::pin(async move {
            if self.rig.busy.load(Ordering::SeqCst) {
                return self.cached_status("capture");
            }
            {
                let mut last = self.last_refresh.lock().unwrap_or_else(|p| p.into_inner());
                if last.is_some_and(|t| t.elapsed() < REFRESH_EVERY) {
                    return self.cached_status("recent");
                }
                *last = Some(Instant::now());
            }
            let (reply, rx) = oneshot::channel();
            self.rig
                .tx
                .send(RigCmd::Refresh { reply })
                .map_err(|_| "the rig thread has stopped".to_owned())?;
            match tokio::time::timeout(REFRESH_TIMEOUT, rx).await {
                Ok(Ok(Ok(st))) => {
                    let mut v = serde_json::to_value(&st).map_err(|e| e.to_string())?;
                    v["read"] = json!("bus");
                    Ok(Some(v))
                }
                Ok(Ok(Err(e))) => Err(e),
                // A capture took the rig meanwhile, or the bus is slow: the last known status.
                Ok(Err(_)) | Err(_) => self.cached_status("capture"),
            }
        })
    }

    fn stop_motion(&self, settle_within: Duration) -> BoxFuture<'_, Result<Value, String>> {
        Box::pin(async move {
            let (reply, rx) = oneshot::channel();
            self.rig
                .tx
                .send(RigCmd::Stop { settle_within, reply })
                .map_err(|_| "the rig thread has stopped".to_owned())?;
            rx.await.map_err(|_| "the rig thread stopped".to_owned())?
        })
    }

    fn measured(&self, run: &Path) -> Option<usize> {
        measured(run)
    }

    fn last_frame(&self) -> Option<crate::camera::TakenFrame> {
        self.rig.frame.get()
    }

    fn export(&self, run: &Path, format: ExportFormat) -> Result<Vec<u8>, String> {
        export(run, format)
    }
}

/// Plan indices measured in the run file at `run`, if it opens.
pub fn measured(run: &Path) -> Option<usize> {
    if !run.exists() {
        return None;
    }
    RunStore::open(run).ok()?.measured_count().ok().map(|n| n as usize)
}

/// The run as CSV (DESIGN §7 columns) or as the export module's JSON document.
pub fn export(run: &Path, format: ExportFormat) -> Result<Vec<u8>, String> {
    let store = RunStore::open(run).map_err(|e| e.to_string())?;
    match format {
        ExportFormat::Csv => crate::export::run_csv(&store).map_err(|e| e.to_string()),
        ExportFormat::Json => crate::export::run_json_string(&store)
            .map(String::into_bytes)
            .map_err(|e| e.to_string()),
    }
}
