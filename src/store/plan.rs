//! The plan as the run store keeps it: the plan document (JSON text, format owned by `plan`)
//! and the ordered plan poses with the pass that added them (adaptive plans append passes).
//! Owns only these rows; samples and events are elsewhere in `store`.

use std::ops::Range;
use std::path::Path;

use rusqlite::{params, Connection};

use super::rows::check_pose;
use super::schema::sqlite;
use super::{validate_json, RunStore, StoreError};
use crate::pose::Pose;

impl RunStore {
    /// The plan document (JSON text).
    pub fn plan_json(&self) -> Result<String, StoreError> {
        self.conn
            .query_row("SELECT plan_json FROM run WHERE id = 1", [], |r| r.get(0))
            .map_err(|e| self.err("reading the plan", e))
    }

    /// Replaces the plan document (e.g. with an updated estimate after an adaptive pass).
    /// Must be JSON. Does not touch the recorded plan poses.
    pub fn set_plan_json(&self, plan_json: &str) -> Result<(), StoreError> {
        validate_json(&self.path, "plan JSON", plan_json)?;
        self.conn
            .execute("UPDATE run SET plan_json = ?1 WHERE id = 1", [plan_json])
            .map_err(|e| self.err("storing the plan", e))?;
        Ok(())
    }

    /// The recorded plan poses; pose `k` has plan index `k`.
    pub fn plan_poses(&self) -> Result<Vec<Pose>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg
                 FROM plan_poses ORDER BY plan_index",
            )
            .map_err(|e| self.err("reading plan poses", e))?;
        let rows = stmt
            .query_map([], |r| Ok(Pose::new(r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
            .map_err(|e| self.err("reading plan poses", e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err("reading plan poses", e))
    }

    /// Number of recorded plan poses (= the next plan index `append_plan_poses` assigns).
    pub fn plan_len(&self) -> Result<u32, StoreError> {
        self.count("SELECT count(*) FROM plan_poses", "counting plan poses")
    }

    /// Pass of each recorded plan pose (0 for the initial plan, 1, 2, … for appended passes).
    pub fn plan_passes(&self) -> Result<Vec<u32>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT pass FROM plan_poses ORDER BY plan_index")
            .map_err(|e| self.err("reading plan passes", e))?;
        let rows =
            stmt.query_map([], |r| r.get(0)).map_err(|e| self.err("reading plan passes", e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err("reading plan passes", e))
    }

    /// Appends the poses of a new pass (adaptive plans) in one transaction and returns the plan
    /// indices they received: `plan_len()..plan_len() + poses.len()`. The pass number is one more
    /// than the last recorded pass (0 if the plan had no poses).
    pub fn append_plan_poses(&mut self, poses: &[Pose]) -> Result<Range<u32>, StoreError> {
        for (k, p) in poses.iter().enumerate() {
            check_pose(&self.path, &format!("appended plan pose {k}"), p)?;
        }
        let path = self.path.clone();
        let tx = self.conn.transaction().map_err(|e| sqlite(&path, "starting a plan append", e))?;
        let (len, pass): (u32, Option<u32>) = tx
            .query_row("SELECT count(*), max(pass) FROM plan_poses", [], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .map_err(|e| sqlite(&path, "counting plan poses", e))?;
        let pass = pass.map_or(0, |p| p + 1);
        insert_plan_poses(&tx, &path, len, pass, poses)?;
        tx.commit().map_err(|e| sqlite(&path, "committing a plan append", e))?;
        let end =
            u32::try_from(poses.len()).ok().and_then(|n| len.checked_add(n)).ok_or_else(|| {
                StoreError::InvalidValue {
                    path: path.clone(),
                    what: "plan append".into(),
                    reason: "more than 2^32 plan poses".into(),
                }
            })?;
        Ok(len..end)
    }
}

pub(super) fn insert_plan_poses(
    conn: &Connection,
    path: &Path,
    first_index: u32,
    pass: u32,
    poses: &[Pose],
) -> Result<(), StoreError> {
    let mut stmt = conn
        .prepare_cached(
            "INSERT INTO plan_poses (plan_index, pass, theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
        )
        .map_err(|e| sqlite(path, "preparing a plan pose insert", e))?;
    for (k, p) in poses.iter().enumerate() {
        let index = i64::from(first_index) + k as i64;
        stmt.execute(params![index, pass, p.theta_i_deg, p.phi_i_deg, p.theta_o_deg, p.phi_o_deg])
            .map_err(|e| sqlite(path, "recording a plan pose", e))?;
    }
    Ok(())
}
