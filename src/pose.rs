//! `Pose`: one measurement geometry (ωi, ωo) in the sample frame, in degrees as files carry it.
//! Owns the conversion to and from unit vectors; reachability and joint angles live in
//! `kinematics`, coordinates beyond spherical ↔ vector in `gonio_brdf::coords`.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Light and camera directions in the sample frame (DESIGN.md §2): θ from the normal, φ from x,
/// all in degrees. ωi points from the sample to the light, ωo to the camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub theta_i_deg: f64,
    #[serde(default)]
    pub phi_i_deg: f64,
    pub theta_o_deg: f64,
    #[serde(default)]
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
