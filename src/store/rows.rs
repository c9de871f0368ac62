//! Mapping between `Sample`/`Pose` and their SQLite rows, and the check that a value can be
//! stored faithfully (SQLite turns NaN into NULL, so non-finite numbers are refused up front).
//! Owns no connection handling.

use std::path::Path;

use rusqlite::Row;

use super::error::StoreError;
use crate::pose::Pose;
use crate::sample::{Budget, Sample};

/// Column list of `samples`, in the order `sample_params` binds and `sample_from_row` reads:
/// the version-1 columns, then the budget's (`u_<component>_<r|g|b>`, schema version 2; the
/// backlash's at the end, version 3).
pub(super) const SAMPLE_COLUMNS: &str = "plan_index, \
    theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg, \
    theta_i_meas_deg, phi_i_meas_deg, theta_o_meas_deg, phi_o_meas_deg, \
    brdf_r, brdf_g, brdf_b, std_r, std_g, std_b, flags, rig_time_s, \
    u_noise_r, u_noise_g, u_noise_b, u_dark_r, u_dark_g, u_dark_b, \
    u_calibration_r, u_calibration_g, u_calibration_b, u_angle_r, u_angle_g, u_angle_b, \
    u_patch_r, u_patch_g, u_patch_b, u_drift_r, u_drift_g, u_drift_b, \
    u_backlash_r, u_backlash_g, u_backlash_b";

/// Columns before the budget's, and the budget's (7 components × 3 channels).
const BASE_COLUMNS: usize = 17;
const BUDGET_COLUMNS: usize = 21;

/// `INSERT INTO samples (SAMPLE_COLUMNS) VALUES (?1, …)`.
pub(super) fn sample_insert_sql() -> String {
    let marks: Vec<String> = (1..=BASE_COLUMNS + BUDGET_COLUMNS).map(|k| format!("?{k}")).collect();
    format!("INSERT INTO samples ({SAMPLE_COLUMNS}) VALUES ({})", marks.join(", "))
}

/// `INSERT INTO cells (SAMPLE_COLUMNS, cell) VALUES (?1, …)`: a cell's row binds
/// `sample_params` and then its cell index.
pub(super) fn cell_insert_sql() -> String {
    let n = BASE_COLUMNS + BUDGET_COLUMNS + 1;
    let marks: Vec<String> = (1..=n).map(|k| format!("?{k}")).collect();
    format!("INSERT INTO cells ({SAMPLE_COLUMNS}, cell) VALUES ({})", marks.join(", "))
}

/// The cell index of a row selected with `SAMPLE_COLUMNS, cell`.
pub(super) fn cell_from_row(r: &Row<'_>) -> rusqlite::Result<u32> {
    r.get(BASE_COLUMNS + BUDGET_COLUMNS)
}

/// The 16 real-valued fields of a sample, named as their columns, in column order.
fn sample_reals(s: &Sample) -> [(&'static str, f64); 16] {
    let (n, m) = (&s.nominal, &s.measured);
    [
        ("theta_i_deg", n.theta_i_deg),
        ("phi_i_deg", n.phi_i_deg),
        ("theta_o_deg", n.theta_o_deg),
        ("phi_o_deg", n.phi_o_deg),
        ("theta_i_meas_deg", m.theta_i_deg),
        ("phi_i_meas_deg", m.phi_i_deg),
        ("theta_o_meas_deg", m.theta_o_deg),
        ("phi_o_meas_deg", m.phi_o_deg),
        ("brdf_r", s.brdf[0]),
        ("brdf_g", s.brdf[1]),
        ("brdf_b", s.brdf[2]),
        ("std_r", s.std[0]),
        ("std_g", s.std[1]),
        ("std_b", s.std[2]),
        ("rig_time_s", s.rig_time_s),
        ("flags", f64::from(s.flags)),
    ]
}

/// Refuses a sample with a non-finite number, naming the field.
pub(super) fn check_sample(path: &Path, s: &Sample) -> Result<(), StoreError> {
    let budget = s.budget.components().into_iter().flatten().flatten().map(|v| ("budget", v));
    for (name, v) in sample_reals(s).into_iter().chain(budget) {
        if !v.is_finite() {
            return Err(StoreError::InvalidValue {
                path: path.to_path_buf(),
                what: format!("sample for plan index {}", s.plan_index),
                reason: format!("{name} is {v}; only finite numbers can be stored"),
            });
        }
    }
    Ok(())
}

/// Refuses a pose with a non-finite angle, naming the pose.
pub(super) fn check_pose(path: &Path, what: &str, p: &Pose) -> Result<(), StoreError> {
    if p.is_finite() {
        Ok(())
    } else {
        Err(StoreError::InvalidValue {
            path: path.to_path_buf(),
            what: what.to_string(),
            reason: format!("angles must be finite numbers, got {p:?}"),
        })
    }
}

/// Parameters for `INSERT INTO samples (SAMPLE_COLUMNS)`; an unknown budget component is NULL.
pub(super) fn sample_params(s: &Sample) -> Vec<rusqlite::types::Value> {
    use rusqlite::types::Value::{Integer, Null, Real};
    let (n, m) = (&s.nominal, &s.measured);
    let budget = s.budget.components().into_iter().flat_map(|c| match c {
        Some(v) => v.map(Real),
        None => [Null, Null, Null],
    });
    let base = [
        Integer(i64::from(s.plan_index)),
        Real(n.theta_i_deg),
        Real(n.phi_i_deg),
        Real(n.theta_o_deg),
        Real(n.phi_o_deg),
        Real(m.theta_i_deg),
        Real(m.phi_i_deg),
        Real(m.theta_o_deg),
        Real(m.phi_o_deg),
        Real(s.brdf[0]),
        Real(s.brdf[1]),
        Real(s.brdf[2]),
        Real(s.std[0]),
        Real(s.std[1]),
        Real(s.std[2]),
        Integer(i64::from(s.flags)),
        Real(s.rig_time_s),
    ];
    base.into_iter().chain(budget).collect()
}

/// A sample from a row selected with `SAMPLE_COLUMNS`.
pub(super) fn sample_from_row(r: &Row<'_>) -> rusqlite::Result<Sample> {
    Ok(Sample {
        plan_index: r.get(0)?,
        nominal: Pose::new(r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?),
        measured: Pose::new(r.get(5)?, r.get(6)?, r.get(7)?, r.get(8)?),
        brdf: [r.get(9)?, r.get(10)?, r.get(11)?],
        std: [r.get(12)?, r.get(13)?, r.get(14)?],
        flags: r.get(15)?,
        rig_time_s: r.get(16)?,
        budget: budget_from_row(r)?,
    })
}

/// The budget's columns of a row: a component is known only when all three channels are.
fn budget_from_row(r: &Row<'_>) -> rusqlite::Result<Budget> {
    let mut parts = [None; 7];
    for (k, part) in parts.iter_mut().enumerate() {
        let at = BASE_COLUMNS + 3 * k;
        let v: [Option<f64>; 3] = [r.get(at)?, r.get(at + 1)?, r.get(at + 2)?];
        *part = match v {
            [Some(a), Some(b), Some(c)] => Some([a, b, c]),
            _ => None,
        };
    }
    let [noise, dark, calibration, angle, patch, drift, backlash] = parts;
    Ok(Budget { noise, dark, calibration, angle, patch, drift, backlash })
}
