//! Fitting a `Material` to a run's samples (DESIGN.md §7, `gonio fit`): Levenberg–Marquardt
//! (the `levenberg-marquardt` crate) on a σ-weighted log-type residual, bounded parameters by
//! transformation, several starts, the patch forward model when the run's geometry is known,
//! standard errors from the Jacobian (inflated when the model does not describe the data),
//! reduced χ², and `auto` model choice by BIC. Owns no I/O beyond serializing `fit.json`;
//! charts are `chart`'s.
//!
//! Decisions, documented where a user meets them:
//! - ks is one grey value (dielectric specular reflection is achromatic); kd is per channel;
//!   m and n are shared. The fitted `Material` carries ks as [ks, ks, ks].
//! - Samples without a detected value (`Sample::is_detection`: SATURATED, a lower bound;
//!   OCCLUDED; NO_VALUE; and UNDER_NOISE, a near-zero estimate the tables keep) are left
//!   out and counted in the report.
//! - Samples in one plane of incidence only are fitted, not refused: for an isotropic model the
//!   plane holds the lobe's width (m), the Fresnel rise towards grazing (n), and the levels kd
//!   and ks; out-of-plane samples add redundancy, not parameters. Data that do not determine
//!   the parameters (one geometry repeated, a matte sample fitted with Cook–Torrance) are
//!   caught by the Jacobian instead and reported as [`FitError::Degenerate`].
//! - The data are compared with what the rig measures: with a geometry ([`FitOptions`], from
//!   the run's stored config: [`run_geometry`]) the patch forward model
//!   (`gonio_brdf::patch`: the estimator's weighted sum of f·g over the patch, each pose at
//!   the order it needs), else the point value f at the measured angles, and the report says
//!   which. Samples whose patch effect exceeds their noise are listed (`FitReport::patch`).
//! - The statistical errors assume the samples' σ: when χ²_red exceeds its expected spread
//!   (1 + 3·√(2/ν)) the model does not describe the data, the errors are multiplied by
//!   √χ²_red and the report carries a warning (`report::inflation`).
//! - `auto` fits lambert, cook-torrance, cook-torrance-walter and — when one lobe does not
//!   describe the data (the same χ²_red rule as the inflation) — the conductors
//!   (`cook-torrance-conductor`, `-walter`: η + ik per channel, `conductor`; also when no
//!   dielectric lobe could be fitted) and
//!   cook-torrance-2 (two lobes, started from the one-lobe optimum), all with the same σ and
//!   forward model, and takes the
//!   simplest model whose BIC is within 2 of the lowest. Classic and Walter are one family
//!   (f_classic(ks) = f_walter(4 ks)), so they tie and the lecture's classic form is chosen;
//!   two lobes win only by more than 2 + 2·ln(3n) in χ² (their two extra parameters), and are
//!   rejected (listed) where the data do not determine a second lobe. The Walter form with a
//!   Fresnel-weighted diffuse (`cook-torrance-walter-fd`, `walter`) is tried under the same
//!   rule: an ordinary plastic, which one Lambert-diffuse lobe describes, keeps that model. The anisotropic
//!   cook-torrance-aniso (`aniso`: m_x, m_y and the tangent; 8 parameters) is tried under the
//!   same rule and chosen by the same BIC, so an isotropic sample comes out isotropic.
//! - A sample's σ is its own, independent noise; the white calibration's scale error is common
//!   to the whole run and given separately ([`fit_calibrated`]): each parameter reports a
//!   statistical and a calibration part and their quadrature sum (`scale`).

pub mod angles;
pub mod aniso;
pub mod conductor;
pub mod model;
pub mod patch;
pub mod problem;
pub mod report;
pub mod scale;
mod solve;
pub mod synthetic;
pub mod walter;

use std::collections::BTreeMap;

use gonio_brdf::{Material, PatchGeometry};
use serde::{Deserialize, Serialize};

pub use model::FitModel;
pub use patch::{run_geometry, FlaggedSample, PatchReport};
pub use problem::{sample_sigma, Excluded, Observations, LOG_SNR};
pub use report::{FitReport, ParamEstimate, StartReport};
use solve::{fit_model_at, Fitted};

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
         no value {}, invalid {}): nothing to fit",
        excluded.saturated, excluded.occluded, excluded.under_noise, excluded.no_value,
        excluded.invalid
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

