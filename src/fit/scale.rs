//! The calibration's scale error carried onto the fitted parameters: the white-reference
//! calibration puts one factor (1 + ε_c) on every value of channel c of a run — common to all
//! samples, so unlike their own noise it does not average away in a fit. Owns the sensitivity
//! ∂p/∂ε_c (by re-fitting scaled data) and the resulting σ; the fit itself is `mod`'s.

use levenberg_marquardt::LevenbergMarquardt;
use nalgebra::DVector;

use super::model::{self, FitModel};
use super::problem::{Observations, Problem};
use super::FitError;

/// Relative scale of the re-fits: channel c's values and errors times 1 ± SCALE_PROBE. Small
/// enough that the parameters respond linearly (the response is linear to ~1e-6 here), large
/// enough that the optimizer's tolerance is negligible against the shift.
pub const SCALE_PROBE: f64 = 1e-3;

/// ∂p/∂ε_c for every physical parameter p (rows) and channel c (columns): re-fits from the
/// optimum `u` with channel c's values and standard errors scaled by (1 ± SCALE_PROBE) — the
/// calibration divides both by the same K — and takes the central difference.
pub fn sensitivity(
    obs: &Observations,
    m: FitModel,
    u: &DVector<f64>,
) -> Result<Vec<[f64; 3]>, FitError> {
    let lm = LevenbergMarquardt::new();
    let mut d = vec![[0.0; 3]; u.len()];
    for c in 0..3 {
        let mut shifted = [Vec::new(), Vec::new()];
        for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
            let factor = 1.0 + sign * SCALE_PROBE;
            let mut o = obs.clone();
            for (f, s) in o.f.iter_mut().zip(o.sigma.iter_mut()) {
                f[c] *= factor;
                s[c] *= factor;
            }
            let (done, rep) = lm.minimize(Problem { obs: &o, model: m, u: u.clone() });
            if !rep.termination.was_successful() {
                return Err(FitError::NotConverged {
                    model: m.name(),
                    detail: format!(
                        "re-fit with channel {c} scaled by {factor} (calibration error \
                         propagation): {:?}",
                        rep.termination
                    ),
                });
            }
            shifted[k] = model::physical(m, done.u.as_slice()).0;
        }
        for (i, row) in d.iter_mut().enumerate() {
            row[c] = (shifted[0][i] - shifted[1][i]) / (2.0 * SCALE_PROBE);
        }
    }
    Ok(d)
}

/// σ of each parameter from independent channel scale errors ε (relative standard deviations):
/// √Σ_c (∂p/∂ε_c · ε_c)².
pub fn propagate(sensitivity: &[[f64; 3]], eps: [f64; 3]) -> Vec<f64> {
    sensitivity
        .iter()
        .map(|d| (0..3).map(|c| (d[c] * eps[c]).powi(2)).sum::<f64>().sqrt())
        .collect()
}
