//! The rig's world geometry: joint angles → the light and camera directions in the sample
//! frame, their positions, the occlusion rule and the points of the patch the camera's region of
//! interest covers. Angles in radians, lengths in metres. Motor → arm conversion is the rig's.

use glam::DVec3;

use crate::spec::GeometrySpec;

/// The arms' actual angles (radians); absent axes are 0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointAngles {
    pub theta_i: f64,
    pub phi_i: f64,
    pub theta_o: f64,
    pub phi_o: f64,
    pub sample_phi: f64,
}

/// Unit vector at signed polar angle `theta` in the vertical plane of azimuth `phi`
/// (negative θ lies on the far side: azimuth φ + π).
fn arm_direction(theta: f64, phi: f64) -> DVec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    DVec3::new(st * cp, st * sp, ct)
}

/// Rotates a world vector into the frame of a sample turned by `psi` about its normal.
fn into_sample_frame(v: DVec3, psi: f64) -> DVec3 {
    let (s, c) = psi.sin_cos();
    DVec3::new(c * v.x + s * v.y, -s * v.x + c * v.y, v.z)
}

impl JointAngles {
    /// ωi: sample centre → light, in the sample frame.
    pub fn wi(&self) -> DVec3 {
        into_sample_frame(arm_direction(self.theta_i, self.phi_i), self.sample_phi)
    }

    /// ωo: sample centre → camera, in the sample frame.
    pub fn wo(&self) -> DVec3 {
        into_sample_frame(arm_direction(self.theta_o, self.phi_o), self.sample_phi)
    }
}

/// The scene for one exposure, in the sample frame (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scene {
    /// Light source position.
    pub light: DVec3,
    /// Camera pinhole position.
    pub camera: DVec3,
    /// Side of the square patch, m.
    pub patch_m: f64,
    /// True when the nearer device blocks the other (DESIGN.md §4: dark frame).
    pub blocked: bool,
}

impl Scene {
    /// Places light and camera at their distances along ωi, ωo.
    pub fn new(joints: &JointAngles, g: &GeometrySpec) -> Self {
        let (dl, dc) = (g.light_distance_mm * 1e-3, g.camera_distance_mm * 1e-3);
        let (wi, wo) = (joints.wi(), joints.wo());
        Scene {
            light: wi * dl,
            camera: wo * dc,
            patch_m: g.sample_size_mm * 1e-3,
            blocked: blocked(wi, wo, dl, dc, g.occlusion_radius_mm * 1e-3),
        }
    }

    /// Centre of ROI pixel (`col`, `row`) of an `n` × `n` grid on the patch (z = 0): the ROI is
    /// the patch resampled on a regular grid (x along columns, y along rows).
    pub fn patch_point(&self, col: u32, row: u32, n: u32) -> DVec3 {
        let cell = self.patch_m / n as f64;
        let half = 0.5 * self.patch_m;
        DVec3::new((col as f64 + 0.5) * cell - half, (row as f64 + 0.5) * cell - half, 0.0)
    }
}

/// Occlusion: the nearer of light and camera sits within `radius` of the other's line of sight
/// to the sample centre (only when both are on the same side, angle < 90°).
pub fn blocked(wi: DVec3, wo: DVec3, dl: f64, dc: f64, radius: f64) -> bool {
    let cos = wi.dot(wo).clamp(-1.0, 1.0);
    if cos <= 0.0 {
        return false;
    }
    let sin = (1.0 - cos * cos).sqrt();
    dl.min(dc) * sin < radius
}

/// Irradiance from a point source of intensity `i_w_sr` at `light` on the surface point `p`
/// (normal z): E = I·cos θi'/r², W/m²; also returns ωi' (unit, p → light).
pub fn irradiance(i_w_sr: f64, light: DVec3, p: DVec3) -> (f64, DVec3) {
    let d = light - p;
    let r2 = d.length_squared();
    let wi = d / r2.sqrt();
    (i_w_sr * wi.z.max(0.0) / r2, wi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_follow_design_conventions() {
        let d = |deg: f64| deg.to_radians();
        let j = JointAngles {
            theta_i: d(-30.0),
            theta_o: d(45.0),
            phi_o: d(90.0),
            ..Default::default()
        };
        // Negative θi: the far side of the normal, azimuth 180°.
        assert!((j.wi() - DVec3::new(-0.5, 0.0, 0.75f64.sqrt())).length() < 1e-12);
        assert!((j.wo() - DVec3::new(0.0, d(45.0).sin(), d(45.0).cos())).length() < 1e-12);
        // Turning the sample by +90° turns both directions by −90° in its frame.
        let r = JointAngles { sample_phi: d(90.0), ..j };
        assert!((r.wo() - DVec3::new(d(45.0).sin(), 0.0, d(45.0).cos())).length() < 1e-12);
    }

    #[test]
    fn occlusion_is_the_nearer_device_in_the_line_of_sight() {
        let wi = arm_direction(0.2, 0.0);
        // 30 mm at 0.4 m: blocked below asin(0.075) ≈ 4.3°.
        let near = arm_direction(0.2 + 0.07, 0.0);
        let far = arm_direction(0.2 + 0.08, 0.0);
        assert!(blocked(wi, near, 0.5, 0.4, 0.03));
        assert!(!blocked(wi, far, 0.5, 0.4, 0.03));
        assert!(!blocked(wi, -wi, 0.5, 0.4, 0.03));
    }

    #[test]
    fn irradiance_is_inverse_square_cosine() {
        let light = arm_direction(0.5, 0.0) * 0.5;
        let (e, wi) = irradiance(2.0, light, DVec3::ZERO);
        assert!((e - 2.0 * 0.5f64.cos() / 0.25).abs() < 1e-12);
        assert!((wi.length() - 1.0).abs() < 1e-12);
    }
}
