//! Fitting a `Material` to a run's samples (DESIGN.md §7, `gonio fit`): Levenberg–Marquardt
//! (the `levenberg-marquardt` crate) on a σ-weighted log-type residual, bounded parameters by
//! transformation, several starts, standard errors from the Jacobian, reduced χ², and `auto`
//! model choice by BIC. Owns no I/O beyond serializing `fit.json`; charts are `chart`'s.
//!
//! Decisions, documented where a user meets them:
//! - ks is one grey value (dielectric specular reflection is achromatic); kd is per channel;
//!   m and n are shared. The fitted `Material` carries ks as [ks, ks, ks].
//! - Samples flagged SATURATED, OCCLUDED or UNDER_NOISE are left out (censored values), and
//!   counted in the report.
//! - Samples in one plane of incidence only are fitted, not refused: for an isotropic model the
//!   plane holds the lobe's width (m), the Fresnel rise towards grazing (n), and the levels kd
//!   and ks; out-of-plane samples add redundancy, not parameters. Data that do not determine
//!   the parameters (one geometry repeated, a matte sample fitted with Cook–Torrance) are
//!   caught by the Jacobian instead and reported as [`FitError::Degenerate`].
//! - `auto` fits lambert, cook-torrance and cook-torrance-walter and takes the simplest model
//!   whose BIC is within 2 of the lowest. Classic and Walter are one family
//!   (f_classic(ks) = f_walter(4 ks)), so they tie and the lecture's classic form is chosen.
//! - A sample's σ is its own, independent noise; the white calibration's scale error is common
//!   to the whole run and given separately ([`fit_calibrated`]): each parameter reports a
//!   statistical and a calibration part and their quadrature sum (`scale`).

pub mod model;
pub mod problem;
pub mod report;
pub mod scale;
pub mod synthetic;

use std::collections::BTreeMap;

use gonio_brdf::{Brdf, Material};
use levenberg_marquardt::LevenbergMarquardt;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

pub use model::FitModel;
pub use problem::{Excluded, Observations, LOG_SNR};
pub use report::{FitReport, ParamEstimate, StartReport};

use crate::sample::Sample;

/// `--model`: one model, or `auto`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelChoice {
    Fixed(FitModel),
    Auto,
}

impl std::str::FromStr for ModelChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            Ok(ModelChoice::Auto)
        } else {
            s.parse().map(ModelChoice::Fixed).map_err(|e| format!("{e}, or auto"))
        }
    }
}

/// Why a fit gave no parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("no samples to fit")]
    NoSamples,
    #[error(
        "all {offered} samples are left out (saturated {}, occluded {}, under the noise floor {}, \
         invalid {}): nothing to fit",
        excluded.saturated, excluded.occluded, excluded.under_noise, excluded.invalid
    )]
    AllExcluded { offered: usize, excluded: Excluded },
    #[error(
        "{model}: {used} usable samples; at least {needed} are needed for {params} parameters"
    )]
    TooFewSamples { model: &'static str, used: usize, needed: usize, params: usize },
    #[error("{model}: no start converged ({detail})")]
    NotConverged { model: &'static str, detail: String },
    #[error("{model}: the data do not determine {params}: {why}{hint}")]
    Degenerate { model: &'static str, params: String, why: String, hint: String },
    #[error("auto: no model could be fitted: {0}")]
    NoModel(String),
}

/// A successful fit: the material and its report.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOutcome {
    pub material: Material,
    pub report: FitReport,
}

/// fit.json: `{"material": …, "fit": …}` — `Material::from_path` reads it as the material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitDocument {
    pub material: Material,
    pub fit: FitReport,
}

impl FitOutcome {
    /// fit.json's text (pretty JSON).
    pub fn to_json(&self) -> String {
        let doc = FitDocument { material: self.material.clone(), fit: self.report.clone() };
        // ok: a struct of numbers, strings and maps with string keys always serializes
        serde_json::to_string_pretty(&doc).expect("fit document serializes")
    }
}

/// Fits `samples` (their measured angles and values) with the chosen model. The standard
/// errors are statistical only — from the samples' own σ; for a run's absolute scale use
/// [`fit_calibrated`].
pub fn fit(samples: &[Sample], choice: ModelChoice) -> Result<FitOutcome, FitError> {
    fit_calibrated(samples, choice, None)
}

/// The calibration scale error ε_c (`Calibration::scale_std_rel`) of the run in `store`, for
/// [`fit_calibrated`]; `None` when the run has no calibration yet. The error names the run.
pub fn run_scale_std_rel(store: &crate::store::RunStore) -> Result<Option<[f64; 3]>, String> {
    let at = |e: &dyn std::fmt::Display| format!("{}: calibration: {e}", store.path().display());
    let calibration = store.calibration::<crate::measure::Calibration>().map_err(|e| at(&e))?;
    Ok(calibration.map(|c| c.scale_std_rel()))
}

