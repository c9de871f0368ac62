//! One model fitted: its starting points, the multi-start Levenberg–Marquardt search (ended
//! at the first optimum that describes the data), the patch forward model's passes (orders
//! chosen at the optimum, re-fitted until they settle), and the statistics of the optimum
//! (errors, inflation, BIC).
//! Model choice and the calibration's part are `mod`'s; residuals `problem`'s.

use std::collections::BTreeMap;

use gonio_brdf::{Brdf, PatchGeometry};
use levenberg_marquardt::LevenbergMarquardt;
use nalgebra::DVector;

use super::model::{self, FitModel};
use super::patch::{PatchNodes, PatchReport};
use super::problem::{self, Observations, LOG_SNR};
use super::report::{self, FitReport, ParamEstimate, StartReport};
use super::{FitError, FitOutcome};

/// How many times the orders are re-chosen and the model re-fitted at most.
pub const MAX_PATCH_REFITS: usize = 3;

/// A fit: the outcome, the model, the optimum in u and the observations it was fitted to
/// (with the patch nodes of the final orders).
pub struct Fitted {
    pub outcome: FitOutcome,
    pub model: FitModel,
    pub u: DVector<f64>,
    pub obs: Observations,
}

/// Starting kd per channel: π × a low quantile of the measured f (off-specular samples sit
/// there), clamped into (0, 1).
pub(super) fn kd_start(obs: &Observations, quantile: f64) -> [f64; 3] {
    [0, 1, 2].map(|c| {
        let mut v: Vec<f64> = obs.f.iter().map(|f| f[c]).collect();
        v.sort_by(f64::total_cmp);
        let q = v[((v.len() - 1) as f64 * quantile).round() as usize];
        (std::f64::consts::PI * q).clamp(1e-3, 0.99)
    })
}

/// A start: its (roughness, ior) if any, and the parameter vector u.
pub(super) type Start = (Option<(f64, f64)>, Vec<f64>);

