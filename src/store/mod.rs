//! The run store (DESIGN §6): one SQLite file per run — config, plan, calibration, label, status,
//! a row per measured pose (and its cells: `cells`), events, the sentinel series (samples come
//! drift-corrected: `drift`) — WAL, synchronous=FULL by default: a committed sample survives a
//! kill and a power cut (`atomic`: what commits together, how durably). Owns the file and its
//! schema; formats out are `export`, the loop that feeds it `engine`.

mod atomic;
mod calibration_ref;
mod cells;
pub mod drift;
mod error;
mod events;
mod file;
mod plan;
mod rows;
mod schema;
mod sentinels;
mod types;

use std::path::{Path, PathBuf};
use std::time::Duration;

use rusqlite::{params, Connection, ErrorCode, OpenFlags, OptionalExtension};

pub use error::{FileError, StoreError};
pub use file::{remove_run_files, sqlite_files, SIDE_FILE_SUFFIXES};
pub use schema::{APPLICATION_ID, SCHEMA_VERSION};
pub use sentinels::Sentinel;
pub use types::{Durability, RunHeader, RunInfo, RunStatus, StoredEvent};

use crate::sample::Sample;
use rows::{
    check_pose, check_sample, sample_from_row, sample_insert_sql, sample_params, SAMPLE_COLUMNS,
};
use schema::sqlite;

/// How long a statement waits for another connection's lock (a daemon export reading while the
/// engine writes) before failing.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// An open run file. `Send` (not `Sync`): keep it in one task or behind a mutex.
#[derive(Debug)]
pub struct RunStore {
    conn: Connection,
    path: PathBuf,
    /// The exclusive writer lock, once taken (`lock_for_writing`).
    writer_lock: Option<std::fs::File>,
}