/// What a fit is given beyond the samples.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitOptions {
    /// The calibration's relative scale error per channel (`Calibration::scale_std_rel`): each
    /// parameter's error also gets the calibration part (see [`fit_calibrated`]).
    pub scale_std_rel: Option<[f64; 3]>,
    /// The run's patch geometry ([`run_geometry`]): the data are compared with the patch
    /// forward model; `None`: with point values.
    pub geometry: Option<PatchGeometry>,
    /// The rig's angle errors ([`angles::run_angles`]): carried through the fitted model's own
    /// slope, the shared ones as offsets with their priors; `None`: the samples' σ as stored.
    pub angles: Option<angles::AngleErrors>,
}

/// Fits `samples` (their measured angles and values) with the chosen model, on point values.
/// The standard errors are statistical only — from the samples' own σ; for a run's absolute
/// scale use [`fit_calibrated`], for its geometry [`fit_with`].
pub fn fit(samples: &[Sample], choice: ModelChoice) -> Result<FitOutcome, FitError> {
    fit_with(samples, choice, &FitOptions::default())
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
    fit_with(samples, choice, &FitOptions { scale_std_rel, ..Default::default() })
}

/// A run's samples fitted as `gonio fit` fits them: the calibration's scale error carried
/// (`run_scale_std_rel`) and the patch forward model on the run's stored geometry
/// (`run_geometry`, point values when it has none). The error names the run.
pub fn fit_run(store: &crate::store::RunStore, choice: ModelChoice) -> Result<FitOutcome, String> {
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", store.path().display());
    let samples = store.samples().map_err(|e| at(&e))?;
    let options = FitOptions {
        scale_std_rel: run_scale_std_rel(store)?,
        geometry: run_geometry(store)?,
        angles: angles::run_angles(store)?,
    };
    fit_with(&samples, choice, &options).map_err(|e| at(&e))
}

