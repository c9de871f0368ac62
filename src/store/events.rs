//! The run's event log: append (committed at once) and read back in order. Owns only the
//! `events` rows.

use rusqlite::params;

use super::{RunStore, StoreError, StoredEvent};

impl RunStore {
    /// Appends an event to the log (committed at once). `data` is `Value::Null` when there is
    /// nothing structured to add.
    pub fn log_event(
        &self,
        kind: &str,
        message: &str,
        data: &serde_json::Value,
    ) -> Result<(), StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached("INSERT INTO events (kind, message, data_json) VALUES (?1, ?2, ?3)")
            .map_err(|e| self.err("preparing an event insert", e))?;
        stmt.execute(params![kind, message, data.to_string()])
            .map_err(|e| self.err("logging an event", e))?;
        Ok(())
    }

    /// The whole event log, in logging order.
    pub fn events(&self) -> Result<Vec<StoredEvent>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT id, time_utc, kind, message, data_json FROM events ORDER BY id")
            .map_err(|e| self.err("reading events", e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((r.get::<_, i64>(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get::<_, String>(4)?))
            })
            .map_err(|e| self.err("reading events", e))?;
        let mut out = Vec::new();
        for row in rows {
            let (id, time_utc, kind, message, data) =
                row.map_err(|e| self.err("reading events", e))?;
            let data = serde_json::from_str(&data)
                .map_err(|e| self.corrupt(format!("data of event {id}: {e}")))?;
            out.push(StoredEvent { id, time_utc, kind, message, data });
        }
        Ok(out)
    }
}
