//! The coverage study (`gonio coverage`, issue 15): do the reported standard errors cover the
//! truth? Captures materials spanning the field on the in-process simulator (noise on), then
//! per case the normalized errors z = (v − t)/σ against the simulator's truth at the measured
//! angles, and the fit's parameter σ-distances. Owns the cases and the statistics; capturing is
//! `cell::capture_run`'s, fitting `fit`'s, the σ a sample reports `Sample::std_total`'s.

use std::path::PathBuf;

use gonio_brdf::{Brdf, Conductor, CookTorrance, Diffuse, Lambert, Material, Normalization};
use serde::Serialize;

use super::budget::{grid_for, rusinkiewicz_for};
use super::{paused_runtime, truth, StrategyKind, TradeoffError};
use crate::config::{RigConfig, SimNoise};
use crate::fit::{fit_run, FitOutcome};
use crate::plan::{Planner, StrategySpec};
use crate::pose::Pose;
use crate::sample::Sample;

/// One capture setup of the study: a material on a patch size with a plan.
#[derive(Clone, Debug)]
pub struct Case {
    /// Short name of the material ("plastic-m0.17-n1.62").
    pub material_name: String,
    pub material: Material,
    /// `[sample] size_mm`: the patch the camera's region of interest covers.
    pub patch_mm: f64,
    pub strategy: StrategyKind,
    /// Poses the plan is chosen to have about (`tradeoff::budget`).
    pub budget: u32,
}

impl Case {
    /// "material / plan / patch", the row's label.
    pub fn label(&self) -> String {
        format!("{} / {} / {} mm", self.material_name, self.strategy.name(), self.patch_mm)
    }
}

/// A Cook–Torrance dielectric of the study: the issue's plastic colours at roughness `m`, index
/// `n`, classic normalization, Lambert diffuse.
fn plastic(m: f64, n: f64) -> CookTorrance {
    CookTorrance {
        kd: [0.08, 0.21, 0.33],
        ks: [0.6; 3],
        roughness: m,
        ior: n,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: gonio_brdf::FresnelKind::Exact,
    }
}

/// The study's materials: a Lambert grey, plastics with m 0.05…0.5 × n 1.3…2.0 (the issue's
/// m 0.17 n 1.62 among them), a sharp Walter-normalized Fresnel-weighted plastic (m 0.07) and a
/// conductor (gold). `quick`: the issue's plastic and the grey only.
pub fn materials(quick: bool) -> Vec<(String, Material)> {
    let grey = ("lambert-0.18".to_string(), Material::from(Lambert { kd: [0.18; 3] }));
    let issue = ("plastic-m0.17-n1.62".to_string(), plastic(0.17, 1.62).into());
    if quick {
        return vec![grey, issue];
    }
    let walter = CookTorrance {
        ks: [1.0; 3],
        normalization: Normalization::Walter,
        diffuse: Diffuse::FresnelWeighted,
        ..plastic(0.07, 1.5)
    };
    let gold = Conductor {
        ks: [1.0; 3],
        roughness: 0.2,
        eta: [0.14, 0.43, 1.38],
        k: [3.697, 2.455, 1.914],
        normalization: Normalization::Classic,
        fresnel: gonio_brdf::FresnelKind::Exact,
    };
    let mut out = vec![grey];
    for (m, n) in [(0.05, 1.62), (0.1, 1.3), (0.3, 2.0), (0.5, 1.3), (0.5, 2.0)] {
        out.push((format!("plastic-m{m}-n{n}"), plastic(m, n).into()));
    }
    out.insert(2, issue);
    out.push(("walter-fw-m0.07".into(), walter.into()));
    out.push(("gold".into(), gold.into()));
    out
}

/// The study's cases: every material on a grid with the default 20 mm patch; the issue's
/// plastic and the sharpest ones also on a Rusinkiewicz plan and on a 5 mm patch. `quick`:
/// two materials on the grid.
pub fn cases(quick: bool) -> Vec<Case> {
    let budget = 150;
    let mut out = Vec::new();
    for (name, m) in materials(quick) {
        let case = |strategy, patch_mm| Case {
            material_name: name.clone(),
            material: m.clone(),
            patch_mm,
            strategy,
            budget,
        };
        out.push(case(StrategyKind::Grid, 20.0));
        if !quick
            && ["plastic-m0.17-n1.62", "plastic-m0.05-n1.62", "walter-fw-m0.07", "gold"]
                .contains(&name.as_str())
        {
            out.push(case(StrategyKind::Rusinkiewicz, 20.0));
            out.push(case(StrategyKind::Grid, 5.0));
        }
    }
    out
}

