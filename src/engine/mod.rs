//! engine: the per-pose capture loop (DESIGN §6) — soft-limit check, Sync Write, settle, read
//! actual angles, expose the bracket, compute the value, commit the sample, next pose — with
//! pause/abort/e-stop and a stream of events. Owns no HTTP (daemon) and no file formats (store).
//!
//! CONTRACT (lead): `Event`, `JobControl` and `capture` below are the interface the daemon and
//! the CLI use; their signatures are stable.

use serde::Serialize;

use crate::sample::Sample;

/// What the engine reports while it runs (server-sent events carry these as JSON).
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// The job started (or resumed) with `done` of `total` poses already measured.
    Started {
        run: String,
        done: usize,
        total: usize,
    },
    /// A calibration finished (white reference).
    Calibrated {
        rig_constant: [f64; 3],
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
    /// A recoverable problem (a retry, a flagged sample).
    Warning {
        message: String,
    },
    /// The job paused / resumed by request.
    Paused,
    Resumed,
    /// The job ended: `outcome` is "completed", "aborted", "stopped" (signal or e-stop) or "failed".
    Finished {
        outcome: String,
        done: usize,
        total: usize,
        rig_time_s: f64,
        wall_time_s: f64,
        message: Option<String>,
    },
}

mod calibrate;
mod open;
mod run;

pub use crate::control::{Command, JobControl};
pub use calibrate::{combine, WHITE_POSE, WHITE_REPEATS};
pub use run::{capture, CaptureJob, EngineError, Summary};
