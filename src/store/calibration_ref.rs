//! Which calibration a run used: the `source` its engine logged with the `calibrated` event
//! (`{"kind": "measured"}`, or a stored file's name, fingerprint and time). Owns only that
//! reading of the event log; the calibration itself is `RunStore::calibration`.

use super::{RunStore, StoreError};

impl RunStore {
    /// The `source` of the run's latest `calibrated` event; `None` when the run has none (not
    /// calibrated yet, or made before sources were logged).
    pub fn calibration_source(&self) -> Result<Option<serde_json::Value>, StoreError> {
        Ok(self
            .events()?
            .into_iter()
            .rev()
            .find(|e| e.kind == "calibrated")
            .and_then(|e| e.data.get("source").cloned()))
    }
}