impl RunStore {
    /// Creates a new run file at `path`. Refuses to overwrite anything already there (including
    /// a stale `-wal`/`-shm` of an earlier file); the schema, header and initial plan poses are
    /// written in one transaction.
    pub fn create(path: impl AsRef<Path>, info: &RunInfo) -> Result<RunStore, StoreError> {
        let path = path.as_ref().to_path_buf();
        let exists = StoreError::AlreadyExists { path: path.clone() };
        if sqlite_files(&path)[1..].iter().any(|side| side.exists()) {
            return Err(exists);
        }
        validate_json(&path, "plan JSON", &info.plan_json)?;
        for (k, p) in info.plan_poses.iter().enumerate() {
            check_pose(&path, &format!("plan pose {k}"), p)?;
        }
        // Claim the path atomically: create_new fails if anything is there.
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Err(exists),
            Err(source) => {
                return Err(StoreError::Io(FileError {
                    path,
                    doing: "creating the run file",
                    source,
                }))
            }
        }
        match initialize(&path, info) {
            Ok(conn) => Ok(RunStore { conn, path, writer_lock: None }),
            Err(e) => {
                // Leave nothing behind, so a retry is not refused as "already exists".
                let _ = remove_run_files(&path); // best effort: the error above is what counts
                Err(e)
            }
        }
    }

    /// Opens an existing run file, checking that it is a gonio run of a schema this build reads
    /// (and upgrading an older one).
    pub fn open(path: impl AsRef<Path>) -> Result<RunStore, StoreError> {
        let path = path.as_ref().to_path_buf();
        if !path.is_file() {
            return Err(StoreError::NotFound { path });
        }
        let mut conn = Connection::open_with_flags(&path, OpenFlags::SQLITE_OPEN_READ_WRITE)
            .map_err(|e| sqlite(&path, "opening the run file", e))?;
        // The id and version live in the file header: check them before touching the journal
        // mode, so that a foreign file is left exactly as it was.
        schema::check_and_migrate(&mut conn, &path)?;
        configure(&conn, &path)?;
        Ok(RunStore { conn, path, writer_lock: None })
    }

    /// The run file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The run's header.
    pub fn info(&self) -> Result<RunHeader, StoreError> {
        let (material_label, config_toml, created_utc, gonio_version, status) = self
            .conn
            .query_row(
                "SELECT material_label, config_toml, created_utc, gonio_version, status
                 FROM run WHERE id = 1",
                [],
                |r| {
                    Ok((
                        r.get::<_, String>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                        r.get::<_, String>(3)?,
                        r.get::<_, String>(4)?,
                    ))
                },
            )
            .map_err(|e| self.err("reading the run header", e))?;
        Ok(RunHeader {
            material_label,
            config_toml,
            created_utc,
            gonio_version,
            schema_version: schema::user_version(&self.conn, &self.path)?,
            status: self.parse_status(&status)?,
        })
    }

    /// Stores the calibration (any serde type — the measurement module's `Calibration` — as
    /// JSON), replacing any earlier.
    pub fn set_calibration<T: serde::Serialize>(&self, calibration: &T) -> Result<(), StoreError> {
        let text = serde_json::to_string(calibration).map_err(|e| StoreError::InvalidValue {
            path: self.path.clone(),
            what: "calibration".into(),
            reason: e.to_string(),
        })?;
        self.conn
            .execute("UPDATE run SET calibration_json = ?1 WHERE id = 1", [text])
            .map_err(|e| self.err("storing the calibration", e))?;
        Ok(())
    }

    /// The stored calibration decoded as `T` (e.g. `measure::Calibration`, or
    /// `serde_json::Value` for the raw document), `None` before `set_calibration`. A stored
    /// document that is not a `T` is `Corrupt`, naming what did not decode.
    pub fn calibration<T: serde::de::DeserializeOwned>(&self) -> Result<Option<T>, StoreError> {
        let text: Option<String> = self
            .conn
            .query_row("SELECT calibration_json FROM run WHERE id = 1", [], |r| r.get(0))
            .map_err(|e| self.err("reading the calibration", e))?;
        text.map(|t| {
            serde_json::from_str(&t).map_err(|e| self.corrupt(format!("calibration JSON: {e}")))
        })
        .transpose()
    }

    /// Commits one measured sample durably (its own transaction, fsynced by synchronous=FULL;
    /// inside [`atomically`](Self::atomically), with the rest of that transaction) before
    /// returning. A second sample for the same plan index is refused with
    /// `DuplicateSample` and changes nothing; a non-finite number with `InvalidValue`.
    pub fn commit_sample(&self, sample: &Sample) -> Result<(), StoreError> {
        check_sample(&self.path, sample)?;
        let sql = sample_insert_sql();
        let mut stmt =
            self.conn.prepare_cached(&sql).map_err(|e| self.err("preparing a sample insert", e))?;
        match stmt.execute(rusqlite::params_from_iter(sample_params(sample))) {
            Ok(_) => Ok(()),
            Err(rusqlite::Error::SqliteFailure(f, _))
                if f.code == ErrorCode::ConstraintViolation
                    && f.extended_code == rusqlite::ffi::SQLITE_CONSTRAINT_PRIMARYKEY =>
            {
                Err(StoreError::DuplicateSample {
                    path: self.path.clone(),
                    plan_index: sample.plan_index,
                })
            }
            Err(e) => Err(self.err("committing a sample", e)),
        }
    }

    /// Every measured sample, ordered by plan index, corrected for lamp drift by the run's
    /// sentinel series (`drift::apply`; unchanged when the run has none): the cells of a pose
    /// split into cells (`[measure] cells`, `samples_with_cells`), else the pose's own.
    pub fn samples(&self) -> Result<Vec<Sample>, StoreError> {
        if !self.has_cells()? {
            return self.pose_samples();
        }
        Ok(self.samples_with_cells()?.into_iter().map(|(_, s)| s).collect())
    }

    /// One sample per measured pose (its region's value, cells or not), ordered by plan index,
    /// drift-corrected as `samples`: what the planner and progress count.
    pub fn pose_samples(&self) -> Result<Vec<Sample>, StoreError> {
        Ok(drift::apply(self.samples_raw()?, &self.sentinels()?))
    }

    /// One sample per measured pose as measured (no drift correction), ordered by plan index.
    pub fn samples_raw(&self) -> Result<Vec<Sample>, StoreError> {
        let sql = format!("SELECT {SAMPLE_COLUMNS} FROM samples ORDER BY plan_index");
        let mut stmt =
            self.conn.prepare_cached(&sql).map_err(|e| self.err("reading samples", e))?;
        let rows =
            stmt.query_map([], sample_from_row).map_err(|e| self.err("reading samples", e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err("reading samples", e))
    }

    /// The sample of one plan index, if measured (drift-corrected as `samples`).
    pub fn sample(&self, plan_index: u32) -> Result<Option<Sample>, StoreError> {
        let sql = format!("SELECT {SAMPLE_COLUMNS} FROM samples WHERE plan_index = ?1");
        let raw = self
            .conn
            .query_row(&sql, [plan_index], sample_from_row)
            .optional()
            .map_err(|e| self.err("reading a sample", e))?;
        let series = self.sentinels()?;
        Ok(raw.and_then(|s| drift::apply(vec![s], &series).pop()))
    }

    /// The measured plan indices, ascending.
    pub fn measured_indices(&self) -> Result<Vec<u32>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT plan_index FROM samples ORDER BY plan_index")
            .map_err(|e| self.err("reading measured indices", e))?;
        let rows = stmt
            .query_map([], |r| r.get(0))
            .map_err(|e| self.err("reading measured indices", e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err("reading measured indices", e))
    }

    /// Number of measured samples.
    pub fn measured_count(&self) -> Result<u32, StoreError> {
        self.count("SELECT count(*) FROM samples", "counting samples")
    }

    /// Where a resumed capture continues: the smallest index in `0..plan_len` with no sample,
    /// `None` when all of them are measured. Samples at indices ≥ `plan_len` are ignored.
    pub fn first_unmeasured(&self, plan_len: u32) -> Result<Option<u32>, StoreError> {
        if plan_len == 0 {
            return Ok(None);
        }
        // Either 0 is free, or the first free index is one past a measured index whose
        // successor is not measured.
        let first: Option<i64> = self
            .conn
            .query_row(
                "SELECT CASE
                   WHEN NOT EXISTS (SELECT 1 FROM samples WHERE plan_index = 0) THEN 0
                   ELSE (SELECT min(s.plan_index + 1) FROM samples s
                         WHERE s.plan_index + 1 < ?1
                           AND NOT EXISTS (SELECT 1 FROM samples t
                                           WHERE t.plan_index = s.plan_index + 1))
                 END",
                [plan_len],
                |r| r.get(0),
            )
            .map_err(|e| self.err("finding the first unmeasured index", e))?;
        Ok(first.and_then(|i| u32::try_from(i).ok()))
    }

    /// Sets the run's status.
    pub fn set_status(&self, status: RunStatus) -> Result<(), StoreError> {
        self.conn
            .execute("UPDATE run SET status = ?1 WHERE id = 1", [status.as_str()])
            .map_err(|e| self.err("storing the status", e))?;
        Ok(())
    }

    /// The run's status.
    pub fn status(&self) -> Result<RunStatus, StoreError> {
        let s: String = self
            .conn
            .query_row("SELECT status FROM run WHERE id = 1", [], |r| r.get(0))
            .map_err(|e| self.err("reading the status", e))?;
        self.parse_status(&s)
    }

    /// SQLite's `PRAGMA integrity_check` over the whole file.
    pub fn integrity_check(&self) -> Result<(), StoreError> {
        let mut stmt = self
            .conn
            .prepare("PRAGMA integrity_check")
            .map_err(|e| self.err("running the integrity check", e))?;
        let lines = stmt
            .query_map([], |r| r.get::<_, String>(0))
            .map_err(|e| self.err("running the integrity check", e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err("running the integrity check", e))?;
        if lines.len() == 1 && lines[0] == "ok" {
            Ok(())
        } else {
            Err(StoreError::IntegrityCheck { path: self.path.clone(), report: lines.join("; ") })
        }
    }

    fn count(&self, sql: &str, doing: &'static str) -> Result<u32, StoreError> {
        let n: i64 = self.conn.query_row(sql, [], |r| r.get(0)).map_err(|e| self.err(doing, e))?;
        u32::try_from(n).map_err(|_| self.corrupt(format!("{doing}: count {n} out of range")))
    }

    fn parse_status(&self, s: &str) -> Result<RunStatus, StoreError> {
        RunStatus::parse(s).ok_or_else(|| self.corrupt(format!("unknown run status {s:?}")))
    }

    pub(super) fn err(&self, doing: &'static str, source: rusqlite::Error) -> StoreError {
        sqlite(&self.path, doing, source)
    }

    pub(super) fn corrupt(&self, reason: String) -> StoreError {
        StoreError::Corrupt { path: self.path.clone(), reason }
    }
}

/// Writes schema, header and initial plan poses into the freshly claimed (empty) file.
fn initialize(path: &Path, info: &RunInfo) -> Result<Connection, StoreError> {
    let mut conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_WRITE)
        .map_err(|e| sqlite(path, "opening the new run file", e))?;
    configure(&conn, path)?;
    let tx = conn.transaction().map_err(|e| sqlite(path, "starting creation", e))?;
    tx.execute_batch(schema::SCHEMA_V1).map_err(|e| sqlite(path, "creating the schema", e))?;
    for sql in schema::MIGRATIONS {
        tx.execute_batch(sql).map_err(|e| sqlite(path, "creating the schema", e))?;
    }
    tx.execute(
        "INSERT INTO run (id, gonio_version, material_label, config_toml, plan_json, status)
             VALUES (1, ?1, ?2, ?3, ?4, ?5)",
        params![
            env!("CARGO_PKG_VERSION"),
            info.material_label,
            info.config_toml,
            info.plan_json,
            RunStatus::Created.as_str()
        ],
    )
    .map_err(|e| sqlite(path, "writing the run header", e))?;
    plan::insert_plan_poses(&tx, path, 0, 0, &info.plan_poses)?;
    tx.pragma_update(None, "application_id", APPLICATION_ID)
        .map_err(|e| sqlite(path, "stamping the application id", e))?;
    tx.pragma_update(None, "user_version", SCHEMA_VERSION)
        .map_err(|e| sqlite(path, "stamping the schema version", e))?;
    tx.commit().map_err(|e| sqlite(path, "committing creation", e))?;
    Ok(conn)
}

/// WAL journal, synchronous=FULL (every commit fsynced: `Durability::PowerLoss`), busy timeout.
fn configure(conn: &Connection, path: &Path) -> Result<(), StoreError> {
    conn.busy_timeout(BUSY_TIMEOUT).map_err(|e| sqlite(path, "setting the busy timeout", e))?;
    let mode: String = conn
        .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
        .map_err(|e| sqlite(path, "switching to WAL", e))?;
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(StoreError::Corrupt {
            path: path.to_path_buf(),
            reason: format!("SQLite refused WAL mode (journal_mode is {mode})"),
        });
    }
    conn.pragma_update(None, "synchronous", Durability::PowerLoss.synchronous())
        .map_err(|e| sqlite(path, "setting synchronous=FULL", e))?;
    Ok(())
}

pub(super) fn validate_json(path: &Path, what: &str, text: &str) -> Result<(), StoreError> {
    serde_json::from_str::<serde::de::IgnoredAny>(text).map(|_| ()).map_err(|e| {
        StoreError::InvalidValue {
            path: path.to_path_buf(),
            what: what.to_string(),
            reason: e.to_string(),
        }
    })
}
