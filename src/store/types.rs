//! The values the run store takes and gives besides `Sample`: what a run is created with
//! (`RunInfo`), what its header holds (`RunHeader`), its lifecycle (`RunStatus`) and a logged
//! event (`StoredEvent`). Owns no SQL.

use serde::{Deserialize, Serialize};

use crate::pose::Pose;

/// What a new run is created with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The user's name for the mounted material ("red-plastic", "sample 17 — brushed steel").
    pub material_label: String,
    /// The rig config the run was captured with, as TOML text (kept verbatim).
    pub config_toml: String,
    /// The plan document as JSON text (format owned by `plan`; the store checks only that it is
    /// JSON). Replace it with `RunStore::set_plan_json`.
    pub plan_json: String,
    /// The plan's poses in plan order: pose `k` has plan index `k` (pass 0). Later passes of an
    /// adaptive plan add theirs with `RunStore::append_plan_poses`. May be empty.
    pub plan_poses: Vec<Pose>,
}

/// The header of a stored run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunHeader {
    pub material_label: String,
    pub config_toml: String,
    /// UTC creation time, RFC 3339 (`2026-12-13T13:55:08Z`), from SQLite's clock.
    pub created_utc: String,
    /// `CARGO_PKG_VERSION` of the gonio that created the run.
    pub gonio_version: String,
    /// The run file's schema version.
    pub schema_version: u32,
    pub status: RunStatus,
}

/// Where a run is in its life. Stored as its snake_case name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Created, nothing captured yet.
    Created,
    /// A capture is (or was, if the process died) running.
    Running,
    /// Paused by request; resumable.
    Paused,
    /// The capturing process died or was stopped by a signal; resumable on request only.
    Interrupted,
    /// Aborted or e-stopped by request; resumable.
    Aborted,
    /// The capture failed (e.g. a servo overload); resumable once the cause is fixed.
    Failed,
    /// Every plan index measured.
    Completed,
}

impl RunStatus {
    pub const ALL: [RunStatus; 7] = [
        RunStatus::Created,
        RunStatus::Running,
        RunStatus::Paused,
        RunStatus::Interrupted,
        RunStatus::Aborted,
        RunStatus::Failed,
        RunStatus::Completed,
    ];

    /// The stored name (`"interrupted"`).
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Created => "created",
            RunStatus::Running => "running",
            RunStatus::Paused => "paused",
            RunStatus::Interrupted => "interrupted",
            RunStatus::Aborted => "aborted",
            RunStatus::Failed => "failed",
            RunStatus::Completed => "completed",
        }
    }

    /// The status of a stored name, `None` for an unknown one.
    pub fn parse(s: &str) -> Option<RunStatus> {
        RunStatus::ALL.into_iter().find(|st| st.as_str() == s)
    }
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One entry of a run's event log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredEvent {
    /// Increasing id, in logging order.
    pub id: i64,
    /// UTC wall-clock time with milliseconds, RFC 3339 (`2026-12-13T13:55:08.123Z`).
    pub time_utc: String,
    /// Short machine-readable kind (`"retry"`, `"calibrated"`, `"resumed"`, …).
    pub kind: String,
    /// Human-readable message.
    pub message: String,
    /// Structured details; `null` when there are none.
    pub data: serde_json::Value,
}

/// How hard a commit works to survive failures (SQLite's `synchronous` in WAL mode).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    /// `synchronous=FULL` (the default, DESIGN §6): every commit is fsynced before
    /// `commit_sample` returns; survives the process being killed and the machine losing power.
    #[default]
    PowerLoss,
    /// `synchronous=NORMAL`: survives the process being killed at any instant (the WAL is in
    /// the OS's hands), but a power cut may lose the last commits. For scratch runs such as the
    /// trade-off study's, where fsync per sample would dominate wall time.
    ProcessCrash,
}
