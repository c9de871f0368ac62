//! engine: the per-pose capture loop (DESIGN §6) — soft-limit check, Sync Write, settle, read
//! actual angles, expose the bracket, compute the value, commit the sample, next pose — with
//! pause/abort/e-stop, operator steps (`operator`) and a stream of events. Owns no HTTP (daemon)
//! and no run-file format (store).
//!
//! CONTRACT (lead): `Event`, `JobControl` and `capture` below are the interface the daemon and
//! the CLI use; their signatures are stable.

use serde::{Deserialize, Serialize};

use crate::operator::Step;
use crate::sample::Sample;
use crate::store::RunStatus;

/// How a capture ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Every plan index measured.
    Completed,
    /// Stopped by request (abort, Ctrl-C); motion stopped, run resumable.
    Aborted,
    /// E-stopped (or a signal through the daemon): motion stopped, run resumable.
    Stopped,
    /// An error stopped it; the run stays resumable once the cause is fixed.
    Failed,
}

impl Outcome {
    /// The snake_case name (`"completed"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Aborted => "aborted",
            Outcome::Stopped => "stopped",
            Outcome::Failed => "failed",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Lets callers (and tests) compare with the name: `summary.outcome == "completed"`.
impl PartialEq<&str> for Outcome {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

impl From<Outcome> for RunStatus {
    fn from(o: Outcome) -> Self {
        match o {
            Outcome::Completed => RunStatus::Completed,
            Outcome::Aborted => RunStatus::Aborted,
            Outcome::Stopped => RunStatus::Interrupted,
            Outcome::Failed => RunStatus::Failed,
        }
    }
}

/// What the engine reports while it runs (server-sent events carry these as JSON).
// `Sample` carries its uncertainty budget (~330 bytes); a few events per pose, not worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// The job started (or resumed) with `done` of `total` poses already measured.
    Started {
        run: String,
        done: usize,
        total: usize,
    },
    /// The run has its calibration: measured now, or a stored one (`source` says which).
    Calibrated {
        rig_constant: [f64; 3],
        source: serde_json::Value,
    },
    /// The engine waits for the operator to do `step` (nothing moves, the light is off).
    WaitingForOperator {
        step: Step,
        instruction: String,
    },
    /// The operator did `step`; the job goes on.
    OperatorDone {
        step: Step,
    },
    /// After each committed pose.
    Progress {
        done: usize,
        total: usize,
        rig_time_s: f64,
        wall_time_s: f64,
        eta_rig_s: f64,
    },
    /// The sample just committed.
    Sample(Sample),
    /// A sentinel pose measured (`[capture] sentinel_every`): its ratio to the run's first
    /// sentinel per channel; `flags` ≠ 0 when it is not used for the drift correction.
    Sentinel {
        seq: u32,
        rig_time_s: f64,
        ratio: [f64; 3],
        flags: u32,
    },
    /// A recoverable problem (a retry, a flagged sample).
    Warning {
        message: String,
    },
    /// The job paused / resumed by request.
    Paused,
    Resumed,
    /// The job ended.
    Finished {
        outcome: Outcome,
        done: usize,
        total: usize,
        rig_time_s: f64,
        wall_time_s: f64,
        message: Option<String>,
    },
}

mod calibrate;
mod open;
mod report;
mod run;
mod sentinel;
mod stored;

pub use crate::control::{Command, JobControl};
pub use calibrate::{calibrate, combine, WHITE_POSE, WHITE_REPEATS};
pub use report::{default_operator, EngineError, Setup, Summary, WallSplit};
pub use run::{capture, capture_with, CaptureJob};
pub use stored::{
    unix_now_s, CalibrationFile, Fingerprint, StoredCalibration, StoredError, CALIBRATION_FORMAT,
    CALIBRATION_VERSION,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcomes_map_to_run_statuses_and_serialize_snake_case() {
        let all = [Outcome::Completed, Outcome::Aborted, Outcome::Stopped, Outcome::Failed];
        let statuses: Vec<RunStatus> = all.iter().map(|&o| o.into()).collect();
        assert_eq!(
            statuses,
            [RunStatus::Completed, RunStatus::Aborted, RunStatus::Interrupted, RunStatus::Failed]
        );
        for o in all {
            let v = serde_json::to_value(o).unwrap();
            assert_eq!(v, serde_json::Value::String(o.as_str().into()));
            assert_eq!(serde_json::from_value::<Outcome>(v).unwrap(), o);
        }
        assert!(serde_json::from_str::<Outcome>("\"done\"").is_err());
    }
}
