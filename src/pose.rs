//! `Pose`: one measurement geometry (ωi, ωo) in the sample frame, in degrees as files carry it.
//! Owns the conversion to and from unit vectors and the range an angle from outside may have
//! (finite, within ±720°); reachability and joint angles live in
//! `kinematics`, coordinates beyond spherical ↔ vector in `gonio_brdf::coords`.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Largest |angle| (degrees) a pose may carry; within it angles are normalized (mod 360°,
/// `kinematics::canonical`), beyond it they are refused as a mistake, not a direction.
pub const MAX_ABS_ANGLE_DEG: f64 = 720.0;

/// Why one angle is out of range, or `None` when it is finite and within ±720°.
pub fn angle_problem(value: f64) -> Option<String> {
    if !value.is_finite() {
        Some(format!("{value} is not a finite angle"))
    } else if value.abs() > MAX_ABS_ANGLE_DEG {
        Some(format!("{value}° is outside ±{MAX_ABS_ANGLE_DEG}°"))
    } else {
        None
    }
}

/// The first out-of-range angle of `pose`: (field name, value, reason).
pub fn pose_problem(pose: &Pose) -> Option<(&'static str, f64, String)> {
    [
        ("theta_i_deg", pose.theta_i_deg),
        ("phi_i_deg", pose.phi_i_deg),
        ("theta_o_deg", pose.theta_o_deg),
        ("phi_o_deg", pose.phi_o_deg),
    ]
    .into_iter()
    .find_map(|(field, v)| angle_problem(v).map(|why| (field, v, why)))
}

/// Light and camera directions in the sample frame (DESIGN.md §2): θ from the normal, φ from x,
/// all in degrees. ωi points from the sample to the light, ωo to the camera. In files every
/// field is required: a missing azimuth is an error, never 0° by default.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub theta_i_deg: f64,
    pub phi_i_deg: f64,
    pub theta_o_deg: f64,
    pub phi_o_deg: f64,
}

impl Pose {
    pub fn new(theta_i_deg: f64, phi_i_deg: f64, theta_o_deg: f64, phi_o_deg: f64) -> Self {
        Self { theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg }
    }

    /// Unit vector towards the light.
    pub fn wi(&self) -> DVec3 {
        gonio_brdf::coords::spherical_to_vec(
            self.theta_i_deg.to_radians(),
            self.phi_i_deg.to_radians(),
        )
    }

    /// Unit vector towards the camera.
    pub fn wo(&self) -> DVec3 {
        gonio_brdf::coords::spherical_to_vec(
            self.theta_o_deg.to_radians(),
            self.phi_o_deg.to_radians(),
        )
    }

    /// The pose whose directions are `wi`, `wo` (need not be normalized).
    pub fn from_dirs(wi: DVec3, wo: DVec3) -> Self {
        let (ti, pi) = gonio_brdf::coords::vec_to_spherical(wi);
        let (to, po) = gonio_brdf::coords::vec_to_spherical(wo);
        Self::new(ti.to_degrees(), pi.to_degrees(), to.to_degrees(), po.to_degrees())
    }

    /// True when every angle is a finite number.
    pub fn is_finite(&self) -> bool {
        [self.theta_i_deg, self.phi_i_deg, self.theta_o_deg, self.phi_o_deg]
            .iter()
            .all(|a| a.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_beyond_two_turns_or_not_finite_are_named() {
        assert_eq!(angle_problem(-720.0), None);
        assert!(angle_problem(720.5).unwrap().contains("±720"));
        assert!(angle_problem(f64::NAN).unwrap().contains("not a finite"));
        let p = Pose::new(10.0, 0.0, 20.0, 3.6e17);
        assert_eq!(pose_problem(&p).unwrap().0, "phi_o_deg");
        assert!(serde_json::from_str::<Pose>(
            r#"{"theta_i_deg": 1, "phi_i_deg": 0, "theta_o_deg": 2}"#
        )
        .unwrap_err()
        .to_string()
        .contains("missing field `phi_o_deg`"));
    }
}