/// The cases whose label contains any of `texts` (all of them when `texts` is empty).
pub fn select(cases: Vec<Case>, texts: &[String]) -> Vec<Case> {
    if texts.is_empty() {
        return cases;
    }
    cases.into_iter().filter(|c| texts.iter().any(|t| c.label().contains(t.as_str()))).collect()
}

/// The study to run.
#[derive(Clone, Debug)]
pub struct CoverageStudy {
    /// The simulated rig (port `sim`); noise is switched on, material, seed and patch set per
    /// case.
    pub config: RigConfig,
    pub cases: Vec<Case>,
    /// Captures per case, seeds `sim.seed`, `sim.seed + 1`, …
    pub seeds: u32,
    /// Fit each capture (the truth's family, `truth::model_for`) as `gonio fit` does
    /// (`fit::fit_run`: calibration scale error, patch forward model).
    pub fit: bool,
    /// Where the runs and material files go.
    pub out: PathBuf,
    /// Set on every axis of the simulated rig (`[[axis]] backlash_deg`, `repeatability_deg`):
    /// the drive's play and the arm's repeatability the encoder does not see, which the
    /// simulated servo then has and the budget's angle part carries. 0 and 0: an exact drive.
    pub backlash_deg: f64,
    pub repeatability_deg: f64,
}

/// The study's drive by default (`gonio coverage`): exact, as the issue's acceptance figures
/// are stated. With angle errors the fit carries them through its own model's slope, the
/// shared ones (an axis's error while it stays, its backlash per approach direction) as
/// offsets with their priors (`fit::angles`), and the budget keeps the backlash apart as a
/// correlated part. Over 5 seeds, `--repeatability-deg 0.02`: fit σ-distance ≤ 3.3 (was 5.8),
/// χ²_red ≤ 1.34 (was 1.51); `--backlash-deg 0.05`: ≤ 2.8 (5.3), χ²_red ≤ 1.13 (1.62); both:
/// ≤ 3.1 (6.0), ≤ 1.27 (1.57). The samples stay covered (≥ 99.1 % within 3σ, spread ≤ 1.14)
/// but for the grazing camera (θo = 80°) of the rough plastics, which were unflagged at up to
/// 5.6σ with backlash: the patch hardly sees the value's slope along θo there (its two
/// directions turn ωo by cos θo/d_c per mm), so the budget's angle part misses it. Those
/// samples are now flagged `ANGLE_UNBOUNDED` (`measure::budget::unbounded`): worst unflagged
/// |z| 4.0 with 0.05° backlash, 3.2 since a lobe's steep flank over a base counts its patch
/// bias (`measure::patch::lobe`; on the exact drive 5.1 → 3.6).
pub const DEFAULT_BACKLASH_DEG: f64 = 0.0;
pub const DEFAULT_REPEATABILITY_DEG: f64 = 0.0;

/// One case's figures, over its seeds.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CoverageRow {
    pub case: String,
    pub material: String,
    pub strategy: String,
    pub patch_mm: f64,
    /// Samples that are values (`Sample::has_value`: not occluded, saturated or without a
    /// value; under-noise estimates count), over all seeds.
    pub samples: usize,
    /// Of those, how many carry a flag.
    pub flagged: usize,
    /// Share of values (per channel) with |z| ≤ 3.
    pub within_3_sigma: f64,
    /// Standard deviation of z over all values.
    pub spread: f64,
    /// Mean z per channel (R, G, B).
    pub mean_z: [f64; 3],
    /// Largest |z| of an unflagged sample, and that sample's measured pose.
    pub worst_unflagged_z: f64,
    pub worst_pose: Option<Pose>,
    /// Largest |p − p_true|/σ_p over the fitted parameters and seeds, and which parameter.
    pub fit_sigma_distance: Option<f64>,
    pub fit_worst_param: Option<String>,
    /// Largest reduced χ² over seeds.
    pub chi2_reduced: Option<f64>,
    /// Why a capture or fit of this case failed, if one did.
    pub error: Option<String>,
}

/// Normalized errors of samples against the truth: the statistics of a [`CoverageRow`].
#[derive(Clone, Debug, Default)]
pub struct ZStats {
    samples: usize,
    flagged: usize,
    z: Vec<f64>,
    z_channel: [Vec<f64>; 3],
    worst: Option<(f64, Pose)>,
}