/// The fit as `gonio fit` runs it: [`fit_calibrated`] with the patch forward model when
/// `options.geometry` is given.
pub fn fit_with(
    samples: &[Sample],
    choice: ModelChoice,
    options: &FitOptions,
) -> Result<FitOutcome, FitError> {
    if samples.is_empty() {
        return Err(FitError::NoSamples);
    }
    let mut obs = Observations::from_samples(samples);
    obs.angles = options.angles.as_ref().and_then(|a| a.terms(samples, &obs.source));
    if obs.is_empty() {
        return Err(FitError::AllExcluded { offered: obs.offered, excluded: obs.excluded });
    }
    let geometry = options.geometry.as_ref();
    let Fitted { mut outcome, model: m, u, obs } = match choice {
        ModelChoice::Fixed(m) => fit_model_at(&obs, m, geometry, None)?,
        ModelChoice::Auto => auto(&obs, geometry)?,
    };
    if let Some(eps) = options.scale_std_rel {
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

/// Why `auto` does not try `cook-torrance-conductor-aniso` after the models `fitted`: an
/// isotropic conductor describes the data, or the dielectric anisotropic lobe does not fit
/// better than every isotropic model (no anisotropy shown); `None`: try it.
fn no_brushed_metal(fitted: &[Fitted]) -> Option<String> {
    let bic = |f: &Fitted| f.outcome.report.bic[f.model.name()];
    let described =
        |f: &&Fitted| f.model.is_conductor() && f.outcome.report.error_inflation.is_none();
    if let Some(iso) = fitted.iter().find(described) {
        return Some(format!("no anisotropy tried: {} describes the data", iso.model.name()));
    }
    let Some(aniso) = fitted.iter().find(|f| f.model == FitModel::CookTorranceAniso) else {
        return Some("no anisotropy tried: cook-torrance-aniso was not fitted".into());
    };
    let iso = fitted.iter().filter(|f| f.model != FitModel::CookTorranceAniso);
    match iso.min_by(|a, b| bic(a).total_cmp(&bic(b))) {
        Some(best) if bic(best) <= bic(aniso) => Some(format!(
            "no anisotropy tried: {} fits better than cook-torrance-aniso (BIC {:.1} ≤ {:.1})",
            best.model.name(),
            bic(best),
            bic(aniso)
        )),
        _ => None,
    }
}

/// Every model of [`FitModel::ALL`] (two lobes started from the one-lobe optimum; they and the
/// conductors only when one dielectric lobe does not describe the data), then the simplest
/// whose BIC is within 2 of the lowest.
fn auto(obs: &Observations, geometry: Option<&PatchGeometry>) -> Result<Fitted, FitError> {
    let mut fitted: Vec<Fitted> = Vec::new();
    let mut rejected = BTreeMap::new();
    for m in FitModel::ALL {
        // The optimum a model starts from: the one-lobe dielectric's, and for the brushed
        // metal the dielectric anisotropic lobe's.
        let from = match m {
            FitModel::CookTorranceConductorAniso => FitModel::CookTorranceAniso,
            _ => FitModel::CookTorrance,
        };
        let one = fitted
            .iter()
            .find(|f| f.model == from)
            .map(|f| model::physical(f.model, f.u.as_slice()).0);
        // Two lobes, anisotropy, the Fresnel-weighted diffuse and the conductors are tried only
        // when one dielectric lobe does not describe the data (all but two lobes also when no dielectric
        // lobe could be fitted at all: they have starts of their own; one not tried is not
        // listed).
        let ct = fitted.iter().find(|f| f.model == FitModel::CookTorrance);
        if m.is_conductor() && ct.is_some_and(|ct| ct.outcome.report.error_inflation.is_none()) {
            continue;
        }
        // A brushed metal's model only when the data show an anisotropy (cook-torrance-aniso's
        // BIC below every isotropic model's) and no isotropic conductor describes them.
        if m == FitModel::CookTorranceConductorAniso {
            if let Some(why) = no_brushed_metal(&fitted) {
                rejected.insert(m.name().into(), why);
                continue;
            }
        }
        let gated = matches!(m, FitModel::CookTorranceAniso | FitModel::CookTorranceWalterFd);
        if m.lobes() == 2 || (gated && ct.is_some()) {
            let Some(ct) = ct else {
                rejected.insert(m.name().into(), "no one-lobe fit to start from".into());
                continue;
            };
            let r = &ct.outcome.report;
            if r.error_inflation.is_none() {
                let what = match m {
                    _ if m.lobes() == 2 => "second lobe",
                    FitModel::CookTorranceWalterFd => "Fresnel-weighted diffuse",
                    _ => "anisotropy",
                };
                let why = format!(
                    "no {what} tried: cook-torrance describes the data (χ²_red = {:.3} \
                     within 1 + {}·{:.3})",
                    r.chi2_reduced,
                    report::MISFIT_SDS,
                    r.chi2_reduced_sd
                );
                rejected.insert(m.name().into(), why);
                continue;
            }
        }
        match fit_model_at(obs, m, geometry, one.as_deref()) {
            Ok(f) => fitted.push(f),
            Err(e) => {
                rejected.insert(m.name().to_string(), e.to_string());
            }
        }
    }
    let bic: BTreeMap<String, f64> = fitted
        .iter()
        .map(|f| (f.model.name().to_string(), f.outcome.report.bic[f.model.name()]))
        .collect();
    let Some(best) = bic.values().copied().reduce(f64::min) else {
        return Err(FitError::NoModel(
            rejected.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join("; "),
        ));
    };
    // `best` is the minimum over `fitted`, so some entry is within 2 of it — unless every BIC
    // is NaN (data with non-finite values), which is reported rather than assumed away.
    let mut chosen = fitted
        .into_iter()
        .find(|f| bic[f.model.name()] <= best + 2.0)
        .ok_or_else(|| FitError::NoModel(format!("no model has a finite BIC ({bic:?})")))?;
    chosen.outcome.report.requested = "auto".into();
    chosen.outcome.report.bic = bic;
    chosen.outcome.report.rejected = rejected;
    Ok(chosen)
}

/// Fits one model (on point values): every start, the best converged one, its statistics
/// (statistical errors only).
pub fn fit_model(obs: &Observations, m: FitModel) -> Result<FitOutcome, FitError> {
    fit_model_at(obs, m, None, None).map(|f| f.outcome)
}
