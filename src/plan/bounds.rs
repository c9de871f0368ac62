//! The documented ranges of every number a plan file or a strategy brings in from outside:
//! angles finite and within ±720° (`pose`'s rule; normalized afterwards by `kinematics`), a plan of at most
//! `MAX_POSES` poses (counted before anything is allocated), adaptive budgets and passes, plan
//! file sizes. Only the checks; the strategies that use them are their own modules.

use super::PlanError;
use crate::kinematics::ANGLE_EPS_DEG;
use crate::pose::Pose;
pub use crate::pose::{angle_problem, pose_problem, MAX_ABS_ANGLE_DEG};

/// Most poses a plan or a strategy may make (a memory and rig-time guard: a typo such as a
/// 1e-9° step would otherwise ask for 10¹⁰ poses).
pub const MAX_POSES: usize = 1_000_000;

/// Most poses an adaptive plan may grow to: as many as any plan may hold. Its refinement
/// passes find neighbours through a bucket index (`plan::adaptive::index`, not every pair), so
/// a 100,000-pose plan is made in seconds and this budget in under two minutes
/// (`benches/plan_scale.rs`). Refinement keeps its poses `adaptive::MIN_SPACING_DEG` apart,
/// so a plan ends below its budget where that spacing fills the reachable space (the
/// bench's rig: at about 408,000 poses).
pub const MAX_ADAPTIVE_BUDGET: u32 = MAX_POSES as u32;

/// Why the adaptive budget stops at `MAX_ADAPTIVE_BUDGET` (said with the error).
pub const BUDGET_LIMIT_WHY: &str = "an adaptive plan grows to its budget, and a plan may hold \
    at most that many poses (a memory and rig-time guard: `plan::bounds::MAX_POSES`)";

/// Adaptive passes range (pass 1 is the coarse grid).
pub const MAX_ADAPTIVE_PASSES: u32 = 1_000;

/// Largest plan or pose-list file read (bytes): 10⁶ poses at ~100 bytes each, with room.
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// `n` (a count computed in floating point, possibly huge or infinite) is at most
/// `MAX_POSES`; else the error names `what` and the number it would have made.
pub fn check_pose_count(field: &str, what: &str, n: f64) -> Result<(), PlanError> {
    if n <= MAX_POSES as f64 {
        return Ok(());
    }
    let count = if n.is_finite() { format!("{n:.0}") } else { "more than 10^308".into() };
    Err(PlanError::BadSpec {
        field: field.to_string(),
        message: format!(
            "{what} would make {count} poses, more than the {MAX_POSES} a plan may hold"
        ),
    })
}

/// Key of the directions a pose measures: the canonical pose (θ ≥ 0, φ mod 360°) in steps of
/// `ANGLE_EPS_DEG`, an azimuth that does not matter (θ = 0) as 0.
fn direction_key(pose: &Pose) -> [i64; 4] {
    let c = crate::kinematics::canonical(pose);
    let q = |a: f64| (a / ANGLE_EPS_DEG).round() as i64;
    let turn = q(360.0);
    let az = |theta: f64, phi: f64| if q(theta) == 0 { 0 } else { q(phi).rem_euclid(turn) };
    [
        q(c.theta_i_deg),
        az(c.theta_i_deg, c.phi_i_deg),
        q(c.theta_o_deg),
        az(c.theta_o_deg, c.phi_o_deg),
    ]
}

/// The first pose that measures the same directions as an earlier one: (earlier, later)
/// indices. Poses must have finite angles within ±720° (see `pose_problem`).
pub fn first_duplicate(poses: &[Pose]) -> Option<(usize, usize)> {
    let mut seen = std::collections::HashMap::with_capacity(poses.len());
    for (i, p) in poses.iter().enumerate() {
        if let Some(&first) = seen.get(&direction_key(p)) {
            return Some((first, i));
        }
        seen.insert(direction_key(p), i);
    }
    None
}

/// `value` within `lo..=hi`, else a `BadSpec` naming `field` and the range.
pub fn check_u32(field: &str, value: u32, lo: u32, hi: u32) -> Result<(), PlanError> {
    if (lo..=hi).contains(&value) {
        return Ok(());
    }
    Err(PlanError::BadSpec {
        field: field.to_string(),
        message: format!("must be {lo}…{hi}, got {value}"),
    })
}

/// The file at `path` is at most `MAX_FILE_BYTES` (checked before it is read).
pub fn check_file_size(path: &std::path::Path) -> Result<(), PlanError> {
    let meta = std::fs::metadata(path)
        .map_err(|source| PlanError::Io { path: path.to_path_buf(), source })?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(PlanError::TooLarge { path: path.to_path_buf(), bytes: meta.len() });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_at_the_limit_pass_and_above_it_name_the_number() {
        assert!(check_pose_count("grid", "the grid", MAX_POSES as f64).is_ok());
        let e = check_pose_count("grid", "the grid", 1_000_001.0).unwrap_err().to_string();
        assert!(e.contains("1000001 poses") && e.contains("1000000"), "{e}");
        let e = check_pose_count("grid", "the grid", f64::INFINITY).unwrap_err().to_string();
        assert!(e.contains("more than 10^308"), "{e}");
    }

    #[test]
    fn the_same_directions_written_differently_are_duplicates() {
        let a = Pose::new(30.0, 0.0, 40.0, 180.0);
        // −θ is the far side; φ mod 360°; the azimuth of θ = 0 does not matter.
        assert_eq!(first_duplicate(&[a, Pose::new(-30.0, 180.0, 40.0, -180.0)]), Some((0, 1)));
        assert_eq!(first_duplicate(&[a, Pose::new(30.0, 360.0, 40.0, 540.0)]), Some((0, 1)));
        let n = Pose::new(0.0, 0.0, 40.0, 10.0);
        assert_eq!(first_duplicate(&[n, Pose::new(0.0, 77.0, 40.0, 10.0)]), Some((0, 1)));
        assert_eq!(first_duplicate(&[a, n, Pose::new(30.0, 0.0, 40.0, 179.0)]), None);
    }
}
