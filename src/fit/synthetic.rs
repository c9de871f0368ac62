//! Synthetic samples of a known material with Gaussian noise of known σ, at rig-like angles —
//! the independent truth for the fitter's tests and benchmarks: point values, or what a rig of
//! a given patch geometry measures (the patch forward model, evaluated well below the noise).
//! Not the rig simulator (that renders camera frames, `gonio_sim`); no flags, no exposure.

use gonio_brdf::{Brdf, Material, PatchGeometry};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::pose::Pose;
use crate::sample::Sample;

/// Rig-like poses: the light at θi ∈ [0°, 80°] in the plane φi = 0, the camera at
/// θo ∈ [0°, 80°] — half spread over every azimuth, half within ±25° of azimuth and ±20° of
/// polar angle around the mirror direction (where a plan concentrates on a glossy sample) —
/// never closer than 5° to the light (the camera would block it).
pub fn rig_poses(n: usize, seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut poses = Vec::with_capacity(n);
    while poses.len() < n {
        let ti = rng.random_range(0.0..=80.0);
        let (to, po): (f64, f64) = if poses.len() % 2 == 0 {
            (rng.random_range(0.0..=80.0), rng.random_range(0.0..360.0))
        } else {
            let to = (ti + rng.random_range(-20.0..=20.0f64)).clamp(0.0, 80.0);
            (to, 180.0 + rng.random_range(-25.0..=25.0))
        };
        let pose = Pose::new(ti, 0.0, to, po.rem_euclid(360.0));
        if pose.wi().dot(pose.wo()) < 5f64.to_radians().cos() {
            poses.push(pose);
        }
    }
    poses
}

/// One sample per pose: f of `material` plus Gaussian noise with σ = rel·f + floor per
/// channel (1/sr), `std` = that σ, nominal = measured angles, no flags.
pub fn noisy_samples(
    material: &Material,
    poses: &[Pose],
    rel: f64,
    floor: f64,
    seed: u64,
) -> Vec<Sample> {
    samples_of(poses, |p| material.eval(p.wi(), p.wo()), rel, floor, seed)
}

/// As [`noisy_samples`], but each value is what a rig of `geometry` measures: the patch
/// forward model M[f] of `material` at the pose, evaluated at the order whose error is below
/// 1 % of σ (`PatchGeometry::choose`), with σ = rel·M + floor.
pub fn patch_samples(
    material: &Material,
    poses: &[Pose],
    geometry: &PatchGeometry,
    rel: f64,
    floor: f64,
    seed: u64,
) -> Vec<Sample> {
    let truth = |p: &Pose| {
        let (wi, wo) = (p.wi(), p.wo());
        let tol = material.eval(wi, wo).map(|f| 0.01 * (rel * f + floor));
        geometry.choose(material, wi, wo, tol).value
    };
    samples_of(poses, truth, rel, floor, seed)
}

fn samples_of(
    poses: &[Pose],
    truth: impl Fn(&Pose) -> [f64; 3],
    rel: f64,
    floor: f64,
    seed: u64,
) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gauss = move || {
        // Box–Muller; 1 − u keeps the logarithm's argument in (0, 1].
        let (u, v): (f64, f64) = (rng.random(), rng.random());
        (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let f = truth(p);
            let std = f.map(|v| rel * v + floor);
            let brdf = [0, 1, 2].map(|c| f[c] + std[c] * gauss());
            Sample {
                plan_index: i as u32,
                nominal: *p,
                measured: *p,
                brdf,
                std,
                flags: 0,
                rig_time_s: i as f64,
                budget: Default::default(),
            }
        })
        .collect()
}
