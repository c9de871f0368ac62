//! The Rusinkiewicz strategy: one pose per (θh, θd, φd) bin centre, θh on MERL's √ spacing,
//! and the inverse — the bin a pose falls in — so a plan's poses can be traced to their bins.
//! The coordinate transforms are `gonio_brdf::coords`'; filtering and ordering are `plan`'s.
//!
//! # Anisotropic bins
//! With `phi_h_bins`, φh (the half vector's azimuth, which an isotropic BRDF ignores) gets
//! uniform bins over [0°, 180°): a half turn about the normal leaves every model gonio fits
//! unchanged (`plan::grid`, "Anisotropic grids"), and reciprocity keeps φd in [0°, 180°).

use gonio_brdf::coords::{from_half_diff, to_half_diff, HalfDiff};

use super::bounds::{check_pose_count, check_u32};
use super::spec::RusinkiewiczSpec;
use super::PlanError;
use crate::kinematics::wrap360;
use crate::pose::Pose;

/// A bin: (θh bin, θd bin, φd bin).
pub type Bin = (u32, u32, u32);

fn check(spec: &RusinkiewiczSpec) -> Result<(), PlanError> {
    for (field, n) in [
        ("theta_h_bins", spec.theta_h_bins),
        ("theta_d_bins", spec.theta_d_bins),
        ("phi_d_bins", spec.phi_d_bins),
    ] {
        check_u32(field, n, 1, 360)?;
    }
    if let Some(n) = spec.phi_h_bins {
        check_u32("phi_h_bins", n, 1, 360)?;
    }
    let count = f64::from(spec.theta_h_bins)
        * f64::from(spec.theta_d_bins)
        * f64::from(spec.phi_d_bins)
        * f64::from(spec.phi_h_bins.unwrap_or(1));
    check_pose_count("rusinkiewicz", "one pose per bin", count)
}

/// Centre of φh bin `k` of an anisotropic plan, degrees: (k + ½)·180°/n.
pub fn phi_h_center(spec: &RusinkiewiczSpec, k: u32) -> f64 {
    (f64::from(k) + 0.5) * 180.0 / f64::from(spec.phi_h_bins.unwrap_or(1))
}

/// Centre of a bin, (θh, θd, φd) in degrees: θh = 90°·((k + ½)/n)² (the middle of the bin in
/// √ spacing), θd = (j + ½)·90°/n, φd = (l + ½)·180°/n.
pub fn bin_center(spec: &RusinkiewiczSpec, bin: Bin) -> (f64, f64, f64) {
    let u = (bin.0 as f64 + 0.5) / spec.theta_h_bins as f64;
    (
        90.0 * u * u,
        (bin.1 as f64 + 0.5) * 90.0 / spec.theta_d_bins as f64,
        (bin.2 as f64 + 0.5) * 180.0 / spec.phi_d_bins as f64,
    )
}

/// The bin of a pose: θh bin ⌊√(θh/90°)·n⌋, θd bin ⌊θd/90°·n⌋, φd bin ⌊φd/180°·n⌋ with φd
/// folded into [0°, 180°) by reciprocity, each clamped to its range (MERL's binning when the
/// counts are 90/90/180). `None` when ωi = −ωo.
pub fn bin_of(spec: &RusinkiewiczSpec, pose: &Pose) -> Option<Bin> {
    let hd = to_half_diff(pose.wi(), pose.wo())?;
    let clamp = |x: f64, n: u32| (x.max(0.0).floor() as u32).min(n - 1);
    let th = hd.theta_h.to_degrees();
    let td = hd.theta_d.to_degrees();
    let pd = hd.phi_d.to_degrees().rem_euclid(180.0);
    Some((
        clamp((th / 90.0).max(0.0).sqrt() * spec.theta_h_bins as f64, spec.theta_h_bins),
        clamp(td / 90.0 * spec.theta_d_bins as f64, spec.theta_d_bins),
        clamp(pd / 180.0 * spec.phi_d_bins as f64, spec.phi_d_bins),
    ))
}

/// The pose at a bin's centre, with φh chosen so that φi = 0 (θh, θd, φd are unchanged by a
/// rotation about the normal).
pub fn bin_pose(spec: &RusinkiewiczSpec, bin: Bin) -> Pose {
    let p = bin_pose_at(spec, bin, 0.0);
    Pose::new(p.theta_i_deg, 0.0, p.theta_o_deg, wrap360(p.phi_o_deg - p.phi_i_deg))
}

/// The pose at a bin's centre with the half vector at azimuth `phi_h_deg` (an anisotropic
/// plan's φh bin centre): the directions as they are, not rotated.
pub fn bin_pose_at(spec: &RusinkiewiczSpec, bin: Bin, phi_h_deg: f64) -> Pose {
    let (th, td, pd) = bin_center(spec, bin);
    let (wi, wo) = from_half_diff(HalfDiff {
        theta_h: th.to_radians(),
        phi_h: phi_h_deg.to_radians(),
        theta_d: td.to_radians(),
        phi_d: pd.to_radians(),
    });
    let p = Pose::from_dirs(wi, wo);
    Pose::new(p.theta_i_deg, wrap360(p.phi_i_deg), p.theta_o_deg, wrap360(p.phi_o_deg))
}

/// Every bin's pose in strategy order (θh outer, θd, φd, then φh when anisotropic), with its
/// (θh, θd, φd) bin.
pub fn poses(spec: &RusinkiewiczSpec) -> Result<Vec<(Bin, Pose)>, PlanError> {
    check(spec)?;
    let nh = spec.phi_h_bins.unwrap_or(1);
    let count = spec.theta_h_bins as usize
        * spec.theta_d_bins as usize
        * spec.phi_d_bins as usize
        * nh as usize;
    let mut out = Vec::with_capacity(count);
    for h in 0..spec.theta_h_bins {
        for d in 0..spec.theta_d_bins {
            for p in 0..spec.phi_d_bins {
                let bin = (h, d, p);
                if spec.phi_h_bins.is_none() {
                    out.push((bin, bin_pose(spec, bin)));
                    continue;
                }
                out.extend((0..nh).map(|k| (bin, bin_pose_at(spec, bin, phi_h_center(spec, k)))));
            }
        }
    }
    Ok(out)
}
