//! What a fit reports: parameter estimates with standard errors from the Jacobian, χ² and BIC,
//! the starts tried — serde types written into `fit.json` under `fit` — and the statistics
//! that compute them (covariance, identifiability). The optimizer is `mod`'s/`problem`'s.

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::patch::PatchReport;
use super::problem::Excluded;

/// One fitted parameter: value and standard error (same units; kd, ks, m, n dimensionless).
/// The errors are null for a parameter at a bound of its range (see `FitReport::at_bound`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamEstimate {
    pub value: f64,
    /// The standard error to judge the value by: `std_stat` and `std_calibration` in
    /// quadrature (just `std_stat` when no calibration error was given).
    pub std: Option<f64>,
    /// Statistical part, from the samples' own (independent) errors: the Jacobian's
    /// covariance (see `FitReport::params`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_stat: Option<f64>,
    /// Calibration part: the run-wide scale error of each channel (common to every sample,
    /// so it does not shrink with more samples) carried onto the parameter; see
    /// `FitReport::calibration_scale_std_rel`. Absent when the fit was given no calibration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_calibration: Option<f64>,
}

impl ParamEstimate {
    /// A parameter with its statistical error only (`None` at a bound).
    pub fn statistical(value: f64, std_stat: Option<f64>) -> Self {
        Self { value, std: std_stat, std_stat, std_calibration: None }
    }

    /// Adds the calibration part in quadrature (no change at a bound).
    pub fn with_calibration(self, std_calibration: f64) -> Self {
        match self.std_stat {
            Some(s) => Self {
                std: Some(s.hypot(std_calibration)),
                std_calibration: Some(std_calibration),
                ..self
            },
            None => self,
        }
    }
}

/// One start of the multi-start search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartReport {
    /// Starting roughness and index (absent for Lambert).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roughness0: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ior0: Option<f64>,
    /// χ² reached from this start.
    pub chi2: f64,
    pub converged: bool,
    /// The optimizer's termination reason.
    pub termination: String,
    pub evaluations: usize,
}

/// The `fit` table of fit.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The model fitted (the one chosen, for `auto`).
    pub model: String,
    /// What was asked for: a model name or "auto".
    pub requested: String,
    /// The best start converged (ftol/xtol/gtol test met). Always true in a written report:
    /// a fit that does not converge is an error, not a report.
    pub converged: bool,
    pub termination: String,
    /// Σ r² at the optimum and χ²/(n_residuals − n_params).
    pub chi2: f64,
    pub chi2_reduced: f64,
    pub dof: usize,
    /// Samples used, and residuals (3 per sample: R, G, B).
    pub n_samples: usize,
    pub n_residuals: usize,
    /// Samples left out, by reason.
    pub excluded: Excluded,
    /// The spread χ²_red is expected to have when the model is the truth and σ is right:
    /// √(2/dof).
    #[serde(default)]
    pub chi2_reduced_sd: f64,
    /// √χ²_red when χ²_red exceeds 1 + 3·`chi2_reduced_sd` (the model does not describe the
    /// data; see [`inflation`]): the statistical errors are multiplied by it. Absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_inflation: Option<f64>,
    /// Said to the user when the model does not describe the data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
    /// What the data were compared with: the patch forward model (geometry from the run), or
    /// point values, in words.
    #[serde(default)]
    pub forward_model: String,
    /// The patch forward model's orders and the samples whose patch effect exceeds their
    /// noise; absent for point values.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub patch: Option<PatchReport>,
    /// Fitted parameters by name (kd_r, kd_g, kd_b, and for Cook–Torrance ks, roughness, ior;
    /// for two lobes also ks_2, roughness_2). Statistical standard errors: covariance (JᵀJ)⁻¹
    /// in the unbounded coordinates (σ known), times χ²_red when [`inflation`] says so, mapped
    /// to the physical ones by the transform's derivative (delta method). Calibration standard
    /// errors: see `calibration_scale_std_rel`.
    pub params: BTreeMap<String, ParamEstimate>,
    /// The calibration's relative scale error per channel (R, G, B) the fit was given: every
    /// value of channel c is off by one common factor (1 + ε_c), ε_c of this standard
    /// deviation, independent between channels. Each parameter's `std_calibration` is
    /// √Σ_c (∂p/∂ε_c · ε_c)², the sensitivity ∂p/∂ε_c measured by re-fitting with channel c's
    /// values and errors scaled by 1 ± 0.1 % (kd_c scales with its channel, ks with all,
    /// roughness and ior hardly at all). Absent: no calibration error was given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_scale_std_rel: Option<[f64; 3]>,
    /// ks is one grey value for all channels (dielectric specular reflection is achromatic).
    pub ks_shared: bool,
    pub starts: Vec<StartReport>,
    /// BIC = χ² + k·ln(n_residuals) of every model fitted (for `auto`: all three).
    pub bic: BTreeMap<String, f64>,
    /// Models `auto` tried but could not fit, with the reason.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub rejected: BTreeMap<String, String>,
    /// Parameters that ended on a bound of their range (kd at 0 or 1, ks at 0, m or n at an
    /// end): held there, no standard error. A sign that the model does not suit the data.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub at_bound: Vec<String>,
    /// Every sample in one plane of incidence (fittable for an isotropic model).
    pub in_plane_only: bool,
    /// The residual used, in words.
    pub residual: String,
}

