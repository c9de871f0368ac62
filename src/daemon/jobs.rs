//! Job records and their durable store: the `JobState` machine, the `JobView` the API and the
//! CLI exchange, and `JobDb`, a small SQLite file (`<state>/jobs.db`, WAL, synchronous=FULL)
//! so a restarted daemon knows what was running. Owns no queue logic (`state`) and no HTTP.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rusqlite::{params, Connection, OptionalExtension};
use serde::{Deserialize, Serialize};

use crate::engine::StoredCalibration;

/// Where a job is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Waiting for the rig.
    Queued,
    /// The engine is capturing it.
    Running,
    /// Paused by request; the rig is held by the job.
    Paused,
    /// Waits for the operator's step (`operator` in the view says which): the light is off,
    /// nothing moves; `continue` goes on, `abort` stops.
    WaitingForOperator,
    /// Every plan index is measured.
    Completed,
    /// Stopped by request (`abort`); the run stays resumable.
    Aborted,
    /// The engine failed (hardware error, camera, store); the run stays resumable.
    Failed,
    /// Stopped by a signal, an e-stop or a daemon crash; resumes only when asked.
    Interrupted,
}

impl JobState {
    /// True for states after which nothing happens until someone asks.
    pub fn is_final(self) -> bool {
        !matches!(
            self,
            JobState::Queued | JobState::Running | JobState::Paused | JobState::WaitingForOperator
        )
    }

    /// True when `resume` continues the job from its run store.
    pub fn is_resumable(self) -> bool {
        matches!(self, JobState::Interrupted | JobState::Aborted | JobState::Failed)
    }

    /// The lower-case name used in the API and in `jobs.db`.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Paused => "paused",
            JobState::WaitingForOperator => "waiting_for_operator",
            JobState::Completed => "completed",
            JobState::Aborted => "aborted",
            JobState::Failed => "failed",
            JobState::Interrupted => "interrupted",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "queued" => JobState::Queued,
            "running" => JobState::Running,
            "paused" => JobState::Paused,
            "waiting_for_operator" => JobState::WaitingForOperator,
            "completed" => JobState::Completed,
            "aborted" => JobState::Aborted,
            "failed" => JobState::Failed,
            "interrupted" => JobState::Interrupted,
            _ => return None,
        })
    }
}

impl std::fmt::Display for JobState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A job as `GET /v1/jobs/{id}` shows it (and `gonio jobs` reads it back).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobView {
    pub id: String,
    /// The output name: the run lives at `<state>/runs/<name>.gonio`.
    pub name: String,
    /// The material label stored in the run.
    pub label: String,
    pub state: JobState,
    /// Plan indices measured so far.
    pub done: usize,
    /// Poses in the plan.
    pub total: usize,
    /// The planner's estimate of the rig time, seconds.
    pub estimate_rig_s: Option<f64>,
    /// Rig time and wall time of the latest attempt, seconds.
    pub rig_time_s: Option<f64>,
    pub wall_time_s: Option<f64>,
    /// Why the job stopped, when it did not complete.
    pub message: Option<String>,
    /// How many times the job was started (1 + resumes).
    pub attempts: u32,
    /// Unix seconds.
    pub created_unix_s: u64,
    pub updated_unix_s: u64,
    /// Position in the queue (0 = next), when queued.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub queue_position: Option<usize>,
    /// The step and instruction the job waits for, when `waiting_for_operator`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub operator: Option<crate::operator::Waiting>,
}

/// The body of `POST /v1/jobs`: exactly one of `plan` (a plan document) or `strategy` (a
/// strategy spec), and the output name.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobRequest {
    /// Output name: letters, digits, `-`, `_`, `.`; 1–64 characters, not starting with `.`.
    pub name: String,
    /// Material label stored in the run (default: the name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan: Option<serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy: Option<serde_json::Value>,
    /// A stored calibration (`gonio calibrate --out`) to use instead of measuring: a path on the
    /// daemon's machine, or the calibration file's JSON itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<serde_json::Value>,
}

/// Checks an output name; the error says what is wrong with it.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > 64 {
        return Err(format!("name must be 1 to 64 characters, got {}", name.len()));
    }
    if name.starts_with('.') {
        return Err(format!("name {name:?} must not start with '.'"));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || "-_.".contains(*c))) {
        return Err(format!("name {name:?} contains {c:?}; use letters, digits, '-', '_', '.'"));
    }
    Ok(())
}

/// A job record: the view plus what the daemon needs to run it again.
#[derive(Clone, Debug)]
pub struct JobRecord {
    pub seq: u64,
    pub view: JobView,
    /// The resolved plan document (JSON), so a resume measures the same poses.
    pub plan: serde_json::Value,
    /// The stored calibration the job uses (checked at submit), kept for its resumes.
    pub calibration: Option<StoredCalibration>,
}

