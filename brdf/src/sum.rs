//! The sum of lobes (`model = "sum"`): f = Σ_j f_j over a list of materials, e.g. two
//! Cook–Torrance lobes of different roughness — a truth outside the one-lobe family the fitter
//! fits (real materials are never exactly one lobe). Owns the type and its evaluation, one and
//! batched; parsing, validation and per-term values are `material`'s.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::material::Material;
use crate::models::Brdf;

/// f(ωi, ωo) = Σ_j f_j(ωi, ωo) over `lobes`, per channel, 1/sr. Each lobe keeps the
/// stability contract (DESIGN.md §3), so the sum does: finite, ≥ 0, 0 below the horizon,
/// reciprocal.
///
/// As a file (TOML; JSON: `{"model": "sum", "lobes": [{…}, {…}]}`):
///
/// ```toml
/// model = "sum"
/// [[lobes]]
/// model = "cook-torrance"
/// kd = [0.30, 0.15, 0.08]
/// ks = [0.25, 0.25, 0.25]
/// roughness = 0.08
/// ior = 1.5
/// [[lobes]]
/// model = "cook-torrance"
/// kd = [0, 0, 0]
/// ks = [0.5, 0.5, 0.5]
/// roughness = 0.35
/// ior = 1.5
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sum {
    /// The lobes, at least one; each is validated as a material of its own (errors name
    /// `lobes[i].field`).
    pub lobes: Vec<Material>,
}

impl Brdf for Sum {
    #[inline]
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let mut f = [0.0; 3];
        for lobe in &self.lobes {
            let v = lobe.eval(wi, wo);
            for c in 0..3 {
                f[c] += v[c];
            }
        }
        f
    }

    /// Each lobe's own batch (the Cook–Torrance kernel for those lobes), summed.
    fn eval_batch(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        let n = wi.len().min(wo.len()).min(out.len());
        out[..n].fill([0.0; 3]);
        let mut part = vec![[0.0; 3]; n];
        for lobe in &self.lobes {
            lobe.eval_batch(&wi[..n], &wo[..n], &mut part);
            for (o, p) in out[..n].iter_mut().zip(&part) {
                for c in 0..3 {
                    o[c] += p[c];
                }
            }
        }
    }
}
