//! The list strategy: poses read from a CSV file (header `theta_i_deg,phi_i_deg,theta_o_deg,
//! phi_o_deg`, any order, φ columns optional), with every bad row named by line and column:
//! angles within ±720°, at most `bounds::MAX_POSES` rows, no pose twice. Filtering and
//! ordering are the planner's (`plan`).

use std::path::Path;

use super::bounds::{self, MAX_POSES};
use super::spec::ListSpec;
use super::PlanError;
use crate::pose::Pose;

const COLUMNS: [&str; 4] = ["theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg"];

/// The list's requested poses in file order, rotated to φi = 0 when `isotropic` (and how many
/// that rotation changed); two rows that rotate onto one pose are refused.
pub fn candidates(spec: &ListSpec) -> Result<(Vec<Pose>, usize), PlanError> {
    let poses = read(Path::new(&spec.path))?;
    if !spec.isotropic {
        return Ok((poses, 0));
    }
    let mut rotated = 0;
    let poses: Vec<Pose> = poses
        .into_iter()
        .map(|p| {
            let r = isotropic_rotation(&p);
            rotated += usize::from(r != p);
            r
        })
        .collect();
    if let Some((first, again)) = bounds::first_duplicate(&poses) {
        return Err(PlanError::Pose {
            origin: spec.path.clone(),
            index: again,
            message: format!("after the isotropic rotation it measures the same as pose {first}"),
        });
    }
    Ok((poses, rotated))
}

/// The pose rotated about the sample normal so that φi = 0 (φo' = φo − φi): the same
/// measurement for an isotropic material. Unchanged when θi = 0 or φi is already 0.
pub fn isotropic_rotation(p: &Pose) -> Pose {
    let c = crate::kinematics::canonical(p);
    if c.theta_i_deg == 0.0 || c.phi_i_deg == 0.0 {
        return *p;
    }
    Pose::new(
        c.theta_i_deg,
        0.0,
        c.theta_o_deg,
        crate::kinematics::wrap360(c.phi_o_deg - c.phi_i_deg),
    )
}

/// The poses of the CSV file at `path`, in file order.
pub fn read(path: &Path) -> Result<Vec<Pose>, PlanError> {
    let origin = path.display().to_string();
    bounds::check_file_size(path)?;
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
    let mut lines = Vec::new();
    let mut rows = 0usize;
    for record in reader.records() {
        rows += 1;
        if rows > MAX_POSES {
            continue; // only counted, for the error below
        }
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
            if let Some(why) = bounds::angle_problem(x) {
                return Err(bad(line, format!("column {}: {why}", COLUMNS[k])));
            }
            v[k] = x;
        }
        poses.push(Pose::new(v[0], v[1], v[2], v[3]));
        lines.push(line);
    }
    if rows > MAX_POSES {
        return Err(bad(1, format!("{rows} poses is more than the {MAX_POSES} a plan may hold")));
    }
    if let Some((first, again)) = bounds::first_duplicate(&poses) {
        return Err(bad(
            lines[again],
            format!("the same directions as line {} (a pose is measured once)", lines[first]),
        ));
    }
    Ok(poses)
}
