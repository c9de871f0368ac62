//! The run's per-cell samples (`[measure] cells = N`, `measure::cells`): the side table
//! `cells`, created with a pose's first cells (a run with one sample per pose has none, and
//! older gonio builds read the file unchanged, its poses only). Owns the rows and how readers
//! get them (`samples()`: the cells where a pose has them); the pose row stays in `samples`.

use std::collections::BTreeMap;

use super::rows::SAMPLE_COLUMNS;
use super::rows::{cell_from_row, cell_insert_sql, check_sample, sample_from_row, sample_params};
use super::{drift, RunStore, StoreError};
use crate::measure::cells::CellSample;
use crate::sample::Sample;

/// The side table's SQL: every column of `samples` (`SAMPLE_COLUMNS`, typed as there: the
/// budget's nullable, the rest required) and the cell index (row · N + column).
fn cells_table_sql() -> String {
    let columns: Vec<String> = SAMPLE_COLUMNS
        .split(',')
        .map(str::trim)
        .map(|name| match name {
            "plan_index" | "flags" => format!("{name} INTEGER NOT NULL CHECK ({name} >= 0)"),
            n if n.starts_with("u_") => format!("{n} REAL"),
            n => format!("{n} REAL NOT NULL"),
        })
        .collect();
    format!(
        "CREATE TABLE IF NOT EXISTS cells ({}, cell INTEGER NOT NULL CHECK (cell >= 0), \
         PRIMARY KEY (plan_index, cell)) STRICT;",
        columns.join(", ")
    )
}

impl RunStore {
    /// Commits one measured pose and its cells durably in one transaction (both or neither;
    /// the cells table, on a run's first cells, too): the pose's sample as
    /// [`commit_sample`](Self::commit_sample) and every cell's, each with the pose's plan index. Without cells it is `commit_sample`. A plan index measured
    /// before is `DuplicateSample`, a non-finite number `InvalidValue`; nothing changes then.
    pub fn commit_pose(&self, sample: &Sample, cells: &[CellSample]) -> Result<(), StoreError> {
        if cells.is_empty() {
            return self.commit_sample(sample);
        }
        for c in cells {
            check_sample(&self.path, &c.sample)?;
            if c.sample.plan_index != sample.plan_index {
                return Err(StoreError::InvalidValue {
                    path: self.path.clone(),
                    what: format!("cell {} of plan index {}", c.cell, sample.plan_index),
                    reason: format!("it carries plan index {}", c.sample.plan_index),
                });
            }
        }
        self.atomically(|store| {
            store
                .conn
                .execute_batch(&cells_table_sql())
                .map_err(|e| store.err("creating the cells table", e))?;
            store.commit_sample(sample)?;
            let sql = cell_insert_sql();
            let mut stmt = store
                .conn
                .prepare_cached(&sql)
                .map_err(|e| store.err("preparing a cell insert", e))?;
            for c in cells {
                let mut params = sample_params(&c.sample);
                params.push(rusqlite::types::Value::Integer(i64::from(c.cell)));
                stmt.execute(rusqlite::params_from_iter(params))
                    .map_err(|e| store.err("committing a cell", e))?;
            }
            Ok(())
        })
    }

    /// True when some pose of the run has cells.
    pub fn has_cells(&self) -> Result<bool, StoreError> {
        if !self.cells_table_exists()? {
            return Ok(false);
        }
        self.conn
            .query_row("SELECT EXISTS (SELECT 1 FROM cells)", [], |r| r.get(0))
            .map_err(|e| self.err("looking for cells", e))
    }

    /// Every sample a reader gets, drift-corrected (`drift::apply`) and in plan order: a pose
    /// split into cells gives its cells (`Some(cell)`, in cell order), any other pose its own
    /// sample (`None`). A run without cells gives exactly `pose_samples()`.
    pub fn samples_with_cells(&self) -> Result<Vec<(Option<u32>, Sample)>, StoreError> {
        let poses = self.samples_raw()?;
        let mut cells: BTreeMap<u32, Vec<(u32, Sample)>> = BTreeMap::new();
        if self.cells_table_exists()? {
            let sql = format!("SELECT {SAMPLE_COLUMNS}, cell FROM cells ORDER BY plan_index, cell");
            let mut stmt =
                self.conn.prepare_cached(&sql).map_err(|e| self.err("reading cells", e))?;
            let rows = stmt
                .query_map([], |r| Ok((cell_from_row(r)?, sample_from_row(r)?)))
                .map_err(|e| self.err("reading cells", e))?;
            for row in rows {
                let (cell, s) = row.map_err(|e| self.err("reading cells", e))?;
                cells.entry(s.plan_index).or_default().push((cell, s));
            }
        }
        let mut ids = Vec::with_capacity(poses.len());
        let mut all = Vec::with_capacity(poses.len());
        for pose in poses {
            match cells.remove(&pose.plan_index) {
                Some(list) => {
                    for (cell, s) in list {
                        ids.push(Some(cell));
                        all.push(s);
                    }
                }
                None => {
                    ids.push(None);
                    all.push(pose);
                }
            }
        }
        let corrected = drift::apply(all, &self.sentinels()?);
        Ok(ids.into_iter().zip(corrected).collect())
    }

    fn cells_table_exists(&self) -> Result<bool, StoreError> {
        let n: i64 = self
            .conn
            .query_row(
                "SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name = 'cells'",
                [],
                |r| r.get(0),
            )
            .map_err(|e| self.err("looking for the cells table", e))?;
        Ok(n > 0)
    }
}