/// Errors of the job store (I/O or SQLite), with the file named.
#[derive(Debug, thiserror::Error)]
pub enum JobDbError {
    #[error("job store {path}: {source}")]
    Sql { path: PathBuf, source: rusqlite::Error },
    #[error("job store {path}: record {id} is corrupt: {what}")]
    Corrupt { path: PathBuf, id: String, what: String },
}

/// The durable job table.
pub struct JobDb {
    path: PathBuf,
    conn: Mutex<Connection>,
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    label TEXT NOT NULL,
    state TEXT NOT NULL,
    done INTEGER NOT NULL,
    total INTEGER NOT NULL,
    estimate_rig_s REAL,
    rig_time_s REAL,
    wall_time_s REAL,
    message TEXT,
    attempts INTEGER NOT NULL,
    created_unix_s INTEGER NOT NULL,
    updated_unix_s INTEGER NOT NULL,
    plan TEXT NOT NULL,
    calibration TEXT
);";

/// Job stores made before jobs could carry a stored calibration lack its column.
const ADD_CALIBRATION: &str = "ALTER TABLE jobs ADD COLUMN calibration TEXT";

/// Seconds since the Unix epoch (0 if the clock is before it).
pub fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

impl JobDb {
    /// Opens (creating if needed) the job store at `path`.
    pub fn open(path: &Path) -> Result<Self, JobDbError> {
        let sql = |source| JobDbError::Sql { path: path.to_owned(), source };
        let conn = Connection::open(path).map_err(sql)?;
        conn.pragma_update(None, "journal_mode", "WAL").map_err(sql)?;
        conn.pragma_update(None, "synchronous", "FULL").map_err(sql)?;
        conn.busy_timeout(std::time::Duration::from_secs(2)).map_err(sql)?;
        conn.execute_batch(SCHEMA).map_err(sql)?;
        if conn.prepare("SELECT calibration FROM jobs LIMIT 0").is_err() {
            conn.execute_batch(ADD_CALIBRATION).map_err(sql)?;
        }
        Ok(Self { path: path.to_owned(), conn: Mutex::new(conn) })
    }

    fn err(&self, source: rusqlite::Error) -> JobDbError {
        JobDbError::Sql { path: self.path.clone(), source }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Connection> {
        // A panic while holding the lock cannot leave SQLite inconsistent; keep going.
        self.conn.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The next free sequence number (ids are never reused within one state directory).
    pub fn next_seq(&self) -> Result<u64, JobDbError> {
        let conn = self.lock();
        let max: Option<i64> = conn
            .query_row("SELECT MAX(seq) FROM jobs", [], |r| r.get(0))
            .optional()
            .map_err(|e| self.err(e))?
            .flatten();
        Ok(max.map_or(1, |m| m as u64 + 1))
    }

    /// Inserts a new record.
    pub fn insert(&self, rec: &JobRecord) -> Result<(), JobDbError> {
        let v = &rec.view;
        let conn = self.lock();
        conn.execute(
            "INSERT INTO jobs (seq, name, label, state, done, total, estimate_rig_s, rig_time_s,
                wall_time_s, message, attempts, created_unix_s, updated_unix_s, plan, calibration)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)",
            params![
                rec.seq as i64,
                v.name,
                v.label,
                v.state.as_str(),
                v.done as i64,
                v.total as i64,
                v.estimate_rig_s,
                v.rig_time_s,
                v.wall_time_s,
                v.message,
                v.attempts,
                v.created_unix_s as i64,
                v.updated_unix_s as i64,
                rec.plan.to_string(),
                rec.calibration.as_ref().map(stored_json),
            ],
        )
        .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Writes the mutable fields of a record (state, counts, times, message).
    pub fn update(&self, seq: u64, v: &JobView) -> Result<(), JobDbError> {
        let conn = self.lock();
        conn.execute(
            "UPDATE jobs SET state = ?2, done = ?3, total = ?4, rig_time_s = ?5, wall_time_s = ?6,
                message = ?7, attempts = ?8, updated_unix_s = ?9 WHERE seq = ?1",
            params![
                seq as i64,
                v.state.as_str(),
                v.done as i64,
                v.total as i64,
                v.rig_time_s,
                v.wall_time_s,
                v.message,
                v.attempts,
                v.updated_unix_s as i64,
            ],
        )
        .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Every record, oldest first.
    pub fn load_all(&self) -> Result<Vec<JobRecord>, JobDbError> {
        let conn = self.lock();
        let mut stmt = conn
            .prepare(
                "SELECT seq, name, label, state, done, total, estimate_rig_s, rig_time_s,
                    wall_time_s, message, attempts, created_unix_s, updated_unix_s, plan,
                    calibration
                 FROM jobs ORDER BY seq",
            )
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                    r.get::<_, i64>(4)?,
                    r.get::<_, i64>(5)?,
                    r.get::<_, Option<f64>>(6)?,
                    r.get::<_, Option<f64>>(7)?,
                    r.get::<_, Option<f64>>(8)?,
                    r.get::<_, Option<String>>(9)?,
                    r.get::<_, u32>(10)?,
                    r.get::<_, i64>(11)?,
                    r.get::<_, i64>(12)?,
                    r.get::<_, String>(13)?,
                    r.get::<_, Option<String>>(14)?,
                ))
            })
            .map_err(|e| self.err(e))?;
        let mut out = Vec::new();
        for row in rows {
            let (
                seq,
                name,
                label,
                state,
                done,
                total,
                est,
                rig,
                wall,
                message,
                attempts,
                c,
                u,
                plan,
                calibration,
            ) = row.map_err(|e| self.err(e))?;
            let id = seq.to_string();
            // Counts and times are never negative; a row that says so reads as 0.
            let (done, total) = (done.max(0) as usize, total.max(0) as usize);
            let (created_unix_s, updated_unix_s) = (c.max(0) as u64, u.max(0) as u64);
            let corrupt = |what: String| JobDbError::Corrupt {
                path: self.path.clone(),
                id: id.clone(),
                what,
            };
            let state = JobState::parse(&state)
                .ok_or_else(|| corrupt(format!("unknown state {state:?}")))?;
            let plan = serde_json::from_str(&plan).map_err(|e| corrupt(format!("plan: {e}")))?;
            let calibration = calibration
                .map(|t| stored_from_json(&t).map_err(|e| corrupt(format!("calibration: {e}"))))
                .transpose()?;
            out.push(JobRecord {
                seq: seq as u64,
                plan,
                calibration,
                view: JobView {
                    id,
                    name,
                    label,
                    state,
                    done,
                    total,
                    estimate_rig_s: est,
                    rig_time_s: rig,
                    wall_time_s: wall,
                    message,
                    attempts,
                    created_unix_s,
                    updated_unix_s,
                    queue_position: None,
                    operator: None,
                },
            });
        }
        Ok(out)
    }
}

