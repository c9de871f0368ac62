//! The least-squares problem: which samples take part (`Observations`), the weighted log-type
//! residual, and the `levenberg_marquardt::LeastSquaresProblem` over the unbounded parameters
//! with a central-difference Jacobian. Parameterization is `model`'s; statistics `report`'s.

use glam::DVec3;
use gonio_brdf::Brdf;
use levenberg_marquardt::LeastSquaresProblem;
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn};
use serde::{Deserialize, Serialize};

use super::model::{self, FitModel};
use crate::sample::{flags, Sample};

/// Above this signal-to-noise ratio (f/σ) a channel's residual is the log-type one; at or below
/// it, the plain Gaussian one (see [`residual`]).
pub const LOG_SNR: f64 = 3.0;

/// Samples left out of a fit, by reason.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Excluded {
    /// Flag SATURATED: the value is a lower bound.
    pub saturated: usize,
    /// Flag OCCLUDED: the light was blocked.
    pub occluded: usize,
    /// Flag UNDER_NOISE: the value is an upper bound.
    pub under_noise: usize,
    /// A value or standard error not finite, a standard error ≤ 0, or a direction at or below
    /// the horizon.
    pub invalid: usize,
}

impl Excluded {
    pub fn total(&self) -> usize {
        self.saturated + self.occluded + self.under_noise + self.invalid
    }
}

/// The samples that take part in a fit, as directions and per-channel values.
#[derive(Clone, Debug, Default)]
pub struct Observations {
    pub wi: Vec<DVec3>,
    pub wo: Vec<DVec3>,
    /// Measured f per channel, 1/sr.
    pub f: Vec<[f64; 3]>,
    /// Standard error per channel, 1/sr.
    pub sigma: Vec<[f64; 3]>,
    pub excluded: Excluded,
    /// Samples offered (used + excluded).
    pub offered: usize,
}

impl Observations {
    /// Keeps every sample whose value is usable: not saturated, occluded or under the noise
    /// floor (censored values would bias a least-squares fit), finite, with σ > 0, both
    /// measured directions above the horizon. FEW_FRAMES and POSITION_WARNING samples stay
    /// (their σ and measured angles already say what they are).
    pub fn from_samples(samples: &[Sample]) -> Self {
        let mut o = Observations { offered: samples.len(), ..Default::default() };
        for s in samples {
            if s.flags & flags::SATURATED != 0 {
                o.excluded.saturated += 1;
                continue;
            }
            if s.flags & flags::OCCLUDED != 0 {
                o.excluded.occluded += 1;
                continue;
            }
            if s.flags & flags::UNDER_NOISE != 0 {
                o.excluded.under_noise += 1;
                continue;
            }
            let (wi, wo) = (s.measured.wi(), s.measured.wo());
            let ok = s.measured.is_finite()
                && s.brdf.iter().all(|v| v.is_finite())
                && s.std.iter().all(|v| v.is_finite() && *v > 0.0)
                && wi.z > gonio_brdf::HORIZON_COS
                && wo.z > gonio_brdf::HORIZON_COS;
            if !ok {
                o.excluded.invalid += 1;
                continue;
            }
            o.wi.push(wi);
            o.wo.push(wo);
            o.f.push(s.brdf);
            o.sigma.push(s.std);
        }
        o
    }

    pub fn len(&self) -> usize {
        self.f.len()
    }

    pub fn is_empty(&self) -> bool {
        self.f.is_empty()
    }

    /// True when every sample lies in one plane of incidence (φo − φi ≡ 0 or 180° within
    /// 0.5°) — still enough for an isotropic model (see `fit`'s docs).
    pub fn in_plane_only(&self) -> bool {
        self.wi.iter().zip(&self.wo).all(|(&a, &b)| {
            let (_, _, pd) = gonio_brdf::coords::to_isotropic(a, b);
            let d = pd.to_degrees();
            a.z > 0.99999 || b.z > 0.99999 || d < 0.5 || d > 179.5
        })
    }
}

/// The weighted residual of one channel: model value `fm`, measurement `f` with standard
/// error `sigma`.
///
/// - f > LOG_SNR·σ: r = (y/σ)·ln((fm + σ)/y), y = f + σ — a log (relative) metric, scaled so
///   that for fm near f it equals (fm − f)/σ (a χ² residual: reduced χ² ≈ 1 for a right model
///   and right σ). It stays finite for fm → 0 and grows only logarithmically for fm ≫ f, so
///   a bad start or an outlier cannot dominate the fit. The σ offset keeps the log finite.
/// - f ≤ LOG_SNR·σ (dark regions, noise-level or negative values, which a log cannot take):
///   r = (fm − f)/σ, the Gaussian residual — unbiased for values near zero, no clamping of
///   negative measurements.
#[inline]
pub fn residual(fm: f64, f: f64, sigma: f64) -> f64 {
    if f > LOG_SNR * sigma {
        let y = f + sigma;
        (y / sigma) * ((fm + sigma) / y).ln()
    } else {
        (fm - f) / sigma
    }
}

/// The residual vector (3 per sample, channel-major within a sample) of parameters `u`.
pub fn residuals(obs: &Observations, model: FitModel, u: &[f64]) -> DVector<f64> {
    let material = model::material(model, u);
    let mut values = vec![[0.0; 3]; obs.len()];
    material.eval_batch(&obs.wi, &obs.wo, &mut values);
    DVector::from_iterator(
        3 * obs.len(),
        values
            .iter()
            .zip(obs.f.iter().zip(&obs.sigma))
            .flat_map(|(fm, (f, s))| [0, 1, 2].map(|c| residual(fm[c], f[c], s[c]))),
    )
}

/// Central-difference Jacobian of [`residuals`] with respect to u (step 1e-6·(1 + |u_j|)).
pub fn jacobian(obs: &Observations, model: FitModel, u: &[f64]) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(3 * obs.len(), u.len());
    let mut x = u.to_vec();
    for k in 0..u.len() {
        let h = 1e-6 * (1.0 + u[k].abs());
        x[k] = u[k] + h;
        let plus = residuals(obs, model, &x);
        x[k] = u[k] - h;
        let minus = residuals(obs, model, &x);
        x[k] = u[k];
        j.set_column(k, &((plus - minus) / (2.0 * h)));
    }
    j
}

/// One model fitted from one start, as `LevenbergMarquardt::minimize` needs it.
pub struct Problem<'a> {
    pub obs: &'a Observations,
    pub model: FitModel,
    pub u: DVector<f64>,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.u.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.u.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = residuals(self.obs, self.model, self.u.as_slice());
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let j = jacobian(self.obs, self.model, self.u.as_slice());
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}
