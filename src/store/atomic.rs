//! What commits together and how durably: [`RunStore::atomically`] (the writes of one step —
//! a pose, its cells and its events; a sentinel and its event — in one transaction, so one
//! fsync) and the connection's [`Durability`] (set, and read back from SQLite). Owns no table;
//! what is written is the siblings'.

use super::{Durability, RunStore, StoreError};

/// The savepoint `atomically` opens (outermost, it is the transaction itself).
const SAVEPOINT: &str = "gonio_atomically";

impl Durability {
    /// SQLite's `synchronous` level in WAL mode: `FULL` fsyncs the log at every commit,
    /// `NORMAL` only at checkpoints.
    pub fn synchronous(self) -> &'static str {
        match self {
            Durability::PowerLoss => "FULL",
            Durability::ProcessCrash => "NORMAL",
        }
    }

    /// What a commit survives, for reports and the run's event log.
    pub fn describe(self) -> &'static str {
        match self {
            Durability::PowerLoss => "a kill and a power cut",
            Durability::ProcessCrash => "a kill, not a power cut",
        }
    }
}

/// Rolls the savepoint back unless released (an error or a panic inside `atomically`), so
/// that no half-written step stays open to be committed with a later one.
struct Guard<'a> {
    store: &'a RunStore,
    released: bool,
}

impl Drop for Guard<'_> {
    fn drop(&mut self) {
        if !self.released {
            let sql = format!("ROLLBACK TO {SAVEPOINT}; RELEASE {SAVEPOINT}");
            if let Err(e) = self.store.conn.execute_batch(&sql) {
                // SQLite may already have rolled the whole transaction back (an I/O error):
                // then there is nothing left to undo.
                tracing::debug!("rolling back {}: {e}", self.store.path.display());
            }
        }
    }
}

impl RunStore {
    /// Runs `f` as one transaction: everything it writes through the store commits together
    /// — one fsync under [`Durability::PowerLoss`] — or, when it fails, not at all. Inside a
    /// transaction already open (nested `atomically`), it is a savepoint of that one.
    pub fn atomically<T>(
        &self,
        f: impl FnOnce(&RunStore) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        self.conn
            .execute_batch(&format!("SAVEPOINT {SAVEPOINT}"))
            .map_err(|e| self.err("starting a transaction", e))?;
        let mut guard = Guard { store: self, released: false };
        let value = f(self)?;
        self.conn
            .execute_batch(&format!("RELEASE {SAVEPOINT}"))
            .map_err(|e| self.err("committing a transaction", e))?;
        guard.released = true;
        Ok(value)
    }

    /// Chooses how durable each commit is for this connection (default
    /// [`Durability::PowerLoss`]; not stored in the file — every `open` starts at the default).
    pub fn set_durability(&self, durability: Durability) -> Result<(), StoreError> {
        self.conn
            .pragma_update(None, "synchronous", durability.synchronous())
            .map_err(|e| self.err("setting the durability", e))
    }

    /// The durability of this connection's commits, read back from SQLite (`PRAGMA
    /// synchronous`: 2 = FULL, 1 = NORMAL); any other level is `InvalidValue` (gonio sets
    /// none other).
    pub fn durability(&self) -> Result<Durability, StoreError> {
        let level: i64 = self
            .conn
            .query_row("PRAGMA synchronous", [], |r| r.get(0))
            .map_err(|e| self.err("reading the durability", e))?;
        match level {
            2 => Ok(Durability::PowerLoss),
            1 => Ok(Durability::ProcessCrash),
            n => Err(StoreError::InvalidValue {
                path: self.path.clone(),
                what: "PRAGMA synchronous".into(),
                reason: format!("level {n} is neither FULL (2) nor NORMAL (1)"),
            }),
        }
    }
}