/// A job's stored calibration as `jobs.db` keeps it: its name and the whole file.
fn stored_json(c: &StoredCalibration) -> String {
    serde_json::json!({"name": c.name, "file": c.file}).to_string()
}

fn stored_from_json(text: &str) -> Result<StoredCalibration, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let name = v["name"].as_str().ok_or("no `name`")?.to_string();
    StoredCalibration::from_value(name, v["file"].clone()).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(name: &str, state: JobState) -> JobView {
        JobView {
            id: String::new(),
            name: name.into(),
            label: "red-plastic".into(),
            state,
            done: 0,
            total: 7,
            estimate_rig_s: Some(12.5),
            rig_time_s: None,
            wall_time_s: None,
            message: None,
            attempts: 0,
            created_unix_s: 10,
            updated_unix_s: 10,
            queue_position: None,
            operator: None,
        }
    }

    #[test]
    fn records_survive_reopen_with_updates() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("jobs.db");
        {
            let db = JobDb::open(&path).unwrap();
            assert_eq!(db.next_seq().unwrap(), 1);
            let plan = serde_json::json!({"poses": [1, 2, 3]});
            let mut v = view("a", JobState::Queued);
            db.insert(&JobRecord { seq: 1, view: v.clone(), plan, calibration: None }).unwrap();
            v.state = JobState::Running;
            v.done = 3;
            v.message = Some("x".into());
            db.update(1, &v).unwrap();
            assert_eq!(db.next_seq().unwrap(), 2);
        }
        let db = JobDb::open(&path).unwrap();
        let all = db.load_all().unwrap();
        assert_eq!(all.len(), 1);
        assert_eq!(all[0].view.id, "1");
        assert_eq!(all[0].view.state, JobState::Running);
        assert_eq!(all[0].view.done, 3);
        assert_eq!(all[0].view.message.as_deref(), Some("x"));
        assert_eq!(all[0].plan["poses"][2], 3);
    }

    #[test]
    fn output_names_cannot_escape_the_runs_dir() {
        assert!(check_name("red-plastic_01.v2").is_ok());
        for bad in ["", "../x", "a/b", ".hidden", "a b", "ü", &"x".repeat(65)] {
            assert!(check_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn names_are_unique() {
        let dir = tempfile::tempdir().unwrap();
        let db = JobDb::open(&dir.path().join("jobs.db")).unwrap();
        let plan = serde_json::json!({});
        db.insert(&JobRecord {
            seq: 1,
            view: view("a", JobState::Queued),
            plan: plan.clone(),
            calibration: None,
        })
        .unwrap();
        assert!(db
            .insert(&JobRecord {
                seq: 2,
                view: view("a", JobState::Queued),
                plan,
                calibration: None,
            })
            .is_err());
    }
}
