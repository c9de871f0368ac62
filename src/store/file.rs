//! The run file's lifecycle on disk: its SQLite companions (`-wal`, `-shm`, named here only),
//! atomic creation (a temporary name linked into place once durable), removal with its side
//! files, and the writer's exclusive lock. The schema and what is inside are the siblings'.

use std::fs::File;
use std::path::{Path, PathBuf};

use super::{FileError, RunInfo, RunStore, StoreError};

/// The suffixes SQLite adds to a database's path for its write-ahead log and shared memory.
pub const SIDE_FILE_SUFFIXES: [&str; 2] = ["-wal", "-shm"];

/// The run file and its SQLite side files: `[path, path-wal, path-shm]`.
pub fn sqlite_files(path: &Path) -> [PathBuf; 3] {
    let side = |s: &str| {
        let mut o = path.as_os_str().to_owned();
        o.push(s);
        PathBuf::from(o)
    };
    [path.to_path_buf(), side(SIDE_FILE_SUFFIXES[0]), side(SIDE_FILE_SUFFIXES[1])]
}

/// Removes a run file and its side files (those that exist).
pub fn remove_run_files(path: &Path) -> Result<(), StoreError> {
    for p in sqlite_files(path) {
        match std::fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(StoreError::Io(FileError {
                    path: p,
                    doing: "removing the run file",
                    source,
                }))
            }
        }
    }
    Ok(())
}

impl RunStore {
    /// Creates the run at `out` so that a process killed at any instant leaves either no run
    /// or a complete one there: `RunStore::create` at a temporary name beside `out`, closed
    /// (SQLite folds its WAL into the file), hard-linked to `out` (fails if anything is there)
    /// and reopened. At worst a stray `.NAME.creating.PID` file stays behind.
    pub fn create_atomically(out: &Path, info: &RunInfo) -> Result<RunStore, StoreError> {
        if out.exists() {
            return Err(StoreError::AlreadyExists { path: out.to_path_buf() });
        }
        let tmp = temp_name(out);
        for p in sqlite_files(&tmp) {
            let _ = std::fs::remove_file(p); // a stale one of a reused PID
        }
        drop(RunStore::create(&tmp, info)?);
        let linked = std::fs::hard_link(&tmp, out);
        for p in sqlite_files(&tmp) {
            let _ = std::fs::remove_file(p);
        }
        match linked {
            Ok(()) => RunStore::open(out),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                Err(StoreError::AlreadyExists { path: out.to_path_buf() })
            }
            Err(source) => Err(StoreError::Io(FileError {
                path: out.to_path_buf(),
                doing: "creating the run file",
                source,
            })),
        }
    }

    /// Takes the run file's exclusive writer lock (an advisory `flock` held until this store
    /// is dropped): a second writer — another process or another `RunStore` — is refused
    /// within [`LOCK_PATIENCE`] with `StoreError::Locked`. Readers (export, status) do not lock.
    ///
    /// Why not at once: a lock released by dropping a store is still held by any process that
    /// another thread is forking at that moment, until that child's `exec` closes its copy of
    /// the descriptor (`O_CLOEXEC` closes it at exec, not at fork). A resume right after a run
    /// ends, while a camera program or a test's child is being started, would be refused.
    pub fn lock_for_writing(&mut self) -> Result<(), StoreError> {
        let deadline = std::time::Instant::now() + LOCK_PATIENCE;
        loop {
            match self.try_lock_for_writing() {
                Err(StoreError::Locked { .. }) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(LOCK_RETRY);
                }
                other => return other,
            }
        }
    }

    fn try_lock_for_writing(&mut self) -> Result<(), StoreError> {
        if self.writer_lock.is_some() {
            return Ok(());
        }
        let file = File::open(&self.path).map_err(|source| {
            StoreError::Io(FileError {
                path: self.path.clone(),
                doing: "opening the run file to lock it",
                source,
            })
        })?;
        use std::os::fd::AsRawFd;
        // SAFETY: flock(2) on a descriptor this function owns; no memory is passed.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc == 0 {
            self.writer_lock = Some(file);
            return Ok(());
        }
        let source = std::io::Error::last_os_error();
        if source.kind() == std::io::ErrorKind::WouldBlock {
            return Err(StoreError::Locked { path: self.path.clone() });
        }
        Err(StoreError::Io(FileError {
            path: self.path.clone(),
            doing: "locking the run file",
            source,
        }))
    }
}

/// How long [`RunStore::lock_for_writing`] waits for a held lock before it refuses.
pub const LOCK_PATIENCE: std::time::Duration = std::time::Duration::from_secs(2);
/// Pause between two attempts at a held lock.
const LOCK_RETRY: std::time::Duration = std::time::Duration::from_millis(10);

fn temp_name(out: &Path) -> PathBuf {
    let name = out.file_name().map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    out.with_file_name(format!(".{name}.creating.{}", std::process::id()))
}
