//! The least-squares problem: which samples take part (`Observations`, each σ from
//! [`sample_sigma`]), the model's predicted value (the point value, or the patch forward
//! model's nodes when the geometry is known: `fit::patch`), the weighted log-type residual,
//! and the `levenberg_marquardt::LeastSquaresProblem` over the unbounded parameters with an
//! analytic Jacobian. Parameterization is `model`'s; statistics `report`'s.

use glam::DVec3;
use gonio_brdf::Brdf;
use levenberg_marquardt::LeastSquaresProblem;
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn};
use serde::{Deserialize, Serialize};

use super::angles::{AngleTerms, Offsets};
use super::model::{self, FitModel};
use super::patch::PatchNodes;
use crate::sample::{flags, Sample};

/// The standard error a sample is weighted by, per channel, 1/sr: its independent noise
/// (`Sample::std`). The one place the fit takes σ from.
pub fn sample_sigma(s: &Sample) -> [f64; 3] {
    s.std
}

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
    /// Flag UNDER_NOISE: an estimate near zero with its σ, a value (`Sample::has_value`) the
    /// fit leaves out all the same (see `Observations::from_samples`).
    pub under_noise: usize,
    /// No value at all (`sample::flags::NO_VALUE`, or its form in older files: the
    /// calibration refused it); counted under `under_noise` in fits made before it was kept.
    #[serde(default)]
    pub no_value: usize,
    /// A value or standard error not finite, a standard error ≤ 0, or a direction at or below
    /// the horizon.
    pub invalid: usize,
}

impl Excluded {
    pub fn total(&self) -> usize {
        self.saturated + self.occluded + self.under_noise + self.no_value + self.invalid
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
    /// Plan index of each observation (for the report's lists).
    pub plan_index: Vec<u32>,
    /// The patch forward model's nodes per observation; `None`: point values.
    pub patch: Option<PatchNodes>,
    /// The sample each observation was drawn from (index into `from_samples`' input).
    pub source: Vec<usize>,
    /// The axes' errors to carry through the model (`fit::angles`); `None`: the samples' own
    /// σ is all there is.
    pub angles: Option<AngleTerms>,
}

impl Observations {
    /// Keeps every sample with a detected value (`Sample::is_detection`): a value
    /// (`Sample::has_value`: not saturated — a lower bound would bias a least-squares fit —,
    /// occluded or without one) and, deliberately stricter than the tables, not under the
    /// noise floor (kept as before the rule was one: the Gaussian residual below [`LOG_SNR`]
    /// could take them at their σ, a change to every fit of a run with dark samples, not
    /// made here); finite, with
    /// σ > 0, both measured directions above the horizon. FEW_FRAMES and POSITION_WARNING
    /// samples stay (their σ and measured angles already say what they are).
    pub fn from_samples(samples: &[Sample]) -> Self {
        let mut o = Observations { offered: samples.len(), ..Default::default() };
        for (k, s) in samples.iter().enumerate() {
            if !s.is_detection() {
                let e = &mut o.excluded;
                let count = if s.flags & flags::SATURATED != 0 {
                    &mut e.saturated
                } else if s.flags & flags::OCCLUDED != 0 {
                    &mut e.occluded
                } else if !s.has_value() {
                    &mut e.no_value
                } else {
                    &mut e.under_noise
                };
                *count += 1;
                continue;
            }
            let (wi, wo) = (s.measured.wi(), s.measured.wo());
            let sigma = sample_sigma(s);
            let ok = s.measured.is_finite()
                && s.brdf.iter().all(|v| v.is_finite())
                && sigma.iter().all(|v| v.is_finite() && *v > 0.0)
                && wi.z > gonio_brdf::HORIZON_COS
                && wo.z > gonio_brdf::HORIZON_COS;
            if !ok {
                o.excluded.invalid += 1;
                continue;
            }
            o.wi.push(wi);
            o.wo.push(wo);
            o.f.push(s.brdf);
            o.sigma.push(sigma);
            o.plan_index.push(s.plan_index);
            o.source.push(k);
        }
        o
    }