impl ZStats {
    /// Adds every value of `samples` (`Sample::has_value`): z = (v − t)/σ with t the
    /// truth at the measured angles and σ = `sigma(sample)`, per channel (σ ≤ 0 skipped).
    pub fn add(
        &mut self,
        samples: &[Sample],
        truth: &dyn Brdf,
        sigma: impl Fn(&Sample) -> [f64; 3],
    ) {
        for s in samples.iter().filter(|s| s.has_value()) {
            self.samples += 1;
            self.flagged += usize::from(s.flags != 0);
            let t = truth.eval(s.measured.wi(), s.measured.wo());
            let sig = sigma(s);
            for c in 0..3 {
                if !(sig[c] > 0.0 && sig[c].is_finite() && t[c].is_finite()) {
                    continue;
                }
                let z = (s.brdf[c] - t[c]) / sig[c];
                self.z.push(z);
                self.z_channel[c].push(z);
                if s.flags == 0 && self.worst.is_none_or(|(w, _)| z.abs() > w) {
                    self.worst = Some((z.abs(), s.measured));
                }
            }
        }
    }

    /// The figures into `row`.
    pub fn fill(&self, row: &mut CoverageRow) {
        row.samples = self.samples;
        row.flagged = self.flagged;
        let n = self.z.len() as f64;
        row.within_3_sigma = self.z.iter().filter(|z| z.abs() <= 3.0).count() as f64 / n;
        row.spread = std_dev(&self.z);
        row.mean_z = std::array::from_fn(|c| mean(&self.z_channel[c]));
        row.worst_unflagged_z = self.worst.map_or(0.0, |w| w.0);
        row.worst_pose = self.worst.map(|w| w.1);
    }
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sample standard deviation (n − 1); NaN with fewer than two values.
fn std_dev(x: &[f64]) -> f64 {
    let m = mean(x);
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() as f64 - 1.0)).sqrt()
}

/// The truth's value of a fitted parameter name (`kd_r`, `ks`, `roughness`, `ior`; a
/// conductor's `eta_r`, `k_r`, …), in the fitted family (`truth::model_for`: same
/// normalization); `None` where it has no counterpart.
fn truth_param(truth: &Material, name: &str) -> Option<f64> {
    let kd = |kd: &[f64; 3]| match name {
        "kd_r" => Some(kd[0]),
        "kd_g" => Some(kd[1]),
        "kd_b" => Some(kd[2]),
        _ => None,
    };
    match truth {
        Material::Lambert(l) => kd(&l.kd),
        Material::CookTorrance(c) => match name {
            "ks" => Some(c.ks[0]),
            "roughness" => Some(c.roughness),
            "ior" => Some(c.ior),
            _ => kd(&c.kd),
        },
        Material::Conductor(c) => match name {
            "roughness" => Some(c.roughness),
            _ => {
                let channel = |suffix: &str| ["_r", "_g", "_b"].iter().position(|s| *s == suffix);
                let (kind, suffix) = name.split_at(name.len().saturating_sub(2));
                let ch = channel(suffix)?;
                match kind {
                    "eta" => Some(c.eta[ch]),
                    "k" => Some(c.k[ch]),
                    _ => None,
                }
            }
        },
        Material::Sum(_) => None,
        Material::CookTorranceAniso(_) | Material::ConductorAniso(_) => None,
    }
}

