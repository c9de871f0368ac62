//! The daemon's one boundary to the instrument: turn a job request into a plan, run a capture,
//! read the rig's status, stop motion, count and export a run. `runner::EngineBackend`
//! implements it over `engine`, `rig`, `plan` and `store`; the daemon itself (HTTP, auth, queue,
//! persistence, events, signals) only sees this trait.

use std::path::{Path, PathBuf};

use futures::future::BoxFuture;
use serde_json::Value;
use tokio::sync::broadcast;

use crate::engine::{Event, JobControl, StoredCalibration};
use crate::operator::Remote;

/// Where a job's poses come from, as the request gave it (still unparsed JSON).
#[derive(Clone, Debug)]
pub enum PlanSource {
    /// A plan document (`gonio plan` output).
    Plan(Value),
    /// A strategy spec the planner turns into a plan for this rig.
    Strategy(Value),
}

/// A plan ready to run.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The resolved plan document, stored with the job so a resume measures the same poses.
    pub plan: Value,
    /// Poses in the plan.
    pub total: usize,
    /// The planner's rig-time estimate, seconds.
    pub estimate_rig_s: Option<f64>,
}

/// Why a request could not become a plan. Both are the client's fault (4xx).
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    /// The document does not parse as a plan / strategy spec, or is empty.
    #[error("{0}")]
    Invalid(String),
    /// Poses the rig cannot reach, each with its reason.
    #[error("{} of the plan's poses are unreachable", .0.len())]
    Unreachable(Vec<Value>),
}

/// One capture attempt.
#[derive(Clone, Debug)]
pub struct RunRequest {
    pub plan: Value,
    /// The run file (`<state>/runs/<name>.gonio`).
    pub out: PathBuf,
    pub label: String,
    /// Continue at the first unmeasured plan index of an existing run.
    pub resume: bool,
    /// A stored calibration to use instead of measuring the white reference.
    pub calibration: Option<StoredCalibration>,
    /// The job's operator: its steps wait for `POST /v1/jobs/{id}/continue` (when the backend
    /// asks a person rather than the simulator).
    pub operator: Remote,
}

/// How a capture attempt ended: the engine's outcome.
pub use crate::engine::Outcome;

/// What a capture attempt reports when it returns (the rig thread's answer too).
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// How the engine (or the e-stop's cut) ended it.
    pub outcome: Outcome,
    pub done: usize,
    pub total: usize,
    pub rig_time_s: f64,
    pub wall_time_s: f64,
    /// Why it stopped, when the engine did not say it itself.
    pub message: Option<String>,
}

/// Formats of `GET /v1/runs/{id}/export`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExportFormat {
    Csv,
    Json,
}

impl ExportFormat {
    pub fn content_type(self) -> &'static str {
        match self {
            ExportFormat::Csv => "text/csv; charset=utf-8",
            ExportFormat::Json => "application/json",
        }
    }
}

/// One capture attempt as a backend runs it: the job's request, its pause/abort control and
/// where the engine's events go.
#[derive(Clone, Copy)]
pub struct Attempt<'a> {
    pub req: &'a RunRequest,
    pub control: &'a JobControl,
    pub events: &'a broadcast::Sender<Event>,
}

/// The instrument as the daemon drives it. Implementations own the rig (one bus, one camera).
pub trait Backend: Send + Sync + 'static {
    /// Parses and checks a job's plan (reachability included) without moving anything.
    fn prepare(&self, source: &PlanSource) -> Result<Prepared, PrepareError>;

    /// Checks a job's stored calibration against the rig (fingerprint, age); the error says
    /// why it is refused. The engine checks it again when the job starts.
    fn check_calibration(&self, _calibration: &StoredCalibration) -> Result<(), String> {
        Ok(())
    }

    /// Runs one capture attempt to its end, sending engine events to `events`. `Err` is a
    /// failure before or outside the engine's own `Finished` report (e.g. the rig would not
    /// open); it is recorded as the job's failure message.
    fn run<'a>(&'a self, attempt: Attempt<'a>) -> BoxFuture<'a, Result<RunSummary, String>>;

    /// The rig's live status as JSON, or `Ok(None)` when a capture holds the rig right now.
    fn status(&self) -> BoxFuture<'_, Result<Option<Value>, String>>;

    /// Goal := present position on every axis, then each axis's goal and present position as
    /// the devices report them once at rest (or when `settle_within` has passed). Only called
    /// when no capture holds the rig.
    fn stop_motion(
        &self,
        settle_within: std::time::Duration,
    ) -> BoxFuture<'_, Result<Value, String>>;

    /// The camera's latest frame, if any was taken.
    fn last_frame(&self) -> Option<crate::camera::TakenFrame> {
        None
    }

    /// Plan indices already measured in a run file, if it exists and opens.
    fn measured(&self, run: &Path) -> Option<usize>;

    /// The run file as CSV (DESIGN §7) or JSON bytes.
    fn export(&self, run: &Path, format: ExportFormat) -> Result<Vec<u8>, String>;
}
