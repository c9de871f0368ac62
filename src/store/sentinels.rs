//! The run's sentinel series: every measurement of the fixed sentinel pose (`[capture]
//! sentinel_every`), in the side table `sentinels`, created with the first one (a run without
//! sentinels has no such table, and older gonio builds read the file unchanged). Owns the rows
//! only; what the series does to the samples is `store::drift`, when to take one `engine`.

use rusqlite::params;
use serde::{Deserialize, Serialize};

use super::rows::check_pose;
use super::schema::measurement_columns;
use super::{RunStore, StoreError};
use crate::pose::Pose;

/// The side table, created with the first sentinel (`IF NOT EXISTS`).
const SENTINELS_TABLE: &str = concat!(
    "
CREATE TABLE IF NOT EXISTS sentinels (
    seq              INTEGER PRIMARY KEY CHECK (seq >= 0),
    session          INTEGER NOT NULL CHECK (session >= 0),
    rig_time_s       REAL NOT NULL,
    after_poses      INTEGER NOT NULL CHECK (after_poses >= 0),
    ",
    measurement_columns!(),
    "
) STRICT;
"
);

const COLUMNS: &str = "seq, session, rig_time_s, after_poses, \
    theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg, \
    theta_i_meas_deg, phi_i_meas_deg, theta_o_meas_deg, phi_o_meas_deg, \
    brdf_r, brdf_g, brdf_b, std_r, std_g, std_b, flags";

/// One measurement of the sentinel pose: the same measurement as a sample's (move, bracket,
/// calibrated value at the actual angles).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sentinel {
    /// 0, 1, 2, … in the order taken over the whole run.
    pub seq: u32,
    /// The capture session that took it: 0 for the first, one more for each resume (the lamp
    /// may have been off in between, so the series is interpolated within a session only).
    pub session: u32,
    /// Rig time, seconds since the run started (the samples' clock).
    pub rig_time_s: f64,
    /// Samples the run held when it was taken.
    pub after_poses: u32,
    pub nominal: Pose,
    pub measured: Pose,
    /// f at the sentinel pose per channel, 1/sr, and its standard error.
    pub value: [f64; 3],
    pub std: [f64; 3],
    /// Sample flag bits (`sample::flags`); a flagged sentinel is not used for the correction.
    pub flags: u32,
}

impl RunStore {
    /// Commits one sentinel durably (its own transaction, the side table created in it on the
    /// first; inside [`atomically`](Self::atomically), with the rest of that one). A repeated
    /// `seq` or a non-finite number is refused (`InvalidValue`), changing nothing.
    pub fn commit_sentinel(&self, s: &Sentinel) -> Result<(), StoreError> {
        let what = format!("sentinel {}", s.seq);
        check_pose(&self.path, &what, &s.nominal)?;
        check_pose(&self.path, &what, &s.measured)?;
        let mut numbers = s.value.iter().chain(&s.std).chain([&s.rig_time_s]);
        if numbers.any(|v| !v.is_finite()) {
            return Err(StoreError::InvalidValue {
                path: self.path.clone(),
                what,
                reason: format!("only finite numbers can be stored: {s:?}"),
            });
        }
        self.atomically(|store| {
            store
                .conn
                .execute_batch(SENTINELS_TABLE)
                .map_err(|e| store.err("creating the sentinels table", e))?;
            store.insert_sentinel(s, what)
        })
    }

    /// The sentinel's row, into the existing side table.
    fn insert_sentinel(&self, s: &Sentinel, what: String) -> Result<(), StoreError> {
        let (n, m) = (&s.nominal, &s.measured);
        let sql = format!(
            "INSERT INTO sentinels ({COLUMNS}) VALUES \
             (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19)"
        );
        let r = self.conn.execute(
            &sql,
            params![
                s.seq,
                s.session,
                s.rig_time_s,
                s.after_poses,
                n.theta_i_deg,
                n.phi_i_deg,
                n.theta_o_deg,
                n.phi_o_deg,
                m.theta_i_deg,
                m.phi_i_deg,
                m.theta_o_deg,
                m.phi_o_deg,
                s.value[0],
                s.value[1],
                s.value[2],
                s.std[0],
                s.std[1],
                s.std[2],
                s.flags,
            ],
        );
        match r {
            Ok(_) => Ok(()),
            Err(rusqlite::Error::SqliteFailure(f, _))
                if f.extended_code == rusqlite::ffi::SQLITE_CONSTRAINT_PRIMARYKEY =>
            {
                Err(StoreError::InvalidValue {
                    path: self.path.clone(),
                    what,
                    reason: "the run already has a sentinel with this sequence number".into(),
                })
            }
            Err(e) => Err(self.err("committing a sentinel", e)),
        }
    }

    /// The sentinel series in the order taken; empty when the run has none.
    pub fn sentinels(&self) -> Result<Vec<Sentinel>, StoreError> {
        let exists: i64 = self
            .conn
            .query_row(
                "SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name = 'sentinels'",
                [],
                |r| r.get(0),
            )
            .map_err(|e| self.err("looking for the sentinels table", e))?;
        if exists == 0 {
            return Ok(Vec::new());
        }
        let sql = format!("SELECT {COLUMNS} FROM sentinels ORDER BY seq");
        let mut stmt =
            self.conn.prepare_cached(&sql).map_err(|e| self.err("reading sentinels", e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok(Sentinel {
                    seq: r.get(0)?,
                    session: r.get(1)?,
                    rig_time_s: r.get(2)?,
                    after_poses: r.get(3)?,
                    nominal: Pose::new(r.get(4)?, r.get(5)?, r.get(6)?, r.get(7)?),
                    measured: Pose::new(r.get(8)?, r.get(9)?, r.get(10)?, r.get(11)?),
                    value: [r.get(12)?, r.get(13)?, r.get(14)?],
                    std: [r.get(15)?, r.get(16)?, r.get(17)?],
                    flags: r.get(18)?,
                })
            })
            .map_err(|e| self.err("reading sentinels", e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.err("reading sentinels", e))
    }
}
