//! The anisotropic fit model `cook-torrance-aniso` (`FitModel::CookTorranceAniso`): the
//! lecture's classic Cook–Torrance with the anisotropic Beckmann D (`gonio_brdf::aniso`) — kd per
//! channel, one grey ks, (m_x, m_y), the tangent τ and n — its parameterization, residuals and
//! Jacobian, starts from the isotropic optimum, and the canonical form of the result
//! (m_x ≤ m_y, τ in (−90°, 90°]). The optimizer, statistics and model choice are `solve`'s and
//! `mod`'s; `model`/`problem` only dispatch here.
//!
//! The observations' directions are in the sample frame (each sample's measured pose, stage
//! angle included: `kinematics::Kinematics::pose_of_angles`), so τ is the tangent's azimuth on
//! the sample, whatever the stage did.

use std::f64::consts::{FRAC_1_PI, FRAC_PI_2, PI};

use gonio_brdf::{AnisoCookTorrance, Brdf, Diffuse, FresnelKind, Material, Normalization};
use nalgebra::{DMatrix, DVector};

use super::model::{self, FitModel, Kind};
use super::problem::{residual_slope, Observations};
use super::solve::Start;

/// kd (3), ks, m_x, m_y, τ, n.
pub const N_PARAMS: usize = 8;

/// Names in the order of the parameter vector.
pub const PARAM_NAMES: [&str; N_PARAMS] =
    ["kd_r", "kd_g", "kd_b", "ks", "roughness_x", "roughness_y", "tangent_deg", "ior"];

/// Index of n in the parameter vector.
pub const IOR_INDEX: usize = 7;

/// Index of τ in the parameter vector (u in radians, the physical value in degrees).
const TANGENT_INDEX: usize = 6;

/// The kind of parameter `i`.
pub fn kind(i: usize) -> Kind {
    match i {
        0..=2 => Kind::Kd,
        3 => Kind::Ks,
        4 | 5 => Kind::Roughness,
        TANGENT_INDEX => Kind::Tangent,
        _ => Kind::IorWide,
    }
}

/// u of physical values: kd, ks, [m_x, m_y], τ in degrees, n (the transforms of `model`;
/// n in (1, 10): `Kind::IorWide`).
pub fn unbounded(kd: [f64; 3], ks: f64, m: [f64; 2], tangent_deg: f64, n: f64) -> Vec<f64> {
    let mut u = model::unbounded_lobes(kd, &[(ks, m[0]), (0.0, m[1])], 1.5);
    // unbounded_lobes lays out kd, (ks, m_x), (ks_2, m_y), n: drop ks_2, put τ before n.
    u.remove(5);
    u.insert(TANGENT_INDEX, tangent_deg.to_radians());
    let s = ((n - model::IOR_MIN) / (model::IOR_WIDE_MAX - model::IOR_MIN)).clamp(1e-6, 1.0 - 1e-6);
    u[IOR_INDEX] = (s / (1.0 - s)).ln();
    u
}

/// The material of a parameter vector.
pub fn material(u: &[f64]) -> Material {
    let (p, _) = model::physical(FitModel::CookTorranceAniso, u);
    AnisoCookTorrance { kd: [p[0], p[1], p[2]], ks: [p[3]; 3], ..lobe(&p) }.into()
}

