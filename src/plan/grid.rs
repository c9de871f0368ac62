//! The grid strategy: poses on regular steps of θi, θo and φd (or in the plane of incidence),
//! in loop order. Reachability filtering and ordering are the planner's (`plan`).

use super::bounds::check_pose_count;
use super::spec::GridSpec;
use super::PlanError;
use crate::pose::Pose;

/// How many values 0, step, 2·step, … up to `max` (inclusive, within 1e-9°) there are, in
/// floating point (possibly huge: it is checked before anything is allocated).
fn step_count(max: f64, step: f64) -> f64 {
    ((max / step) + 1e-9).floor() + 1.0
}

/// 0, step, 2·step, … up to `max`; `step_count(max, step)` values (checked to be small).
fn steps(max: f64, step: f64) -> Vec<f64> {
    let n = step_count(max, step) as usize;
    (0..n).map(|k| k as f64 * step).collect()
}

/// The number of poses `poses` makes, in closed form (θi = 0 or θo = 0 taken once; in-plane:
/// both sides of the normal for θi > 0), computed before anything is allocated.
pub fn pose_count(spec: &GridSpec, theta_max: f64) -> f64 {
    let ni = step_count(theta_max, spec.theta_i_step_deg);
    let no = step_count(theta_max, spec.theta_o_step_deg);
    if spec.in_plane {
        no + (ni - 1.0) * (2.0 * no - 1.0)
    } else {
        let nd = step_count(180.0, spec.phi_d_step_deg);
        (ni - 1.0) * (no - 1.0) * nd + ni + no - 1.0
    }
}

fn check_step(field: &str, step: f64, max: f64) -> Result<(), PlanError> {
    if !step.is_finite() || step <= 0.0 || step > max {
        return Err(PlanError::BadSpec {
            field: field.to_string(),
            message: format!("must be a number in (0, {max}], got {step}"),
        });
    }
    Ok(())
}

/// The grid's poses in strategy order (θi outer, θo, φd inner); `default_theta_max_deg` applies
/// when the spec has no `theta_max_deg`.
pub fn poses(spec: &GridSpec, default_theta_max_deg: f64) -> Result<Vec<Pose>, PlanError> {
    let theta_max = spec.theta_max_deg.unwrap_or(default_theta_max_deg);
    if !theta_max.is_finite() || !(0.0..=90.0).contains(&theta_max) {
        return Err(PlanError::BadSpec {
            field: "theta_max_deg".into(),
            message: format!("must be within 0…90, got {theta_max}"),
        });
    }
    check_step("theta_i_step_deg", spec.theta_i_step_deg, 90.0)?;
    check_step("theta_o_step_deg", spec.theta_o_step_deg, 90.0)?;
    if !spec.in_plane {
        check_step("phi_d_step_deg", spec.phi_d_step_deg, 180.0)?;
    }
    // Each axis of the grid on its own (a φd axis is allocated even where θi has one value),
    // then the whole grid.
    check_pose_count(
        "theta_i_step_deg",
        "this step",
        step_count(theta_max, spec.theta_i_step_deg),
    )?;
    check_pose_count(
        "theta_o_step_deg",
        "this step",
        step_count(theta_max, spec.theta_o_step_deg),
    )?;
    if !spec.in_plane {
        check_pose_count("phi_d_step_deg", "this step", step_count(180.0, spec.phi_d_step_deg))?;
    }
    let count = pose_count(spec, theta_max);
    check_pose_count("grid", "the grid", count)?;
    let ti = steps(theta_max, spec.theta_i_step_deg);
    let to = steps(theta_max, spec.theta_o_step_deg);
    let pd = if spec.in_plane { vec![0.0, 180.0] } else { steps(180.0, spec.phi_d_step_deg) };
    let mut out = Vec::with_capacity(count as usize);
    for &a in &ti {
        if spec.in_plane {
            // The camera sweeps through the plane: far side (φd = 180°) from grazing to the
            // normal, then the near side (φd = 0°) out again.
            for &b in to.iter().rev().filter(|&&b| b > 0.0 && a > 0.0) {
                out.push(Pose::new(a, 0.0, b, 180.0));
            }
            for &b in &to {
                out.push(Pose::new(a, 0.0, b, 0.0));
            }
            continue;
        }
        for &b in &to {
            for &d in &pd {
                if (a == 0.0 || b == 0.0) && d != 0.0 {
                    continue;
                }
                out.push(Pose::new(a, 0.0, b, d));
            }
        }
    }
    Ok(out)
}