/// Starting points in u: for one lobe, each (m, n) of [`model::STARTS`] with ks chosen so
/// the model's specular lobe matches the brightest excess over the diffuse level. For two
/// lobes, splits of the one-lobe optimum `one` (kd, ks, m, n): the lobe's weight shared
/// between a sharper and a broader lobe in three ways.
fn starts(obs: &Observations, m: FitModel, one: Option<&[f64]>) -> Vec<Start> {
    if m == FitModel::CookTorranceAniso {
        return super::aniso::starts(obs, one);
    }
    if m == FitModel::Lambert {
        return vec![(None, model::unbounded(m, kd_start(obs, 0.5), 0.0, 0.0, 0.0))];
    }
    if m.is_conductor() {
        return super::conductor::starts(obs, m, one);
    }
    if let (2, Some(p)) = (m.lobes(), one) {
        let (kd, ks, r, n) = ([p[0], p[1], p[2]], p[3], p[4], p[5]);
        let broad = |f: f64| (r * f).min(0.9);
        let splits = [
            [(0.5 * ks, 0.6 * r), (0.5 * ks, broad(1.7))],
            [(0.7 * ks, r), (0.3 * ks, broad(3.0))],
            [(0.3 * ks, r / 3.0), (0.7 * ks, r)],
        ];
        return splits
            .iter()
            .map(|l| (Some((l[0].1, n)), model::unbounded_lobes(kd, l, n)))
            .collect();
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

/// Fits one model to `obs`: the starts in order until one converges to an optimum that
/// describes the data (`describes`; else every start), the best converged one; with a geometry the patch passes; then its statistics. `one`: for two lobes, the one-lobe optimum to start from
/// (physical kd, ks, m, n); fitted here when absent.
pub fn fit_model_at(
    obs: &Observations,
    m: FitModel,
    geometry: Option<&PatchGeometry>,
    one: Option<&[f64]>,
) -> Result<Fitted, FitError> {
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
    let one_lobe;
    let one = match (m.lobes(), one) {
        (2, None) => {
            let f = fit_model_at(obs, FitModel::CookTorrance, geometry, None)?;
            one_lobe = model::physical(f.model, f.u.as_slice()).0;
            Some(one_lobe.as_slice())
        }
        (_, one) => one,
    };
    let mut obs = obs.clone();
    if let Some(g) = geometry {
        obs.patch = Some(PatchNodes::point(g, &obs));
    }
    let lm = LevenbergMarquardt::new();
    let mut reports = Vec::new();
    let mut best: Option<(f64, DVector<f64>, String)> = None;
    // The start whose optimum describes the data, which ends the search.
    let mut ended: Option<usize> = None;
    for (k, (start, u0)) in starts(&obs, m, one).into_iter().enumerate() {
        if let Some(first) = ended {
            // χ² at the start itself (not optimized from it).
            let chi2 = problem::residuals(&obs, m, &u0).norm_squared();
            let chi2 = if chi2.is_finite() { chi2 } else { f64::MAX };
            reports.push(StartReport {
                roughness0: start.map(|s| s.0),
                ior0: start.map(|s| s.1),
                chi2,
                converged: false,
                termination: format!(
                    "skipped (χ² is the start's): start {} converged to an optimum that \
                     describes the data",
                    first + 1
                ),
                evaluations: 1,
            });
            continue;
        }
        let problem = problem::Problem { obs: &obs, model: m, u: DVector::from_vec(u0) };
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
        // Only an optimum that describes the data ends the search: its χ² is within the spread
        // the noise leaves, so no other optimum can do better beyond that spread. Where the
        // model misfits (an isotropic lobe on a brushed metal) the χ² surface has several
        // local optima, and one start says nothing of the others: every start is tried.
        if converged && describes(chi2, 3 * obs.len(), m.n_params()) {
            ended = Some(k);
        }
        if converged && best.as_ref().is_none_or(|b| chi2 < b.0) {
            best = Some((chi2, done.u, termination));
        }
    }
    let Some((mut chi2, mut u, mut termination)) = best else {
        let detail = reports.iter().map(|r| r.termination.as_str()).collect::<Vec<_>>().join("; ");
        return Err(FitError::NotConverged { model: m.name(), detail });
    };
    let mut patch = None;
    if let Some(g) = geometry {
        let mut p = patch_passes(&lm, &obs, m, g, (chi2, u, termination))?;
        // The multi-start ran on point values, where the patch effect can make a wrong local
        // optimum the best (a conductor's large-η, k branch lowers the grazing values as the
        // patch mean does). When the patch model's optimum does not describe the data, the
        // starts are tried again under its nodes, and a better optimum found there replaces it.
        if !describes(p.chi2, 3 * obs.len(), m.n_params()) {
            let better = starts(&p.obs, m, one)
                .into_iter()
                .filter_map(|(_, u0)| {
                    let problem =
                        problem::Problem { obs: &p.obs, model: m, u: DVector::from_vec(u0) };
                    let (done, rep) = lm.minimize(problem);
                    let c = 2.0 * rep.objective_function;
                    let t = format!("{:?}", rep.termination);
                    (rep.termination.was_successful() && c.is_finite()).then_some((c, done.u, t))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some(b) = better.filter(|b| b.0 < p.chi2 * (1.0 - 1e-6)) {
                if let Ok(q) = patch_passes(&lm, &obs, m, g, b) {
                    if q.chi2 < p.chi2 {
                        p = q;
                    }
                }
            }
        }
        (chi2, u, termination, obs) = (p.chi2, p.u, p.termination, p.obs);
        patch = Some((p.checks, p.refits));
    }
    model::order_lobes(m, u.as_mut_slice());
    // The angle errors through this model's own slope, the shared ones as offsets with their
    // priors (`angles`): re-fitted once from the optimum.
    let mut angle_jacobian = None;
    if let Some(terms) = obs.angles.as_ref() {
        let offsets = terms.offsets(&model::material(m, u.as_slice()), &obs.sigma);
        let problem = problem::OffsetProblem::new(&obs, &offsets, m, &u);
        let (done, rep) = lm.minimize(problem);
        if !(rep.termination.was_successful() && rep.objective_function.is_finite()) {
            return Err(FitError::NotConverged {
                model: m.name(),
                detail: format!("re-fit with the angle offsets: {:?}", rep.termination),
            });
        }
        let (u2, z) = done.split();
        (chi2, u, termination) =
            (2.0 * rep.objective_function, u2, format!("{:?}", rep.termination));
        model::order_lobes(m, u.as_mut_slice());
        let at = problem::OffsetProblem::at(&obs, &offsets, m, &u, &z);
        angle_jacobian = Some((at.full_jacobian(), offsets.names.clone()));
        obs = at.obs;
    }
    let mut outcome = statistics(&obs, m, &u, chi2, termination, reports, angle_jacobian)?;
    if let (Some(g), Some((checks, refits))) = (geometry, patch) {
        let mut report = PatchReport::new(g, &obs, &checks);
        report.refits = refits;
        outcome.report.forward_model = format!(
            "the patch forward model: {} mm patch, light at {} mm, camera at {} mm, {} \
             estimate; each pose at the order it needs",
            report.patch_edge_mm,
            report.light_distance_mm,
            report.camera_distance_mm,
            report.estimate
        );
        outcome.report.patch = Some(report);
    }
    Ok(Fitted { outcome, model: m, u, obs })
}

/// The patch forward model's passes from `start` (χ², u and termination of a fit on `obs`'s
/// point nodes): the orders each pose needs chosen at the optimum, re-fitted until they settle
/// (at most [`MAX_PATCH_REFITS`] times).
struct PatchPass {
    chi2: f64,
    u: DVector<f64>,
    termination: String,
    /// The observations with the final orders' nodes.
    obs: Observations,
    checks: Vec<super::patch::Check>,
    refits: usize,
}

fn patch_passes(
    lm: &LevenbergMarquardt<f64>,
    obs: &Observations,
    m: FitModel,
    g: &PatchGeometry,
    start: (f64, DVector<f64>, String),
) -> Result<PatchPass, FitError> {
    let mut obs = obs.clone();
    let (chi2, u, termination) = start;
    let mut pass = PatchPass {
        chi2,
        u,
        termination,
        obs: Observations::default(),
        checks: Vec::new(),
        refits: 0,
    };
    loop {
        let material = model::material(m, pass.u.as_slice());
        let (nodes, checks) = PatchNodes::chosen(g, &obs, &material);
        let settled = obs.patch.as_ref().is_some_and(|p| p.orders == nodes.orders);
        if settled || pass.refits == MAX_PATCH_REFITS {
            pass.checks = checks;
            pass.obs = obs;
            return Ok(pass);
        }
        obs.patch = Some(nodes);
        let problem = problem::Problem { obs: &obs, model: m, u: pass.u.clone() };
        let (done, rep) = lm.minimize(problem);
        if !(rep.termination.was_successful() && rep.objective_function.is_finite()) {
            return Err(FitError::NotConverged {
                model: m.name(),
                detail: format!("re-fit with the patch model: {:?}", rep.termination),
            });
        }
        (pass.chi2, pass.u, pass.termination) =
            (2.0 * rep.objective_function, done.u, format!("{:?}", rep.termination));
        pass.refits += 1;
    }
}

/// True when χ² of `residuals` residuals and `params` parameters is within the expected spread
/// of a model that describes the data (χ²_red ≤ 1 + `MISFIT_SDS`·√(2/ν), as `report` judges).
fn describes(chi2: f64, residuals: usize, params: usize) -> bool {
    let dof = residuals.saturating_sub(params).max(1);
    super::report::inflation(chi2 / dof as f64, dof).is_none()
}

/// The report of the optimum `u` (χ² `chi2`): covariance, inflation, parameters, BIC. With
/// `angles` (the Jacobian in (u, z) of a fit with angle offsets z, and the offsets' names) the
/// parameters' covariance is their block of the joint one: the offsets marginalized.
fn statistics(
    obs: &Observations,
    m: FitModel,
    u: &DVector<f64>,
    chi2: f64,
    termination: String,
    starts: Vec<StartReport>,
    angles: Option<(nalgebra::DMatrix<f64>, Vec<String>)>,
) -> Result<FitOutcome, FitError> {
    let k = m.n_params();
    let n_res = 3 * obs.len();
    let dof = n_res - k;
    let chi2_red = chi2 / dof as f64;
    let inflation = report::inflation(chi2_red, dof);
    let bound = model::at_bound(m, u.as_slice());
    let free: Vec<usize> = (0..k).filter(|&i| !bound[i]).collect();
    let mut names: Vec<&str> = free.iter().map(|&i| m.param_names()[i]).collect();
    let j = match &angles {
        None => problem::jacobian(obs, m, u.as_slice()).select_columns(&free),
        Some((full, offsets)) => {
            names.extend(offsets.iter().map(String::as_str));
            let columns: Vec<usize> = free.iter().copied().chain(k..k + offsets.len()).collect();
            full.select_columns(&columns)
        }
    };
    let variance_factor = inflation.map_or(1.0, |f| f * f);
    let cov = report::covariance(&j, variance_factor, &names).map_err(|e| {
        let specular = e.params.iter().any(|p| p != "kd_r" && p != "kd_g" && p != "kd_b");
        let distinct = obs.distinct_geometries();
        let hint = if distinct < 2 * k {
            let s = if distinct == 1 { "y" } else { "ies" };
            format!("; only {distinct} distinct geometr{s} (θi, θo, φd) were measured")
        } else if m.lobes() == 2 {
            "; the data do not support a second lobe (fit cook-torrance, or auto)".into()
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
        chi2_reduced_sd: report::chi2_reduced_sd(dof),
        error_inflation: inflation,
        warning: inflation.map(|f| report::misfit_warning(chi2_red, dof, f)),
        forward_model: "point values: f at each sample's measured angles (no patch geometry \
                        known for these samples)"
            .into(),
        patch: None,
        params,
        calibration_scale_std_rel: None,
        ks_shared: m != FitModel::Lambert,
        starts,
        bic: BTreeMap::from([(m.name().to_string(), report::bic(chi2, k, n_res))]),
        rejected: BTreeMap::new(),
        at_bound: (0..k).filter(|&i| bound[i]).map(|i| m.param_names()[i].to_string()).collect(),
        in_plane_only: obs.in_plane_only(),
        residual: format!(
            "per channel: ln((f_model + σ)/(f + σ))·√((f_model + σ)(f + σ))/σ where \
             f > {LOG_SNR}σ; (f_model − f)/σ elsewhere"
        ),
    };
    Ok(FitOutcome { material, report })
}