/// The specular lobe alone (kd = 0, ks = 1) at physical parameters `p`.
fn lobe(p: &[f64]) -> AnisoCookTorrance {
    AnisoCookTorrance {
        kd: [0.0; 3],
        ks: [1.0; 3],
        roughness: [p[4], p[5]],
        tangent_deg: p[TANGENT_INDEX],
        ior: p[IOR_INDEX],
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
}

/// The canonical form of an optimum: the model is the same under (m_x, m_y, τ) →
/// (m_y, m_x, τ + 90°) and τ → τ + 180°, so the result is reported with m_x ≤ m_y (m_x along
/// the tangent is the narrow direction) and τ in (−90°, 90°].
pub fn canonical(u: &mut [f64]) {
    if u[4] > u[5] {
        u.swap(4, 5);
        u[TANGENT_INDEX] += FRAC_PI_2;
    }
    let t = (u[TANGENT_INDEX] + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
    u[TANGENT_INDEX] = if t <= -FRAC_PI_2 { t + PI } else { t };
}

/// The lobe S (1/sr, F included, ks = 1) at every observation, through the patch model's
/// nodes when the observations carry them.
fn lobe_values(obs: &Observations, p: &[f64]) -> Vec<f64> {
    super::problem::values_of_lobe(obs, &lobe(p))
}

/// Model values f_c = kd_c/π·γ + ks·S per observation and channel at physical `p`.
pub fn model_values(obs: &Observations, p: &[f64]) -> Vec<[f64; 3]> {
    values_of(obs, p, &lobe_values(obs, p))
}

fn values_of(obs: &Observations, p: &[f64], s: &[f64]) -> Vec<[f64; 3]> {
    (0..obs.len())
        .map(|i| {
            let g = obs.gamma(i) * FRAC_1_PI;
            [0, 1, 2].map(|c| p[c] * g + p[3] * s[i])
        })
        .collect()
}

/// The residual vector (3 per observation) of `u`.
pub fn residuals(obs: &Observations, u: &[f64]) -> DVector<f64> {
    let (p, _) = model::physical(FitModel::CookTorranceAniso, u);
    super::problem::residual_vector(obs, &model_values(obs, &p))
}

/// Jacobian of [`residuals`] in u: analytic in kd and ks; the lobe's derivatives in m_x, m_y,
/// τ and n by central differences (relative step 1e-6; 1e-6 rad for τ).
pub fn jacobian(obs: &Observations, u: &[f64]) -> DMatrix<f64> {
    let (p, slope) = model::physical(FitModel::CookTorranceAniso, u);
    let s = lobe_values(obs, &p);
    let values = values_of(obs, &p, &s);
    let shaped = [4, 5, TANGENT_INDEX, IOR_INDEX];
    let ds: Vec<Vec<f64>> = shaped
        .iter()
        .map(|&k| {
            // In physical units: degrees for τ (its u is radians, slope 180/π).
            let h = if k == TANGENT_INDEX { 1e-6f64.to_degrees() } else { 1e-6 * p[k] };
            let (mut a, mut b) = (p.clone(), p.clone());
            a[k] += h;
            b[k] -= h;
            let (va, vb) = (lobe_values(obs, &a), lobe_values(obs, &b));
            va.iter().zip(&vb).map(|(x, y)| (x - y) / (2.0 * h)).collect()
        })
        .collect();
    let mut j = DMatrix::zeros(3 * obs.len(), N_PARAMS);
    for (i, fm) in values.iter().enumerate() {
        let gamma = obs.gamma(i) * FRAC_1_PI;
        for c in 0..3 {
            let row = 3 * i + c;
            let g = residual_slope(fm[c], obs.f[i][c], obs.sigma[i][c]);
            j[(row, c)] = g * gamma * slope[c];
            j[(row, 3)] = g * s[i] * slope[3];
            for (d, &k) in ds.iter().zip(&shaped) {
                j[(row, k)] = g * p[3] * d[i] * slope[k];
            }
        }
    }
    j
}

/// Ratios m_y/m_x of the starts (the geometric mean kept, so the peak 1/(m_x m_y) stays).
const START_RATIOS: [f64; 2] = [3.0, 8.0];
/// Tangents of the starts, degrees: every 45° (with m_x ≤ m_y that covers all orientations).
const START_TANGENTS: [f64; 4] = [0.0, 45.0, 90.0, 135.0];
/// Geometric means √(m_x m_y) of the starts besides the isotropic optimum's m.
const START_MEANS: [f64; 2] = [0.06, 0.25];

/// Starting points: each ratio of [`START_RATIOS`] at each tangent of [`START_TANGENTS`],
/// around the isotropic optimum `one` (physical kd, ks, m, n of cook-torrance, when `auto`
/// has it) and around each of [`START_MEANS`] (kd from the data's low quantile, ks matched to
/// the brightest sample, n = 1.5 — the isotropic optimum of a metal may not exist). The start's
/// (roughness, ior) reported is (m_x, n).
pub fn starts(obs: &Observations, one: Option<&[f64]>) -> Vec<Start> {
    let kd = super::solve::kd_start(obs, 0.25);
    let diffuse: f64 = kd.iter().sum::<f64>() / (3.0 * PI);
    let (peak, excess) = obs
        .f
        .iter()
        .enumerate()
        .map(|(i, f)| (i, f.iter().sum::<f64>() / 3.0 - diffuse))
        .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
    let mut centres: Vec<([f64; 3], Option<f64>, f64, f64)> =
        START_MEANS.iter().map(|&m| (kd, None, m, 1.5)).collect();
    if let Some(p) = one {
        centres.insert(0, ([p[0], p[1], p[2]], Some(p[3]), p[4], p[5]));
    }
    let mut out = Vec::new();
    for (kd, ks, m, n) in centres {
        for r in START_RATIOS {
            let mx = (m / r.sqrt()).clamp(2.0 * model::M_MIN, 0.5);
            let my = (m * r.sqrt()).clamp(2.0 * model::M_MIN, 0.95);
            for t in START_TANGENTS {
                let ks = ks.unwrap_or_else(|| {
                    let l = lobe(&[0.0, 0.0, 0.0, 1.0, mx, my, t, n]);
                    let unit = l.eval(obs.wi[peak], obs.wo[peak])[0];
                    if excess > 0.0 && unit > 0.0 {
                        (excess / unit).clamp(1e-3, 50.0)
                    } else {
                        1e-2
                    }
                });
                out.push((Some((mx, n)), unbounded(kd, ks, [mx, my], t, n)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::synthetic::{noisy_samples, rig_poses};

    /// The Jacobian against central differences of the residuals.
    #[test]
    fn jacobian_matches_finite_differences() {
        let truth = Material::preset("satin-plastic").unwrap();
        let obs =
            Observations::from_samples(&noisy_samples(&truth, &rig_poses(150, 1), 0.02, 1e-3, 2));
        let u = unbounded([0.3, 0.2, 0.1], 0.4, [0.12, 0.25], 20.0, 1.6);
        let j = jacobian(&obs, &u);
        for k in 0..u.len() {
            let h = 1e-6 * (1.0 + u[k].abs());
            let (mut a, mut b) = (u.clone(), u.clone());
            a[k] += h;
            b[k] -= h;
            let col = (residuals(&obs, &a) - residuals(&obs, &b)) / (2.0 * h);
            let scale = col.amax().max(1e-12);
            let err = (j.column(k) - &col).amax();
            assert!(err <= 1e-5 * scale, "column {k}: error {err:e} of {scale:e}");
        }
    }

    #[test]
    fn parameters_round_trip_and_the_canonical_form_is_the_same_model() {
        let u = unbounded([0.3, 0.2, 0.1], 0.4, [0.3, 0.1], 120.0, 1.6);
        let (p, _) = model::physical(FitModel::CookTorranceAniso, &u);
        let want = [0.3, 0.2, 0.1, 0.4, 0.3, 0.1, 120.0, 1.6];
        for (a, b) in p.iter().zip(want) {
            assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{p:?}");
        }
        let mut c = u.clone();
        canonical(&mut c);
        let (q, _) = model::physical(FitModel::CookTorranceAniso, &c);
        assert!((q[4] - 0.1).abs() < 1e-9 && (q[5] - 0.3).abs() < 1e-9, "{q:?}");
        assert!((q[TANGENT_INDEX] - 30.0).abs() < 1e-9, "120° + 90° ≡ 30° (mod 180°): {q:?}");
        let (a, b) = (material(&u), material(&c));
        let (wi, wo) = (
            glam::DVec3::new(0.3, 0.2, 0.93).normalize(),
            glam::DVec3::new(-0.4, 0.1, 0.9).normalize(),
        );
        let (x, y) = (a.eval(wi, wo), b.eval(wi, wo));
        for ch in 0..3 {
            assert!((x[ch] - y[ch]).abs() <= 1e-9 * x[ch], "{x:?} vs {y:?}");
        }
    }
}
