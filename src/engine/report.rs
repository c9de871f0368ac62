//! What a capture is given and gives back: its `Setup` (operator, stored calibration), the
//! `Summary` of how it ended (whether the lamp's drift is corrected included, where its wall
//! time went: `WallSplit`) and the `EngineError` of why it failed. Owns these types; the loop
//! that fills them is `run`.

use crate::bus::BusCounters;
use crate::measure::{Calibration, MeasureError};
use crate::operator::{self, Operator, OperatorError};
use crate::rig::{Rig, RigError};
use crate::store::drift::DriftStatus;
use crate::store::StoreError;

use super::stored::{StoredCalibration, StoredError};
use super::Outcome;

/// How a capture ended.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub outcome: Outcome,
    pub done: usize,
    pub total: usize,
    /// Poses measured in this session (not counting those resumed over).
    pub measured_now: usize,
    /// Rig time of this session, seconds.
    pub rig_time_s: f64,
    pub wall_time_s: f64,
    /// Bus retries and timeouts in this session.
    pub retries: u64,
    pub timeouts: u64,
    /// Everything the bus client counted in this session.
    pub bus: BusCounters,
    /// Rig time of this session spent moving and settling (poses and calibration), seconds.
    pub motion_s: f64,
    /// Rig time of this session spent measuring poses (light, lit and dark frames), seconds.
    pub measure_s: f64,
    /// Σ of the lit poses' exposure times of this session, seconds (the shutter open).
    pub exposure_s: f64,
    /// Lit and dark frames taken for poses in this session.
    pub frames: usize,
    pub dark_frames: usize,
    /// Sync Reads the pose moves of this session needed to see the axes still.
    pub polls: u64,
    /// The run's calibration; `None` only when the job stopped before it had one.
    pub calibration: Option<Calibration>,
    /// Where the calibration came from: `{"kind": "measured"}` or a stored file's reference.
    pub calibration_source: serde_json::Value,
    /// Whether the lamp's drift is corrected (the run's sentinels, the largest ratio change);
    /// its `Display` is the report line.
    pub drift: DriftStatus,
    /// Where this session's wall time went, by the engine's steps.
    pub wall: WallSplit,
}

/// A session's wall time (the process's, not the rig's) by the engine's steps, each timed
/// around its calls, seconds. On the simulated rig the simulator answers inside them: its
/// servos in `motion_s`, its camera (rendering the frames) in `measure_s`. The rest of
/// `Summary::wall_time_s` is bring-up, calibration, sentinels, events and the loop itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct WallSplit {
    /// Moves: goals out, polls until settled (the bus client and what answers it).
    pub motion_s: f64,
    /// Brackets: the light, lit and dark frames, their merge (`measure`).
    pub measure_s: f64,
    /// Values from a pose's measurement: calibration, uncertainty budget, cells.
    pub value_s: f64,
    /// Commits of poses to the run file (SQLite; its fsyncs under `Durability::PowerLoss`).
    pub store_s: f64,
}

impl Summary {
    /// The report's drift line: `drift: corrected by 6 sentinels (…)` or `drift: uncorrected:
    /// the run has no sentinel poses (…)`.
    pub fn drift_line(&self) -> String {
        format!("drift:      {}", self.drift)
    }
}

/// Why a capture failed. The run file stays consistent and resumable in every case.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("run store: {0}")]
    Store(#[from] StoreError),
    #[error("{0}")]
    Rig(#[from] RigError),
    #[error("measurement: {0}")]
    Measure(#[from] MeasureError),
    #[error("plan pose {index} is unreachable: {reason} (nothing moved)")]
    Unreachable { index: usize, reason: String },
    #[error("plan: {0}")]
    Plan(String),
    #[error("the run file {path} holds a different plan ({stored} poses, the job has {given}); resume it with its own plan")]
    PlanMismatch { path: String, stored: usize, given: usize },
    #[error("{0} (nothing moved)")]
    Operator(#[from] OperatorError),
    #[error("{0} (nothing moved)")]
    Calibration(#[from] StoredError),
    #[error("{0}")]
    Io(String),
}

/// Who does the operator steps of a capture, and the stored calibration it uses instead of
/// measuring one (a resumed run keeps the calibration it already has).
pub struct Setup<'a> {
    pub operator: &'a mut dyn Operator,
    pub calibration: Option<&'a StoredCalibration>,
}

/// The operator `capture` uses: the simulator's API on a simulated rig; none on hardware (a
/// capture that must measure the white reference is then refused before anything moves).
pub fn default_operator(rig: &Rig) -> Box<dyn Operator> {
    match rig.sim() {
        Some(sim) => {
            Box::new(operator::Simulator::new(sim.clone(), rig.config().sim.material.clone()))
        }
        None => Box::new(operator::Absent {
            why: "this rig has no simulator and the caller gave no operator".into(),
        }),
    }
}