/// Why a covariance could not be formed.
#[derive(Clone, Debug, PartialEq)]
pub struct Unidentified {
    /// Names of the parameters the data do not determine.
    pub params: Vec<String>,
    pub why: String,
}

/// In the unbounded coordinates u, a standard error (unscaled, √((JᵀJ)⁻¹)ᵢᵢ) above this means
/// the parameter is not determined: ±1σ already spans most of its transformed range
/// (logistic: 0.007…0.993).
pub const MAX_STD_U: f64 = 5.0;

/// Parameter covariance in u from the Jacobian at the optimum: (JᵀJ)⁻¹·`variance_factor`
/// (1, or χ²_red when the errors are inflated). Checks
/// identifiability first: a zero column (the residuals ignore the parameter), a correlation
/// matrix with condition number above 1e12 (parameters that trade off exactly), or an unscaled
/// standard error above [`MAX_STD_U`]. No free parameter: an empty covariance.
pub fn covariance(
    j: &DMatrix<f64>,
    variance_factor: f64,
    names: &[&str],
) -> Result<DMatrix<f64>, Unidentified> {
    let jtj = j.transpose() * j;
    let n = jtj.nrows();
    if n == 0 {
        // Every parameter at a bound (Lambert on a metal: kd held at 1): nothing to invert.
        return Ok(DMatrix::zeros(0, 0));
    }
    let d: Vec<f64> = (0..n).map(|i| jtj[(i, i)].sqrt()).collect();
    let zero: Vec<String> = (0..n)
        .filter(|&i| !(d[i] > 0.0 && d[i].is_finite()))
        .map(|i| names[i].to_string())
        .collect();
    if !zero.is_empty() {
        return Err(Unidentified {
            params: zero,
            why: "the residuals do not depend on them".into(),
        });
    }
    let corr = DMatrix::from_fn(n, n, |a, b| jtj[(a, b)] / (d[a] * d[b]));
    let eig = corr.clone().symmetric_eigen();
    let (mut lo, mut hi, mut lo_i) = (f64::INFINITY, 0.0f64, 0);
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l < lo {
            lo = l;
            lo_i = i;
        }
        hi = hi.max(l);
    }
    if lo.is_nan() || lo <= 1e-12 * hi {
        let v = eig.eigenvectors.column(lo_i);
        let params = (0..n).filter(|&i| v[i].abs() > 0.3).map(|i| names[i].to_string()).collect();
        return Err(Unidentified {
            params,
            why: "they trade off exactly (the correlation matrix of JᵀJ has condition number \
                  above 1e12)"
                .into(),
        });
    }
    let Some(inv) = corr.try_inverse() else {
        return Err(Unidentified {
            params: names.iter().map(|s| s.to_string()).collect(),
            why: "JᵀJ is singular".into(),
        });
    };
    let info_inv = DMatrix::from_fn(n, n, |a, b| inv[(a, b)] / (d[a] * d[b]));
    // Identifiability is a property of the design (JᵀJ), not of the misfit: judged before any
    // inflation, so a poor but determined fit (Lambert on a glossy sample) still reports.
    let wide: Vec<String> = (0..n)
        .filter(|&i| {
            let s = info_inv[(i, i)].sqrt();
            s.is_nan() || s > MAX_STD_U
        })
        .map(|i| names[i].to_string())
        .collect();
    if !wide.is_empty() {
        return Err(Unidentified {
            params: wide,
            why: "their standard errors span their whole ranges".into(),
        });
    }
    Ok(info_inv * variance_factor)
}

/// How many expected standard deviations χ²_red may exceed 1 before the model is said not to
/// describe the data.
pub const MISFIT_SDS: f64 = 3.0;

/// √(2/ν): the standard deviation of χ²_red with ν degrees of freedom (χ²_ν/ν has variance
/// 2/ν) when the model is right and the σ are.
pub fn chi2_reduced_sd(dof: usize) -> f64 {
    (2.0 / dof.max(1) as f64).sqrt()
}

/// The error inflation √χ²_red when χ²_red > 1 + [`MISFIT_SDS`]·√(2/ν) (a 3-sd rule: a right
/// model exceeds it with probability ≈ 0.1 % for large ν); `None` within the spread. Below
/// 1 the errors are kept, never deflated (the σ of the samples are then conservative).
pub fn inflation(chi2_red: f64, dof: usize) -> Option<f64> {
    (chi2_red > 1.0 + MISFIT_SDS * chi2_reduced_sd(dof)).then(|| chi2_red.sqrt())
}

/// The warning that goes with an inflation.
pub fn misfit_warning(chi2_red: f64, dof: usize, factor: f64) -> String {
    format!(
        "the model does not describe the data: χ²_red = {chi2_red:.2} ± {:.2}; errors inflated \
         by {factor:.2}",
        chi2_reduced_sd(dof)
    )
}

/// BIC of a Gaussian fit with known σ: χ² + k·ln(n) (−2 ln L up to a constant).
pub fn bic(chi2: f64, k: usize, n_residuals: usize) -> f64 {
    chi2 + k as f64 * (n_residuals as f64).ln()
}
