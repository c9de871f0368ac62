//! Coordinates of the sample frame: spherical ↔ vector (z = normal, φ from x).
//! Rusinkiewicz half/difference coordinates and the isotropic reduction also live here.

use glam::DVec3;

/// Unit vector for polar angle `theta` and azimuth `phi` (radians).
pub fn spherical_to_vec(theta: f64, phi: f64) -> DVec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    DVec3::new(st * cp, st * sp, ct)
}

/// (θ, φ) in radians of a direction (need not be normalized); φ in [0, 2π).
pub fn vec_to_spherical(v: DVec3) -> (f64, f64) {
    let v = v.normalize_or_zero();
    let theta = v.z.clamp(-1.0, 1.0).acos();
    let mut phi = v.y.atan2(v.x);
    if phi < 0.0 {
        phi += std::f64::consts::TAU;
    }
    (theta, phi)
}
