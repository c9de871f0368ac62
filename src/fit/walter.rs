//! The fit model `cook-torrance-walter-fd` (`FitModel::CookTorranceWalterFd`): the Walter-
//! normalized Cook–Torrance with the lecture's Fresnel-weighted diffuse term — kd per channel,
//! one grey ks, m, n — its model values and analytic Jacobian. The parameterization and starts
//! are the one-lobe models' (`model`, `solve`); `problem` only dispatches here.
//!
//! The model, as `gonio_brdf::CookTorrance` with `diffuse = "fresnel-weighted"` evaluates it
//! (the same code: the diffuse factor is that material's own evaluation):
//!
//!   f_c = kd_c · (1 − F(c; n))/π + ks · S(m, n),   c = ωo·h,
//!
//! S the Walter lobe F·(D/π)·G/(4 (n·ωi)(n·ωo)) (1/sr). The diffuse term falls with F towards
//! grazing θd (at n 1.5 by 35 % at θd = 80°), which a Lambert diffuse cannot follow: fitted
//! with one, kd and n take it up and land tens of σ off. Through the patch forward model each
//! term is the weighted sum over the pose's nodes.

use std::f64::consts::FRAC_1_PI;

use gonio_brdf::{Brdf, CookTorrance, Diffuse, FresnelKind, HalfVector, Material, Normalization};
use nalgebra::DMatrix;

use super::model::{self, FitModel};
use super::problem::{lobe_jet, residual_slope, values_of_lobe, Observations};

const MODEL: FitModel = FitModel::CookTorranceWalterFd;

/// The material of physical parameters `p` (kd ×3, ks, m, n).
fn of_physical(p: &[f64], kd: [f64; 3], ks: f64) -> CookTorrance {
    CookTorrance {
        kd,
        ks: [ks; 3],
        roughness: p[4],
        ior: p[5],
        normalization: Normalization::Walter,
        diffuse: Diffuse::FresnelWeighted,
        fresnel: FresnelKind::Exact,
    }
}

/// The material of a parameter vector u.
pub fn material(u: &[f64]) -> Material {
    let (p, _) = model::physical(MODEL, u);
    of_physical(&p, [p[0], p[1], p[2]], p[3]).into()
}

/// The diffuse factor (1 − F)/π per unit kd at every observation (1/sr): the material's own
/// evaluation with kd = 1, ks = 0, through the patch nodes when the observations carry them.
fn diffuse(obs: &Observations, p: &[f64]) -> Vec<f64> {
    values_of_lobe(obs, &of_physical(p, [1.0; 3], 0.0))
}

/// ∂/∂n of the diffuse factor, −(∂F/∂n)/π (`gonio_brdf::fresnel_dn`), per pair; 0 at or below
/// the horizon.
struct DiffuseDn {
    ior: f64,
}

impl Brdf for DiffuseDn {
    fn eval(&self, wi: glam::DVec3, wo: glam::DVec3) -> [f64; 3] {
        HalfVector::new(wi, wo)
            .map_or([0.0; 3], |hv| [-gonio_brdf::fresnel_dn(hv.c, self.ior) * FRAC_1_PI; 3])
    }
}

fn values_of(obs: &Observations, p: &[f64], d: &[f64], s: &[f64]) -> Vec<[f64; 3]> {
    (0..obs.len()).map(|i| [0, 1, 2].map(|c| p[c] * d[i] + p[3] * s[i])).collect()
}

/// Model values per observation and channel at physical parameters `p`.
pub fn values(obs: &Observations, p: &[f64]) -> Vec<[f64; 3]> {
    let s = values_of_lobe(obs, &model::lobe(MODEL, p[4], p[5]));
    values_of(obs, p, &diffuse(obs, p), &s)
}

/// Jacobian of the residuals in u, analytic: f is linear in kd (factor (1 − F)/π) and ks (S);
/// ∂f/∂m = ks ∂S/∂m; ∂f/∂n = ks ∂S/∂n − kd_c (∂F/∂n)/π; through the residual's slope and the
/// transforms.
pub fn jacobian(obs: &Observations, u: &[f64]) -> DMatrix<f64> {
    let (p, slope) = model::physical(MODEL, u);
    let [s, ds_dm, ds_dn] = lobe_jet(obs, MODEL, p[4], p[5]);
    let d = diffuse(obs, &p);
    let dd_dn = values_of_lobe(obs, &DiffuseDn { ior: p[5] });
    let values = values_of(obs, &p, &d, &s);
    let mut j = DMatrix::zeros(3 * obs.len(), 6);
    for (i, fm) in values.iter().enumerate() {
        for c in 0..3 {
            let row = 3 * i + c;
            let g = residual_slope(fm[c], obs.f[i][c], obs.sigma[i][c]);
            j[(row, c)] = g * d[i] * slope[c];
            j[(row, 3)] = g * s[i] * slope[3];
            j[(row, 4)] = g * p[3] * ds_dm[i] * slope[4];
            j[(row, 5)] = g * (p[3] * ds_dn[i] + p[c] * dd_dn[i]) * slope[5];
        }
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::synthetic::{noisy_samples, rig_poses};

    /// The model's values are the material's own (`gonio_brdf` evaluation) at the
    /// observations' angles.
    #[test]
    fn model_values_are_the_materials_evaluation() {
        let truth = Material::preset("red-plastic").unwrap();
        let obs =
            Observations::from_samples(&noisy_samples(&truth, &rig_poses(120, 2), 0.02, 1e-3, 5));
        let u = model::unbounded(MODEL, [0.3, 0.2, 0.1], 0.7, 0.12, 1.7);
        let (p, _) = model::physical(MODEL, &u);
        let m = material(&u);
        for (v, (wi, wo)) in values(&obs, &p).iter().zip(obs.wi.iter().zip(&obs.wo)) {
            let want = m.eval(*wi, *wo);
            for c in 0..3 {
                assert!((v[c] - want[c]).abs() <= 1e-12 * want[c].abs().max(1e-12), "{v:?}");
            }
        }
        let Material::CookTorrance(ct) = m else { panic!("{m:?}") };
        assert_eq!(
            (ct.normalization, ct.diffuse),
            (Normalization::Walter, Diffuse::FresnelWeighted)
        );
    }
}
