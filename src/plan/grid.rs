//! The grid strategy: poses on regular steps of θi, θo and φd (or in the plane of incidence),
//! in loop order — and, for anisotropic materials, of φi too. Reachability filtering and
//! ordering are the planner's (`plan`).
//!
//! # Anisotropic grids
//! An anisotropic BRDF depends on φi as well as on φd = φo − φi. Every model gonio renders and
//! fits is symmetric under a half turn about the normal (the anisotropic Beckmann D depends on
//! h_x² and h_y²; Fresnel and G on dot products): f(R_π ωi, R_π ωo) = f(ωi, ωo). So φi steps
//! over [0°, 180°) and φd over [0°, 360°). At θi = 0, φi means nothing (φi = 0) and the half
//! turn leaves ωi alone: φo over [0°, 180°). At θo = 0: φo = φi. In the plane of incidence,
//! each φi is one plane through the normal, swept as the isotropic in-plane grid sweeps φi = 0.

use super::bounds::check_pose_count;
use super::spec::GridSpec;
use super::PlanError;
use crate::kinematics::wrap360;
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

/// How many values 0, step, 2·step, … lie below `max` (a period: `max` itself is 0 again).
fn step_count_below(max: f64, step: f64) -> f64 {
    ((max / step) - 1e-9).ceil().max(1.0)
}

/// 0, step, 2·step, … below `max`; `step_count_below(max, step)` values (checked to be small).
fn steps_below(max: f64, step: f64) -> Vec<f64> {
    let n = step_count_below(max, step) as usize;
    (0..n).map(|k| k as f64 * step).collect()
}

/// The number of poses `poses` makes, in closed form (θi = 0 or θo = 0 taken once; in-plane:
/// both sides of the normal for θi > 0), computed before anything is allocated.
pub fn pose_count(spec: &GridSpec, theta_max: f64) -> f64 {
    let ni = step_count(theta_max, spec.theta_i_step_deg);
    let no = step_count(theta_max, spec.theta_o_step_deg);
    if let Some(step) = spec.phi_i_step_deg {
        let np = step_count_below(180.0, step);
        return if spec.in_plane {
            (ni - 1.0) * np * (2.0 * no - 1.0) + (no - 1.0) * np + 1.0
        } else {
            let nd = step_count_below(360.0, spec.phi_d_step_deg);
            let nd_half = step_count_below(180.0, spec.phi_d_step_deg);
            (ni - 1.0) * (no - 1.0) * np * nd + (no - 1.0) * nd_half + (ni - 1.0) * np + 1.0
        };
    }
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
        let range = if spec.anisotropic() { 360.0 } else { 180.0 };
        check_pose_count("phi_d_step_deg", "this step", step_count(range, spec.phi_d_step_deg))?;
    }
    if let Some(step) = spec.phi_i_step_deg {
        check_step("phi_i_step_deg", step, 180.0)?;
        check_pose_count("phi_i_step_deg", "this step", step_count(180.0, step))?;
    }
    let count = pose_count(spec, theta_max);
    check_pose_count("grid", "the grid", count)?;
    if let Some(step) = spec.phi_i_step_deg {
        return Ok(anisotropic_poses(spec, theta_max, step, count as usize));
    }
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

/// The anisotropic grid (module header, "Anisotropic grids") in strategy order: θi outer, θo,
/// φi, then φd; `count` poses (`pose_count`).
fn anisotropic_poses(spec: &GridSpec, theta_max: f64, phi_i_step: f64, count: usize) -> Vec<Pose> {
    let ti = steps(theta_max, spec.theta_i_step_deg);
    let to = steps(theta_max, spec.theta_o_step_deg);
    let pi = steps_below(180.0, phi_i_step);
    let mut out = Vec::with_capacity(count);
    if spec.in_plane {
        for &a in &ti {
            if a == 0.0 {
                // The planes through the normal differ only in the camera's azimuth.
                out.push(Pose::new(0.0, 0.0, 0.0, 0.0));
                for &p in &pi {
                    out.extend(to.iter().filter(|&&b| b > 0.0).map(|&b| Pose::new(0.0, 0.0, b, p)));
                }
                continue;
            }
            for &p in &pi {
                for &b in to.iter().rev().filter(|&&b| b > 0.0) {
                    out.push(Pose::new(a, p, b, p + 180.0));
                }
                out.extend(to.iter().map(|&b| Pose::new(a, p, b, p)));
            }
        }
        return out;
    }
    let pd = steps_below(360.0, spec.phi_d_step_deg);
    let pd_half = steps_below(180.0, spec.phi_d_step_deg);
    for &a in &ti {
        for &b in &to {
            match (a == 0.0, b == 0.0) {
                (true, true) => out.push(Pose::new(0.0, 0.0, 0.0, 0.0)),
                (true, false) => out.extend(pd_half.iter().map(|&d| Pose::new(0.0, 0.0, b, d))),
                (false, true) => out.extend(pi.iter().map(|&p| Pose::new(a, p, 0.0, p))),
                (false, false) => {
                    for &p in &pi {
                        out.extend(pd.iter().map(|&d| Pose::new(a, p, b, wrap360(p + d))));
                    }
                }
            }
        }
    }
    out
}