/// [`fit`], and with `scale_std_rel` = Some(ε) (the calibration's relative scale error per
/// channel, `Calibration::scale_std_rel`) each parameter's error also gets the calibration
/// part: the run-wide factor (1 + ε_c) on channel c carried onto the parameters by re-fitting
/// (see `FitReport::calibration_scale_std_rel`). `std` is then both parts in quadrature.
pub fn fit_calibrated(
    samples: &[Sample],
    choice: ModelChoice,
    scale_std_rel: Option<[f64; 3]>,
) -> Result<FitOutcome, FitError> {
    if samples.is_empty() {
        return Err(FitError::NoSamples);
    }
    let obs = Observations::from_samples(samples);
    if obs.is_empty() {
        return Err(FitError::AllExcluded { offered: obs.offered, excluded: obs.excluded });
    }
    let (mut outcome, m, u) = match choice {
        ModelChoice::Fixed(m) => fit_model_at(&obs, m)?,
        ModelChoice::Auto => auto(&obs)?,
    };
    if let Some(eps) = scale_std_rel {
        let sigma = scale::propagate(&scale::sensitivity(&obs, m, &u)?, eps);
        for (name, s) in m.param_names().iter().zip(sigma) {
            if let Some(p) = outcome.report.params.get_mut(*name) {
                *p = p.with_calibration(s);
            }
        }
        outcome.report.calibration_scale_std_rel = Some(eps);
    }
    Ok(outcome)
}

/// A fit, the model it used and the optimum in u.
type Fitted = (FitOutcome, FitModel, DVector<f64>);

fn auto(obs: &Observations) -> Result<Fitted, FitError> {
    let mut fitted = Vec::new();
    let mut rejected = BTreeMap::new();
    for m in FitModel::ALL {
        match fit_model_at(obs, m) {
            Ok((o, _, u)) => fitted.push((m, o, u)),
            Err(e) => {
                rejected.insert(m.name().to_string(), e.to_string());
            }
        }
    }
    let bic: BTreeMap<String, f64> =
        fitted.iter().map(|(m, o, _)| (m.name().to_string(), o.report.bic[m.name()])).collect();
    let Some(best) = bic.values().copied().reduce(f64::min) else {
        return Err(FitError::NoModel(
            rejected.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join("; "),
        ));
    };
    // `best` is the minimum over `fitted`, so some entry is within 2 of it — unless every BIC
    // is NaN (data with non-finite values), which is reported rather than assumed away.
    let (m, mut chosen, u) = fitted
        .into_iter()
        .find(|(m, _, _)| bic[m.name()] <= best + 2.0)
        .ok_or_else(|| FitError::NoModel(format!("no model has a finite BIC ({bic:?})")))?;
    chosen.report.requested = "auto".into();
    chosen.report.bic = bic;
    chosen.report.rejected = rejected;
    Ok((chosen, m, u))
}

/// Starting kd per channel: π × a low quantile of the measured f (off-specular samples sit
/// there), clamped into (0, 1).
fn kd_start(obs: &Observations, quantile: f64) -> [f64; 3] {
    [0, 1, 2].map(|c| {
        let mut v: Vec<f64> = obs.f.iter().map(|f| f[c]).collect();
        v.sort_by(f64::total_cmp);
        let q = v[((v.len() - 1) as f64 * quantile).round() as usize];
        (std::f64::consts::PI * q).clamp(1e-3, 0.99)
    })
}

/// A start: its (roughness, ior) if any, and the parameter vector u.
type Start = (Option<(f64, f64)>, Vec<f64>);

/// Starting points in u: for Cook–Torrance, each (m, n) of [`model::STARTS`] with ks chosen so
/// the model's specular lobe matches the brightest excess over the diffuse level.
fn starts(obs: &Observations, m: FitModel) -> Vec<Start> {
    if m == FitModel::Lambert {
        return vec![(None, model::unbounded(m, kd_start(obs, 0.5), 0.0, 0.0, 0.0))];
    }
    let kd = kd_start(obs, 0.25);
    let diffuse: f64 = kd.iter().sum::<f64>() / (3.0 * std::f64::consts::PI);
    let (peak, excess) = obs
        .f
        .iter()
        .enumerate()
        .map(|(i, f)| (i, f.iter().sum::<f64>() / 3.0 - diffuse))
        .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
    model::STARTS
        .iter()
        .map(|&(m0, n0)| {
            let unit = model::lobe(m, m0, n0).eval(obs.wi[peak], obs.wo[peak])[0];
            let ks =
                if excess > 0.0 && unit > 0.0 { (excess / unit).clamp(1e-3, 50.0) } else { 1e-2 };
            (Some((m0, n0)), model::unbounded(m, kd, ks, m0, n0))
        })
        .collect()
}

