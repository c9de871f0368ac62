//! The list strategy: poses read from a CSV file (header `theta_i_deg,phi_i_deg,theta_o_deg,
//! phi_o_deg`, any order, φ columns optional), with every bad row named by line and column.
//! Filtering and ordering are the planner's (`plan`).

use std::path::Path;

use super::PlanError;
use crate::pose::Pose;

const COLUMNS: [&str; 4] = ["theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg"];

/// The poses of the CSV file at `path`, in file order.
pub fn read(path: &Path) -> Result<Vec<Pose>, PlanError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|source| PlanError::Io { path: path.to_path_buf(), source })?;
    parse(&text, &origin)
}

/// The poses of CSV `text`; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<Vec<Pose>, PlanError> {
    let bad =
        |line: u64, message: String| PlanError::List { origin: origin.to_string(), line, message };
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let header = reader.headers().map_err(|e| bad(1, e.to_string()))?.clone();
    let mut index = [None; 4];
    for (col, name) in header.iter().enumerate() {
        let Some(k) = COLUMNS.iter().position(|c| *c == name) else {
            return Err(bad(
                1,
                format!("unknown column `{name}` (expected {})", COLUMNS.join(",")),
            ));
        };
        if index[k].is_some() {
            return Err(bad(1, format!("column `{name}` appears twice")));
        }
        index[k] = Some(col);
    }
    for k in [0, 2] {
        if index[k].is_none() {
            return Err(bad(1, format!("missing column `{}`", COLUMNS[k])));
        }
    }
    let mut poses = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            bad(line, e.to_string())
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let mut v = [0.0f64; 4];
        for (k, slot) in index.iter().enumerate() {
            let Some(col) = slot else { continue };
            let field = record.get(*col).unwrap_or("");
            let x: f64 = field.parse().map_err(|_| {
                bad(line, format!("column {}: `{field}` is not a number", COLUMNS[k]))
            })?;
            if !x.is_finite() {
                return Err(bad(
                    line,
                    format!("column {}: `{field}` is not a finite angle", COLUMNS[k]),
                ));
            }
            v[k] = x;
        }
        poses.push(Pose::new(v[0], v[1], v[2], v[3]));
    }
    Ok(poses)
}
