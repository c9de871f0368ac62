//! `StoreError`: every way opening, reading or writing a run file can fail, each naming the file.
//! Owns only the error type; the operations that raise it are in the sibling modules.

use std::path::PathBuf;

/// An error of the run store. Every variant names the run file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// `create` was asked to write where a file (or a stale `-wal`/`-shm`) already exists.
    #[error("{path}: a file already exists there; refusing to overwrite an existing run")]
    AlreadyExists { path: PathBuf },
    /// `open` was given a path with no file.
    #[error("{path}: no such run file")]
    NotFound { path: PathBuf },
    /// The file is not a SQLite database, or a SQLite database that gonio did not write.
    #[error("{path}: not a gonio run file ({reason})")]
    NotAGonioRun { path: PathBuf, reason: String },
    /// The file was written by a newer gonio with a schema this build does not know.
    #[error(
        "{path}: run file has schema version {found}, this gonio supports up to {supported}; \
         upgrade gonio to open it"
    )]
    NewerSchema { path: PathBuf, found: u32, supported: u32 },
    /// A sample for this plan index is already in the run; nothing was changed.
    #[error("{path}: plan index {plan_index} is already measured in this run; sample not stored")]
    DuplicateSample { path: PathBuf, plan_index: u32 },
    /// A value handed to the store cannot be stored faithfully (e.g. NaN, which SQLite turns
    /// into NULL).
    #[error("{path}: invalid {what}: {reason}")]
    InvalidValue { path: PathBuf, what: String, reason: String },
    /// Stored content does not decode (hand-edited or damaged file).
    #[error("{path}: corrupt run file: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// `PRAGMA integrity_check` reported problems.
    #[error("{path}: SQLite integrity check failed: {report}")]
    IntegrityCheck { path: PathBuf, report: String },
    /// Another writer holds the run file's lock (`RunStore::lock_for_writing`).
    #[error(
        "{path}: another process is writing this run (the run file is locked); wait for it \
         to finish or stop it, then resume"
    )]
    Locked { path: PathBuf },
    /// A resume with a config or plan that differs from the one the run was captured with.
    #[error("{path}: {what}; resuming would mix data of two setups in one run — {hint}")]
    ResumeMismatch { path: PathBuf, what: String, hint: String },
    /// Any other SQLite error, with what the store was doing.
    #[error("{path}: {doing}: {source}")]
    Sqlite {
        path: PathBuf,
        doing: &'static str,
        #[source]
        source: rusqlite::Error,
    },
    /// A filesystem error outside SQLite (claiming the path on create).
    #[error(transparent)]
    Io(#[from] FileError),
}

/// A filesystem error at a path, with what was being done there: the run file's own (a store
/// claiming or locking it) and any file written out of a run (`export`).
#[derive(Debug, thiserror::Error)]
#[error("{path}: {doing}: {source}")]
pub struct FileError {
    pub path: PathBuf,
    pub doing: &'static str,
    #[source]
    pub source: std::io::Error,
}