    /// The geometric factor M[1] of observation `i` (1 for point values): what the diffuse
    /// term kd/π is multiplied by.
    #[inline]
    pub fn gamma(&self, i: usize) -> f64 {
        self.patch.as_ref().map_or(1.0, |p| p.gamma[i])
    }

    pub fn len(&self) -> usize {
        self.f.len()
    }

    pub fn is_empty(&self) -> bool {
        self.f.is_empty()
    }

    /// Number of distinct geometries (θi, θo, φd to 0.1°) among the samples.
    pub fn distinct_geometries(&self) -> usize {
        let mut keys: Vec<[i64; 3]> = self
            .wi
            .iter()
            .zip(&self.wo)
            .map(|(&a, &b)| {
                let (ti, to, pd) = gonio_brdf::coords::to_isotropic(a, b);
                [ti, to, pd].map(|x| (x.to_degrees() * 10.0).round() as i64)
            })
            .collect();
        keys.sort_unstable();
        keys.dedup();
        keys.len()
    }

    /// True when every sample lies in one plane of incidence (φo − φi ≡ 0 or 180° within
    /// 0.5°) — still enough for an isotropic model (see `fit`'s docs).
    pub fn in_plane_only(&self) -> bool {
        self.wi.iter().zip(&self.wo).all(|(&a, &b)| {
            let (_, _, pd) = gonio_brdf::coords::to_isotropic(a, b);
            let d = pd.to_degrees();
            a.z > 0.99999 || b.z > 0.99999 || !(0.5..=179.5).contains(&d)
        })
    }
}

/// The weighted residual of one channel: model value `fm`, measurement `f` with standard
/// error `sigma`.
///
/// - f > LOG_SNR·σ: r = ln((fm + σ)/(f + σ)) · √((fm + σ)(f + σ)) / σ — a log (relative)
///   metric scaled by the geometric mean of model and data, so that near the optimum it equals
///   (fm − f)/σ (a χ² residual: reduced χ² ≈ 1 for a right model and right σ). Scaling by the
///   data alone, (f + σ)/σ, would bias every estimate upwards by ≈ 1.5·(σ/f)² per sample (the
///   noise then also sets the weights); the geometric mean cancels that second-order term, and
///   the remaining bias is O((σ/f)⁴). Far from the optimum r grows only like √fm·ln fm and
///   stays finite for fm → 0, so a bad start or an outlier cannot dominate. The σ offset keeps
///   the logarithm finite.
/// - f ≤ LOG_SNR·σ (dark regions, noise-level or negative values, which a log cannot take):
///   r = (fm − f)/σ, the Gaussian residual — unbiased near zero, no clamping of negative
///   measurements.
#[inline]
pub fn residual(fm: f64, f: f64, sigma: f64) -> f64 {
    if f > LOG_SNR * sigma {
        let (a, y) = (model_offset(fm, sigma), f + sigma);
        (a / y).ln() * (a * y).sqrt() / sigma
    } else {
        (fm - f) / sigma
    }
}

/// fm + σ, held at MIN_OFFSET·σ from below. A BRDF is ≥ 0, but the patch model's predicted
/// value may dip below 0 for a trial lobe (the centre estimator's weights are negative at the
/// patch corners); the logarithm then stays finite. No effect for fm ≥ −σ/2.
#[inline]
fn model_offset(fm: f64, sigma: f64) -> f64 {
    (fm + sigma).max(MIN_OFFSET * sigma)
}

const MIN_OFFSET: f64 = 0.5;

/// d r / d fm of [`residual`] (analytic).
#[inline]
pub fn residual_slope(fm: f64, f: f64, sigma: f64) -> f64 {
    if f > LOG_SNR * sigma {
        if fm + sigma < MIN_OFFSET * sigma {
            return 0.0;
        }
        let (a, y) = (fm + sigma, f + sigma);
        (y / a).sqrt() * (1.0 + 0.5 * (a / y).ln()) / sigma
    } else {
        1.0 / sigma
    }
}

/// d r / d f of [`residual`] (analytic): how the residual moves with the measured value.
#[inline]
pub fn residual_data_slope(fm: f64, f: f64, sigma: f64) -> f64 {
    if f > LOG_SNR * sigma {
        let (a, y) = (model_offset(fm, sigma), f + sigma);
        -(a / y).sqrt() * (1.0 - 0.5 * (a / y).ln()) / sigma
    } else {
        -1.0 / sigma
    }
}

/// The specular lobe S (1/sr, with F; Ks = 1) at every observation, for the microfacet models:
/// the model is f_c = kd_c/π·γ + Σ_j ks_j·S_j (every observation is above the horizon). With
/// the patch model, S is the lobe's measured value Σ_q w_q S(node q).
fn lobe_values(obs: &Observations, model: FitModel, roughness: f64, ior: f64) -> Vec<f64> {
    values_of_lobe(obs, &model::lobe(model, roughness, ior))
}

/// A grey lobe's value (its first channel) at every observation: the point values, or the
/// patch model's Σ_q w_q S(node q) when the observations carry its nodes.
pub(super) fn values_of_lobe(obs: &Observations, lobe: &dyn Brdf) -> Vec<f64> {
    match &obs.patch {
        None => {
            let mut v = vec![[0.0; 3]; obs.len()];
            lobe.eval_batch(&obs.wi, &obs.wo, &mut v);
            v.iter().map(|x| x[0]).collect()
        }
        Some(p) => p.apply(lobe),
    }
}

/// Per lobe j: S_j at every observation, and when `derivatives`, dS_j/dm_j and dS_j/dn
/// (analytic: `gonio_brdf::cook_torrance_lobe_jet`; with the patch model the weighted sums of
/// the nodes' derivatives, as the measured value is their weighted sum).
struct Lobes {
    s: Vec<Vec<f64>>,
    ds_dm: Vec<Vec<f64>>,
    ds_dn: Vec<Vec<f64>>,
}

/// S, dS/dm and dS/dn of one lobe at every observation.
pub(super) fn lobe_jet(
    obs: &Observations,
    model: FitModel,
    roughness: f64,
    ior: f64,
) -> [Vec<f64>; 3] {
    let lobe = model::lobe(model, roughness, ior);
    let (wi, wo) = match &obs.patch {
        None => (&obs.wi, &obs.wo),
        Some(p) => (&p.wi, &p.wo),
    };
    let mut jet = vec![[0.0; 3]; wi.len()];
    gonio_brdf::cook_torrance_lobe_jet(&lobe, wi, wo, &mut jet);
    let part = |k: usize| -> Vec<f64> {
        match &obs.patch {
            None => jet.iter().map(|x| x[k]).collect(),
            Some(p) => p
                .offsets
                .windows(2)
                .map(|r| (r[0]..r[1]).map(|q| p.weight[q] * jet[q][k]).sum())
                .collect(),
        }
    };
    [part(0), part(1), part(2)]
}

fn lobes(obs: &Observations, model: FitModel, p: &[f64], derivatives: bool) -> Lobes {
    let n = p.get(model.ior_index()).copied().unwrap_or(1.5);
    let mut out = Lobes { s: Vec::new(), ds_dm: Vec::new(), ds_dn: Vec::new() };
    for j in 0..model.lobes() {
        let m = p[4 + 2 * j];
        if derivatives {
            let [s, dm, dn] = lobe_jet(obs, model, m, n);
            out.s.push(s);
            out.ds_dm.push(dm);
            out.ds_dn.push(dn);
        } else {
            out.s.push(lobe_values(obs, model, m, n));
        }
    }
    out
}

/// Model values from the diffuse level and the lobes.
fn values_of(obs: &Observations, model: FitModel, p: &[f64], l: &Lobes) -> Vec<[f64; 3]> {
    (0..obs.len())
        .map(|i| {
            let g = obs.gamma(i) * std::f64::consts::FRAC_1_PI;
            let spec: f64 = (0..model.lobes()).map(|j| p[3 + 2 * j] * l.s[j][i]).sum();
            [0, 1, 2].map(|c| p[c] * g + spec)
        })
        .collect()
}

/// Model values f per observation and channel for physical parameters `p`.
pub fn model_values(obs: &Observations, model: FitModel, p: &[f64]) -> Vec<[f64; 3]> {
    if model == FitModel::CookTorranceAniso {
        return super::aniso::model_values(obs, p);
    }
    if model.is_conductor() {
        return super::conductor::values(obs, model, p);
    }
    if model == FitModel::CookTorranceWalterFd {
        return super::walter::values(obs, p);
    }
    values_of(obs, model, p, &lobes(obs, model, p, false))
}

/// The residual vector (3 per sample, channel-major within a sample) of parameters `u`.
pub fn residuals(obs: &Observations, model: FitModel, u: &[f64]) -> DVector<f64> {
    if model == FitModel::CookTorranceAniso {
        return super::aniso::residuals(obs, u);
    }
    let (p, _) = model::physical(model, u);
    residual_vector(obs, &model_values(obs, model, &p))
}

/// The residual vector (3 per observation, channel by channel) of the model `values` at `obs`.
pub(super) fn residual_vector(obs: &Observations, values: &[[f64; 3]]) -> DVector<f64> {
    DVector::from_iterator(
        3 * obs.len(),
        values
            .iter()
            .zip(obs.f.iter().zip(&obs.sigma))
            .flat_map(|(fm, (f, s))| [0, 1, 2].map(|c| residual(fm[c], f[c], s[c]))),
    )
}

/// Jacobian of [`residuals`] with respect to u, analytic: in kd and ks (the model is linear in
/// them), in m and n through the lobe's own derivatives (`lobe_jet`), and through the
/// residual and the transforms.
pub fn jacobian(obs: &Observations, model: FitModel, u: &[f64]) -> DMatrix<f64> {
    if model == FitModel::CookTorranceAniso {
        return super::aniso::jacobian(obs, u);
    }
    if model.is_conductor() {
        return super::conductor::jacobian(obs, model, u);
    }
    if model == FitModel::CookTorranceWalterFd {
        return super::walter::jacobian(obs, u);
    }
    let (p, slope) = model::physical(model, u);
    let l = lobes(obs, model, &p, true);
    let values = values_of(obs, model, &p, &l);
    let k = u.len();
    let ni = model.ior_index();
    let mut j = DMatrix::zeros(3 * obs.len(), k);
    for (i, fm) in values.iter().enumerate() {
        let gamma = obs.gamma(i) * std::f64::consts::FRAC_1_PI;
        for c in 0..3 {
            let row = 3 * i + c;
            let g = residual_slope(fm[c], obs.f[i][c], obs.sigma[i][c]);
            j[(row, c)] = g * gamma * slope[c];
            let mut dn = 0.0;
            for lobe in 0..model.lobes() {
                let (ks, m) = (3 + 2 * lobe, 4 + 2 * lobe);
                j[(row, ks)] = g * l.s[lobe][i] * slope[ks];
                j[(row, m)] = g * p[ks] * l.ds_dm[lobe][i] * slope[m];
                dn += p[ks] * l.ds_dn[lobe][i];
            }
            if model.lobes() > 0 {
                j[(row, ni)] = g * dn * slope[ni];
            }
        }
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

/// A model fitted together with the shared angle offsets (`fit::angles`): parameters x = (u, z),
/// z the offsets in units of their prior σ. The data of observation i are read as
/// f_i − Σ_j A_ij z_j (what the rig would have measured at the read angles), and each z_j has
/// the prior residual z_j (a standard normal).
pub struct OffsetProblem<'a> {
    /// The observations with the shifted data (their σ the offsets' `sigma`).
    pub obs: Observations,
    data: Vec<[f64; 3]>,
    offsets: &'a Offsets,
    model: FitModel,
    x: DVector<f64>,
}

impl<'a> OffsetProblem<'a> {
    /// From `obs` (its measured values; σ replaced by `offsets.sigma`) and model parameters
    /// `u`, all offsets 0.
    pub fn new(
        obs: &Observations,
        offsets: &'a Offsets,
        model: FitModel,
        u: &DVector<f64>,
    ) -> Self {
        let mut obs = obs.clone();
        obs.sigma.clone_from(&offsets.sigma);
        let data = obs.f.clone();
        let x = DVector::from_iterator(
            u.len() + offsets.len(),
            u.iter().copied().chain(std::iter::repeat_n(0.0, offsets.len())),
        );
        OffsetProblem { obs, data, offsets, model, x }
    }

    /// [`new`](Self::new) at model parameters `u` and offsets `z`.
    pub fn at(
        obs: &Observations,
        offsets: &'a Offsets,
        model: FitModel,
        u: &DVector<f64>,
        z: &[f64],
    ) -> Self {
        let mut p = Self::new(obs, offsets, model, u);
        p.x.as_mut_slice()[u.len()..].copy_from_slice(z);
        p.apply();
        p
    }

    /// The model parameters u and the offsets z.
    pub fn split(&self) -> (DVector<f64>, Vec<f64>) {
        let k = self.x.len() - self.offsets.len();
        (self.x.rows(0, k).into_owned(), self.x.as_slice()[k..].to_vec())
    }

    fn apply(&mut self) {
        let k = self.x.len() - self.offsets.len();
        let z = &self.x.as_slice()[k..];
        for (i, f) in self.obs.f.iter_mut().enumerate() {
            let s = self.offsets.shift(i, z);
            *f = std::array::from_fn(|c| self.data[i][c] - s[c]);
        }
    }

    /// Jacobian in (u, z) at the current parameters.
    pub fn full_jacobian(&self) -> DMatrix<f64> {
        let (u, z) = self.split();
        let (k, g, n) = (u.len(), z.len(), self.obs.len());
        let ju = jacobian(&self.obs, self.model, u.as_slice());
        let mut j = DMatrix::zeros(3 * n + g, k + g);
        j.view_mut((0, 0), (3 * n, k)).copy_from(&ju);
        let values = if g > 0 {
            model_values(&self.obs, self.model, &model::physical(self.model, u.as_slice()).0)
        } else {
            Vec::new()
        };
        for (i, entries) in self.offsets.entries.iter().enumerate() {
            for (col, a) in entries {
                for c in 0..3 {
                    let d =
                        residual_data_slope(values[i][c], self.obs.f[i][c], self.obs.sigma[i][c]);
                    j[(3 * i + c, k + col)] -= d * a[c];
                }
            }
        }
        for col in 0..g {
            j[(3 * n + col, k + col)] = 1.0;
        }
        j
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for OffsetProblem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
        self.apply();
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let (u, z) = self.split();
        let r = residuals(&self.obs, self.model, u.as_slice());
        let r = DVector::from_iterator(r.len() + z.len(), r.iter().copied().chain(z));
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let j = self.full_jacobian();
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::synthetic::{noisy_samples, rig_poses};

    fn check_jacobian(obs: &Observations, models: &[FitModel]) {
        for &model in models {
            let mut u = model::unbounded(model, [0.4, 0.1, 0.05], 0.3, 0.25, 1.6);
            if model.lobes() == 2 {
                u[6] += 1.0; // two different roughnesses
            }
            if model == FitModel::CookTorranceAniso {
                (u[5], u[6]) = (u[5] + 0.5, 0.3); // m_x ≠ m_y (else τ does nothing), τ ≈ 17°
            }
            if model == FitModel::CookTorranceConductorAniso {
                (u[7], u[8]) = (u[7] + 0.5, 0.3); // as above
            }
            let j = jacobian(obs, model, &u);
            for k in 0..u.len() {
                let h = 1e-6 * (1.0 + u[k].abs());
                let (mut a, mut b) = (u.clone(), u.clone());
                a[k] += h;
                b[k] -= h;
                let col = (residuals(obs, model, &a) - residuals(obs, model, &b)) / (2.0 * h);
                let scale = col.amax().max(1e-12);
                let err = (j.column(k) - &col).amax();
                assert!(err <= 1e-6 * scale, "{model:?} column {k}: error {err:e} of {scale:e}");
            }
        }
    }

    /// The joint Jacobian in (u, z) of a fit with angle offsets against central differences of
    /// its residuals (the offsets' columns through `residual_data_slope`, both branches).
    #[test]
    fn offset_jacobian_matches_finite_differences() {
        let truth = gonio_brdf::Material::preset("red-plastic").unwrap();
        let obs =
            Observations::from_samples(&noisy_samples(&truth, &rig_poses(60, 5), 0.02, 1e-3, 3));
        let n = obs.len();
        // Three offsets: every third observation on each, slopes of either sign and of the
        // size of the values (some residuals on the Gaussian branch: f ≤ 3σ for small values).
        let entries: Vec<Vec<(usize, [f64; 3])>> = (0..n)
            .map(|i| {
                let f = obs.f[i];
                vec![(i % 3, [0.3 * f[0], -0.2 * f[1], 0.5 * f[2]])]
            })
            .collect();
        let sigma: Vec<[f64; 3]> = obs.sigma.iter().map(|s| s.map(|v| 1.5 * v)).collect();
        let offsets = Offsets { sigma, entries, names: vec!["a".into(), "b".into(), "c".into()] };
        for model in [FitModel::CookTorrance, FitModel::CookTorranceConductor] {
            let u = DVector::from_vec(model::unbounded(model, [0.4, 0.1, 0.05], 0.3, 0.25, 1.6));
            let z = [0.7, -1.2, 0.4];
            let p = OffsetProblem::at(&obs, &offsets, model, &u, &z);
            let j = p.full_jacobian();
            let x = p.params();
            for k in 0..x.len() {
                let h = 1e-6 * (1.0 + x[k].abs());
                let (mut a, mut b) = (x.clone(), x.clone());
                a[k] += h;
                b[k] -= h;
                let mut q = OffsetProblem::at(&obs, &offsets, model, &u, &z);
                q.set_params(&a);
                let ra = q.residuals().unwrap();
                q.set_params(&b);
                let rb = q.residuals().unwrap();
                let col = (ra - rb) / (2.0 * h);
                let scale = col.amax().max(1e-12);
                let err = (j.column(k) - &col).amax();
                assert!(err <= 1e-6 * scale, "{model:?} column {k}: error {err:e} of {scale:e}");
            }
        }
    }

    /// The analytic/semi-analytic Jacobian against central differences of the residuals.
    #[test]
    fn jacobian_matches_finite_differences() {
        let truth = gonio_brdf::Material::preset("red-plastic").unwrap();
        let obs =
            Observations::from_samples(&noisy_samples(&truth, &rig_poses(200, 1), 0.02, 1e-3, 2));
        check_jacobian(&obs, &FitModel::ALL);
    }

    /// The same through the patch forward model's nodes (sharp lobe: some poses at Gauss
    /// orders), where the diffuse term carries the geometric factor.
    #[test]
    fn jacobian_matches_finite_differences_through_the_patch_model() {
        let truth = gonio_brdf::Material::preset("glossy-black").unwrap();
        let geometry =
            gonio_brdf::PatchGeometry::new(20.0, 500.0, 400.0, gonio_brdf::PatchWeight::Mean)
                .unwrap();
        let mut obs =
            Observations::from_samples(&noisy_samples(&truth, &rig_poses(150, 3), 3e-3, 2e-4, 4));
        let (nodes, _) = super::super::patch::PatchNodes::chosen(&geometry, &obs, &truth);
        assert!(nodes.orders.iter().any(|o| *o != gonio_brdf::Order::Point), "{nodes:?}");
        assert!(nodes.gamma.iter().any(|g| (g - 1.0).abs() > 1e-6));
        obs.patch = Some(nodes);
        check_jacobian(&obs, &FitModel::ALL);
    }
}