/// Fits one model: every start, the best converged one, its statistics (statistical errors
/// only).
pub fn fit_model(obs: &Observations, m: FitModel) -> Result<FitOutcome, FitError> {
    fit_model_at(obs, m).map(|(o, _, _)| o)
}

/// `fit_model`, and the optimum in u.
fn fit_model_at(obs: &Observations, m: FitModel) -> Result<Fitted, FitError> {
    let k = m.n_params();
    let needed = 2 * k;
    if obs.len() < needed {
        return Err(FitError::TooFewSamples {
            model: m.name(),
            used: obs.len(),
            needed,
            params: k,
        });
    }
    let lm = LevenbergMarquardt::new();
    let mut reports = Vec::new();
    let mut best: Option<(f64, DVector<f64>, String)> = None;
    for (start, u0) in starts(obs, m) {
        let problem = problem::Problem { obs, model: m, u: DVector::from_vec(u0) };
        let (done, rep) = lm.minimize(problem);
        let chi2 = 2.0 * rep.objective_function;
        let converged = rep.termination.was_successful() && chi2.is_finite();
        let termination = format!("{:?}", rep.termination);
        reports.push(StartReport {
            roughness0: start.map(|s| s.0),
            ior0: start.map(|s| s.1),
            chi2,
            converged,
            termination: termination.clone(),
            evaluations: rep.number_of_evaluations,
        });
        if converged && best.as_ref().is_none_or(|b| chi2 < b.0) {
            best = Some((chi2, done.u, termination));
        }
    }
    let Some((chi2, u, termination)) = best else {
        let detail = reports.iter().map(|r| r.termination.as_str()).collect::<Vec<_>>().join("; ");
        return Err(FitError::NotConverged { model: m.name(), detail });
    };
    let n_res = 3 * obs.len();
    let dof = n_res - k;
    let chi2_red = chi2 / dof as f64;
    let bound = model::at_bound(m, u.as_slice());
    let free: Vec<usize> = (0..k).filter(|&i| !bound[i]).collect();
    let names: Vec<&str> = free.iter().map(|&i| m.param_names()[i]).collect();
    let j = problem::jacobian(obs, m, u.as_slice()).select_columns(&free);
    let cov = report::covariance(&j, chi2_red, &names).map_err(|e| {
        let specular = e.params.iter().any(|p| p == "roughness" || p == "ior" || p == "ks");
        let distinct = obs.distinct_geometries();
        let hint = if distinct < needed {
            let s = if distinct == 1 { "y" } else { "ies" };
            format!("; only {distinct} distinct geometr{s} (θi, θo, φd) were measured")
        } else if specular && m != FitModel::Lambert {
            "; if the sample is matte, fit lambert (or auto)".into()
        } else {
            "; the samples miss the angles these parameters act on".into()
        };
        FitError::Degenerate { model: m.name(), params: e.params.join(", "), why: e.why, hint }
    })?;
    let (values, slopes) = model::physical(m, u.as_slice());
    let params = m
        .param_names()
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let std =
                free.iter().position(|&f| f == i).map(|c| slopes[i].abs() * cov[(c, c)].sqrt());
            (name.to_string(), ParamEstimate::statistical(values[i], std))
        })
        .collect();
    let material = model::material(m, u.as_slice());
    let report = FitReport {
        model: m.name().into(),
        requested: m.name().into(),
        converged: true,
        termination,
        chi2,
        chi2_reduced: chi2_red,
        dof,
        n_samples: obs.len(),
        n_residuals: n_res,
        excluded: obs.excluded.clone(),
        params,
        calibration_scale_std_rel: None,
        ks_shared: m != FitModel::Lambert,
        starts: reports,
        bic: BTreeMap::from([(m.name().to_string(), report::bic(chi2, k, n_res))]),
        rejected: BTreeMap::new(),
        at_bound: (0..k).filter(|&i| bound[i]).map(|i| m.param_names()[i].to_string()).collect(),
        in_plane_only: obs.in_plane_only(),
        residual: format!(
            "per channel: ln((f_model + σ)/(f + σ))·√((f_model + σ)(f + σ))/σ where \
             f > {LOG_SNR}σ; (f_model − f)/σ elsewhere"
        ),
    };
    Ok((FitOutcome { material, report }, m, u))
}