/// Largest |p − p_true|/σ_p of a fit against the truth, with the parameter's name.
fn sigma_distance(fit: &FitOutcome, truth: &Material) -> Option<(f64, String)> {
    fit.report
        .params
        .iter()
        .filter_map(|(name, p)| {
            let t = truth_param(truth, name)?;
            let s = p.std.filter(|s| *s > 0.0)?;
            Some(((p.value - t).abs() / s, name.clone()))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
}

/// The σ a sample reports against absolute truth: `std_total`, the whole budget.
pub fn reported_sigma(s: &Sample) -> [f64; 3] {
    s.std_total()
}

/// Runs the study; `progress` hears each finished row.
pub fn run(
    study: &CoverageStudy,
    progress: &mut dyn FnMut(&CoverageRow),
) -> Result<Vec<CoverageRow>, TradeoffError> {
    if study.config.bus.port != "sim" {
        return Err(TradeoffError::BadArgument {
            what: "config".into(),
            message: "the coverage study captures on the in-process simulator (bus.port = \"sim\")"
                .into(),
        });
    }
    if study.seeds == 0 {
        return Err(TradeoffError::BadArgument {
            what: "--seeds".into(),
            message: "must be at least 1".into(),
        });
    }
    for (what, v) in
        [("--backlash-deg", study.backlash_deg), ("--repeatability-deg", study.repeatability_deg)]
    {
        if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
            return Err(TradeoffError::BadArgument {
                what: what.into(),
                message: format!("{v} is not an angle in 0…10°"),
            });
        }
    }
    let io = |path: &std::path::Path| {
        let path = path.to_path_buf();
        move |source| TradeoffError::Io { path, source }
    };
    let (runs, mats) = (study.out.join("runs"), study.out.join("materials"));
    std::fs::create_dir_all(&runs).map_err(io(&runs))?;
    std::fs::create_dir_all(&mats).map_err(io(&mats))?;
    let rt = paused_runtime()?;
    let mut rows = Vec::new();
    for case in &study.cases {
        let mut config = study.config.clone();
        config.sim.noise = SimNoise::On;
        config.sample.size_mm = case.patch_mm;
        for a in &mut config.axes {
            a.backlash_deg = study.backlash_deg;
            a.repeatability_deg = study.repeatability_deg;
        }
        let file = mats.join(format!("{}.toml", case.material_name));
        std::fs::write(&file, case.material.to_toml_string()?).map_err(io(&file))?;
        config.sim.material = file.display().to_string();
        let planner = Planner::new(&config);
        let spec = match case.strategy {
            StrategyKind::Rusinkiewicz => {
                StrategySpec::Rusinkiewicz(rusinkiewicz_for(case.budget, &planner)?.0)
            }
            _ => StrategySpec::Grid(grid_for(case.budget, &planner)?.0),
        };
        let plan = planner.plan(&spec)?;
        let mut row = CoverageRow {
            case: case.label(),
            material: case.material_name.clone(),
            strategy: case.strategy.name().into(),
            patch_mm: case.patch_mm,
            ..CoverageRow::default()
        };
        let mut stats = ZStats::default();
        for k in 0..study.seeds {
            config.sim.seed = study.config.sim.seed.wrapping_add(u64::from(k));
            let name = format!(
                "{}-{}-{}mm-s{k}.gonio",
                case.material_name,
                case.strategy.name(),
                case.patch_mm
            );
            let path = runs.join(name);
            let got = rt.block_on(super::cell::capture_run(
                &config,
                &plan,
                &path,
                case.material_name.clone(),
            ));
            let (_, samples) = match got {
                Ok(x) => x,
                Err(e) => {
                    row.error = Some(format!("seed {k}: capture failed: {e}"));
                    break;
                }
            };
            stats.add(&samples, &case.material, reported_sigma);
            if study.fit {
                // As `gonio fit` fits a run: the calibration's scale error and the patch
                // forward model of the run's geometry.
                let fitted = crate::store::RunStore::open(&path)
                    .map_err(|e| e.to_string())
                    .and_then(|s| fit_run(&s, truth::model_for(&case.material)));
                match fitted {
                    Ok(f) => {
                        if let Some((d, p)) = sigma_distance(&f, &case.material) {
                            if row.fit_sigma_distance.is_none_or(|w| d > w) {
                                row.fit_sigma_distance = Some(d);
                                row.fit_worst_param = Some(p);
                            }
                        }
                        let chi = f.report.chi2_reduced;
                        row.chi2_reduced = Some(row.chi2_reduced.map_or(chi, |w: f64| w.max(chi)));
                    }
                    Err(e) => row.error = Some(format!("seed {k}: fit failed: {e}")),
                }
            }
        }
        stats.fill(&mut row);
        progress(&row);
        rows.push(row);
    }
    Ok(rows)
}

/// The printed table of a study's rows.
pub struct CoverageTable<'a>(pub &'a [CoverageRow]);

impl std::fmt::Display for CoverageTable<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{:<40} {:>7} {:>5} {:>7} {:>6} {:>20} {:>8}  {:<18} {:>14} {:>7}",
            "case",
            "samples",
            "flag",
            "in 3σ",
            "spread",
            "mean z (r, g, b)",
            "worst|z|",
            "at (θi φi θo φo)",
            "fit σ-dist",
            "χ²_red"
        )?;
        for r in self.0 {
            let pose = r.worst_pose.map_or("-".to_string(), |p| {
                format!(
                    "{:.0} {:.0} {:.0} {:.0}",
                    p.theta_i_deg, p.phi_i_deg, p.theta_o_deg, p.phi_o_deg
                )
            });
            let fit = match (&r.fit_sigma_distance, &r.fit_worst_param) {
                (Some(d), Some(p)) => format!("{d:.1} ({p})"),
                _ => "-".into(),
            };
            let chi = r.chi2_reduced.map_or("-".into(), |c| format!("{c:.2}"));
            writeln!(
                f,
                "{:<40} {:>7} {:>5} {:>6.1}% {:>6.2} {:>20} {:>8.1}  {:<18} {:>14} {:>7}",
                r.case,
                r.samples,
                r.flagged,
                100.0 * r.within_3_sigma,
                r.spread,
                format!("{:+.2} {:+.2} {:+.2}", r.mean_z[0], r.mean_z[1], r.mean_z[2]),
                r.worst_unflagged_z,
                pose,
                fit,
                chi
            )?;
            if let Some(e) = &r.error {
                writeln!(f, "    {e}")?;
            }
        }
        Ok(())
    }
}
