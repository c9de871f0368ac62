//! Coordinates of the sample frame (z = normal, φ from x, radians): spherical ↔ vector,
//! Rusinkiewicz half/difference coordinates both ways with MERL's conventions, and the
//! isotropic reduction (θi, θo, φd). Binning of these coordinates into MERL tables is `table`'s.

use glam::DVec3;
use std::f64::consts::{PI, TAU};

/// Unit vector for polar angle `theta` and azimuth `phi` (radians).
pub fn spherical_to_vec(theta: f64, phi: f64) -> DVec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    DVec3::new(st * cp, st * sp, ct)
}

/// (θ, φ) in radians of a direction (need not be normalized); φ in [0, 2π).
pub fn vec_to_spherical(v: DVec3) -> (f64, f64) {
    // θ = atan2(|v_xy|, v_z): exact to an ulp everywhere, and needs no normalization; acos(z)
    // loses digits near the normal (1 ulp of z is ~1e-12 rad of θ at θ ≈ 1e-4).
    let theta = v.x.hypot(v.y).atan2(v.z);
    (theta, wrap_tau(v.y.atan2(v.x)))
}

/// An angle wrapped into [0, 2π).
fn wrap_tau(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// Rusinkiewicz (1998) half/difference coordinates of a direction pair, radians.
///
/// MERL's conventions (BRDFRead.cpp, `std_coords_to_half_diff_coords`): h = normalize(ωi + ωo)
/// has polar angle θh and azimuth φh; the difference vector d is ωi rotated by −φh about the
/// normal z and then by −θh about the binormal y, with polar angle θd and azimuth φd. MERL's
/// atan2 gives φ in (−π, π]; here φh and φd are in [0, 2π) (same directions). Swapping ωi and
/// ωo maps φd to φd + π (reciprocity), which is why MERL tables fold φd into [0, π).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfDiff {
    pub theta_h: f64,
    pub phi_h: f64,
    pub theta_d: f64,
    pub phi_d: f64,
}

/// Rotation of `v` by `angle` about z (right-handed).
fn rot_z(v: DVec3, angle: f64) -> DVec3 {
    let (s, c) = angle.sin_cos();
    DVec3::new(v.x * c - v.y * s, v.x * s + v.y * c, v.z)
}

/// Rotation of `v` by `angle` about y (right-handed).
fn rot_y(v: DVec3, angle: f64) -> DVec3 {
    let (s, c) = angle.sin_cos();
    DVec3::new(v.x * c + v.z * s, v.y, v.z * c - v.x * s)
}

/// Half/difference coordinates of unit vectors `wi`, `wo`; `None` when ωi = −ωo (no half
/// vector).
pub fn to_half_diff(wi: DVec3, wo: DVec3) -> Option<HalfDiff> {
    let h = (wi + wo).try_normalize()?;
    let theta_h = h.z.clamp(-1.0, 1.0).acos();
    let phi_h = h.y.atan2(h.x);
    let d = rot_y(rot_z(wi, -phi_h), -theta_h);
    let theta_d = d.z.clamp(-1.0, 1.0).acos();
    let phi_d = d.y.atan2(d.x);
    Some(HalfDiff { theta_h, phi_h: wrap_tau(phi_h), theta_d, phi_d: wrap_tau(phi_d) })
}

/// The unit vectors (ωi, ωo) of half/difference coordinates (inverse of [`to_half_diff`]):
/// d rotated by θh about y and by φh about z is ωi; ωo is ωi reflected about h.
pub fn from_half_diff(hd: HalfDiff) -> (DVec3, DVec3) {
    let d = spherical_to_vec(hd.theta_d, hd.phi_d);
    let to_world = |v: DVec3| rot_z(rot_y(v, hd.theta_h), hd.phi_h);
    (to_world(d), to_world(DVec3::new(-d.x, -d.y, d.z)))
}

/// The isotropic reduction of a pair: (θi, θo, φd) with φd = φo − φi folded into [0, π]
/// (an isotropic, reciprocal BRDF is even in φd). Radians.
pub fn to_isotropic(wi: DVec3, wo: DVec3) -> (f64, f64, f64) {
    let (theta_i, phi_i) = vec_to_spherical(wi);
    let (theta_o, phi_o) = vec_to_spherical(wo);
    let d = wrap_tau(phi_o - phi_i);
    (theta_i, theta_o, if d > PI { TAU - d } else { d })
}

/// The canonical pair of an isotropic reduction: ωi at azimuth 0, ωo at azimuth φd.
pub fn from_isotropic(theta_i: f64, theta_o: f64, phi_d: f64) -> (DVec3, DVec3) {
    (spherical_to_vec(theta_i, 0.0), spherical_to_vec(theta_o, phi_d))
}
