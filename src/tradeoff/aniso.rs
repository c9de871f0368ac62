//! The anisotropy sweep (issue 18 point 6, `gonio tradeoff --anisotropy 1,2,4,8`): where the
//! isotropic assumption fails. For each m_y/m_x (m_x fixed) and budget, (a) a three-axis
//! capture fitted with the isotropic model and (b) a four-axis capture (the sample stage turns)
//! fitted with `cook-torrance-aniso`, both on the in-process simulator, each fit's error against
//! the truth over directions whose sample-frame φi spans the circle; then the ratio above which
//! (a)'s error exceeds the target. Owns the sweep's sequence, its rigs, plans and validation set;
//! capture + fit + error is `cell`'s, the files `aniso::report`'s.

pub mod report;

use std::path::PathBuf;

use gonio_brdf::{AnisoConductor, AnisoCookTorrance, Material, Normalization};

use super::budget::{reachable_count, spec_for_budget};
use super::cell::{measure, Cell};
use super::{io_err, paused_runtime, StrategyKind, StudyRow, TradeoffError};
use crate::accuracy::validation_poses;
use crate::config::{Coordinate, RigConfig};
use crate::fit::{FitModel, ModelChoice};
use crate::plan::{Plan, Planner, StrategySpec};
use crate::pose::Pose;

pub use report::{ratio_crossing, RatioCrossing};

/// Azimuths of the four-axis plans: φh bins (Rusinkiewicz) or φi steps (grid) over [0°, 180°)
/// — 45° apart, so the tangent, the bitangent and both diagonals are each seen face on.
pub const AZIMUTHS: u32 = 4;

/// The study; [`AnisoStudy::new`] gives the defaults.
#[derive(Clone, Debug)]
pub struct AnisoStudy {
    /// A simulated rig (port `sim`): with a `sample_phi` axis it is the four-axis rig and the
    /// three-axis one is it without that axis; without, it is the three-axis rig and the
    /// four-axis one adds `gonio init --axes 4`'s stage. `sim.material` is set per run.
    pub config: RigConfig,
    /// The truth's family: a preset or file (Cook–Torrance or conductor, isotropic or not);
    /// its roughness becomes (m_x, ratio · m_x), everything else is kept.
    pub material: String,
    /// Beckmann m along the tangent, held fixed.
    pub m_x: f64,
    /// The swept m_y / m_x, each ≥ 1.
    pub ratios: Vec<f64>,
    /// Budgets (poses) of both captures.
    pub budgets: Vec<u32>,
    /// Grid or Rusinkiewicz (its four-axis form: [`AZIMUTHS`] azimuths).
    pub strategy: StrategyKind,
    /// Step of the validation set (θi, θo, φd), degrees.
    pub validation_step_deg: f64,
    /// Step of the validation set's sample-frame φi over [0°, 360°), degrees.
    pub validation_phi_i_step_deg: f64,
    /// The error (a fraction) whose crossing ratio is reported.
    pub target_error: f64,
    /// Output directory: anisotropy.csv/png/txt, runs/, materials/.
    pub out: PathBuf,
    pub chart_size: (u32, u32),
}

impl AnisoStudy {
    /// The sweep: satin-plastic's colours with m_x = 0.08, m_y/m_x from 1 to 8 (dense
    /// near 1, where the isotropic capture fails), one budget of 300 poses, Rusinkiewicz
    /// plans, 5 % target.
    pub fn new(out: impl Into<PathBuf>) -> AnisoStudy {
        AnisoStudy {
            config: RigConfig::default_rig(),
            material: "satin-plastic".into(),
            m_x: 0.08,
            ratios: vec![1.0, 1.1, 1.25, 1.5, 2.0, 4.0, 8.0],
            budgets: vec![300],
            strategy: StrategyKind::Rusinkiewicz,
            validation_step_deg: 5.0,
            validation_phi_i_step_deg: 15.0,
            target_error: 0.05,
            out: out.into(),
            chart_size: crate::chart::STUDY_CHART_SIZE,
        }
    }
}

/// The two ways of measuring the sample the sweep compares.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Capture {
    /// (a) three axes (no stage: φi = 0 on the sample), the isotropic fit of the truth's family.
    ThreeAxisIsotropic,
    /// (b) four axes (the stage turns the sample), the anisotropic fit.
    FourAxisAnisotropic,
}

impl Capture {
    pub const BOTH: [Capture; 2] = [Capture::ThreeAxisIsotropic, Capture::FourAxisAnisotropic];

    /// The name in the CSV, the tables and the charts' legends.
    pub fn name(self) -> &'static str {
        match self {
            Capture::ThreeAxisIsotropic => "three-axis isotropic",
            Capture::FourAxisAnisotropic => "four-axis anisotropic",
        }
    }
}

/// One capture of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct AnisoRow {
    pub capture: Capture,
    /// m_y / m_x of the truth.
    pub ratio: f64,
    pub m_x: f64,
    pub m_y: f64,
    /// Capture, fit and error (`strategy` holds the capture's name; the error is over the
    /// turned validation set, [`turned_validation_poses`]).
    pub row: StudyRow,
}

/// What the sweep produced.
#[derive(Clone, Debug)]
pub struct AnisoOutcome {
    pub rows: Vec<AnisoRow>,
    /// Per budget: where (a)'s error crosses the target, and (b)'s.
    pub crossings: Vec<(u32, RatioCrossing, RatioCrossing)>,
    pub written: Vec<PathBuf>,
}

/// The truth at `ratio`: `base` with roughness (m_x, ratio · m_x) along (tangent, bitangent),
/// an isotropic base turned into its anisotropic form with the tangent at 0°; `None` for a
/// family with no roughness (Lambert, sums).
pub fn truth_at(base: &Material, m_x: f64, ratio: f64) -> Option<Material> {
    let roughness = [m_x, m_x * ratio];
    Some(match base {
        Material::CookTorranceAniso(a) => AnisoCookTorrance { roughness, ..a.clone() }.into(),
        Material::ConductorAniso(c) => AnisoConductor { roughness, ..c.clone() }.into(),
        Material::CookTorrance(c) => AnisoCookTorrance {
            kd: c.kd,
            ks: c.ks,
            roughness,
            tangent_deg: 0.0,
            ior: c.ior,
            normalization: c.normalization,
            diffuse: c.diffuse,
            fresnel: c.fresnel,
        }
        .into(),
        Material::Conductor(c) => AnisoConductor {
            ks: c.ks,
            roughness,
            tangent_deg: 0.0,
            eta: c.eta,
            k: c.k,
            normalization: c.normalization,
            fresnel: c.fresnel,
        }
        .into(),
        Material::Lambert(_) | Material::Sum(_) => return None,
    })
}

/// The fit of each capture: (a) the isotropic model of the truth's family (as
/// `truth::model_for` picks for the isotropic material), (b) `cook-torrance-aniso`.
pub fn model_of(capture: Capture, truth: &Material) -> ModelChoice {
    use Normalization::Walter;
    ModelChoice::Fixed(match (capture, truth) {
        (Capture::FourAxisAnisotropic, _) => FitModel::CookTorranceAniso,
        (_, Material::CookTorranceAniso(a)) if a.normalization == Walter => {
            FitModel::CookTorranceWalter
        }
        (_, Material::CookTorranceAniso(_)) => FitModel::CookTorrance,
        (_, Material::ConductorAniso(c)) if c.normalization == Walter => {
            FitModel::CookTorranceConductorWalter
        }
        (_, Material::ConductorAniso(_)) => FitModel::CookTorranceConductor,
        (_, other) => return super::truth::model_for(other),
    })
}

/// The three- and four-axis rigs of `config` (see [`AnisoStudy::config`]).
pub fn rig_pair(config: &RigConfig) -> Result<(RigConfig, RigConfig), TradeoffError> {
    let (mut three, mut four) = (config.clone(), config.clone());
    if config.axis_for(Coordinate::SamplePhi).is_some() {
        three.axes.retain(|a| a.coordinate != Coordinate::SamplePhi);
    } else {
        let default = RigConfig::default_rig_four_axes();
        // ok: the four-axis default has its stage
        let (_, stage) = default.axis_for(Coordinate::SamplePhi).expect("a sample stage");
        four.axes.push(stage.clone());
    }
    for (what, c) in [("three-axis", &three), ("four-axis", &four)] {
        c.validate().map_err(|e| TradeoffError::BadArgument {
            what: format!("config ({what} rig of the anisotropy sweep)"),
            message: e.to_string(),
        })?;
    }
    Ok((three, four))
}

/// `spec` with the azimuths of a four-axis plan: φh bins (Rusinkiewicz) or a φi step (grid).
fn with_azimuths(spec: StrategySpec) -> StrategySpec {
    match spec {
        StrategySpec::Rusinkiewicz(mut r) => {
            r.phi_h_bins = Some(AZIMUTHS);
            StrategySpec::Rusinkiewicz(r)
        }
        StrategySpec::Grid(mut g) => {
            g.phi_i_step_deg = Some(180.0 / f64::from(AZIMUTHS));
            StrategySpec::Grid(g)
        }
        other => other,
    }
}

/// The four-axis plan of `strategy` with about `budget` reachable poses: the strategy's
/// isotropic parameters for a share of the budget (`spec_for_budget`) given [`AZIMUTHS`]
/// azimuths, the share first guessed (1/4 per azimuth; the grid's φd also doubles to 360°),
/// then corrected once by the count it gave.
pub fn four_axis_spec(
    strategy: StrategyKind,
    budget: u32,
    planner: &Planner,
) -> Result<StrategySpec, TradeoffError> {
    if !matches!(strategy, StrategyKind::Grid | StrategyKind::Rusinkiewicz) {
        return Err(TradeoffError::BadArgument {
            what: "--anisotropy-strategy".into(),
            message: format!(
                "{} has no four-axis form here; use grid or rusinkiewicz",
                strategy.name()
            ),
        });
    }
    let spread = f64::from(AZIMUTHS) * if strategy == StrategyKind::Grid { 2.0 } else { 1.0 };
    let share = |factor: f64| ((f64::from(budget) / factor).round() as u32).max(1);
    let first = with_azimuths(spec_for_budget(strategy, share(spread), planner)?);
    let n = reachable_count(&first, planner)?;
    if n == 0 || (n as f64 / f64::from(budget) - 1.0).abs() < 0.15 {
        return Ok(first);
    }
    let factor = n as f64 / f64::from(share(spread));
    let second = with_azimuths(spec_for_budget(strategy, share(factor), planner)?);
    let m = reachable_count(&second, planner)?;
    Ok(if m.abs_diff(budget as usize) < n.abs_diff(budget as usize) { second } else { first })
}

/// The validation set over the anisotropic domain: `accuracy::validation_poses` (φi = 0) turned
/// about the normal to every sample-frame φi = 0°, step, … below 360°.
pub fn turned_validation_poses(
    max_theta_deg: f64,
    step_deg: f64,
    phi_i_step_deg: f64,
) -> Vec<Pose> {
    let base = validation_poses(max_theta_deg, step_deg);
    let turns: Vec<f64> =
        (0..).map(|k| k as f64 * phi_i_step_deg).take_while(|&p| p < 360.0 - 1e-9).collect();
    turns
        .iter()
        .flat_map(|&s| {
            base.iter().map(move |p| Pose::new(p.theta_i_deg, s, p.theta_o_deg, p.phi_o_deg + s))
        })
        .collect()
}

fn validate(study: &AnisoStudy) -> Result<(), TradeoffError> {
    let bad = |what: &str, message: String| {
        Err(TradeoffError::BadArgument { what: what.into(), message })
    };
    if study.config.bus.port != "sim" {
        let port = &study.config.bus.port;
        return bad(
            "config",
            format!(
                "the sweep captures on the in-process simulator; bus.port is {port:?}, not \"sim\""
            ),
        );
    }
    if !(study.m_x.is_finite() && (1e-3..=1.0).contains(&study.m_x)) {
        return bad(
            "--anisotropy-mx",
            format!("{} is outside Beckmann m's range [0.001, 1]", study.m_x),
        );
    }
    if !matches!(study.strategy, StrategyKind::Grid | StrategyKind::Rusinkiewicz) {
        let name = study.strategy.name();
        return bad(
            "--anisotropy-strategy",
            format!("{name} has no four-axis form here; use grid or rusinkiewicz"),
        );
    }
    if study.ratios.is_empty() {
        return bad("--anisotropy", "give one or more ratios m_y/m_x, e.g. 1,2,4,8".into());
    }
    if let Some(r) =
        study.ratios.iter().find(|r| !(r.is_finite() && **r >= 1.0 && **r * study.m_x <= 1.0))
    {
        return bad(
            "--anisotropy",
            format!("m_y/m_x = {r} must be ≥ 1 with m_y = {r} × {} ≤ 1", study.m_x),
        );
    }
    if study.budgets.is_empty() || study.budgets.contains(&0) {
        return bad("--anisotropy-budgets", "give one or more budgets of at least 1 pose".into());
    }
    if !(study.target_error > 0.0 && study.target_error.is_finite()) {
        return bad(
            "--target-percent",
            format!("must be positive, got {}", 100.0 * study.target_error),
        );
    }
    let step_ok = |s: f64| (0.5..=45.0).contains(&s);
    if !step_ok(study.validation_step_deg)
        || !(1.0..=90.0).contains(&study.validation_phi_i_step_deg)
    {
        return bad("validation step", "θ/φd step 0.5…45°, φi step 1…90°".into());
    }
    Ok(())
}

/// Runs the sweep, reporting each finished row (index from 1, total), and writes its files.
pub fn run(
    study: &AnisoStudy,
    progress: &mut dyn FnMut(usize, usize, &AnisoRow),
) -> Result<AnisoOutcome, TradeoffError> {
    validate(study)?;
    let base = Material::resolve(&study.material)?;
    let (three, four) = rig_pair(&study.config)?;
    let runs_dir = study.out.join("runs");
    let materials_dir = study.out.join("materials");
    for d in [&runs_dir, &materials_dir] {
        std::fs::create_dir_all(d).map_err(io_err(d))?;
    }
    let mut truths = Vec::new();
    for &ratio in &study.ratios {
        let truth =
            truth_at(&base, study.m_x, ratio).ok_or_else(|| TradeoffError::BadArgument {
                what: "--anisotropy-material".into(),
                message: format!(
                    "a {} material has no roughness to make anisotropic",
                    base.model_name()
                ),
            })?;
        let path = materials_dir.join(format!("aniso-r{ratio}.toml"));
        std::fs::write(&path, truth.to_toml_string()?).map_err(io_err(&path))?;
        truths.push((ratio, path.display().to_string(), truth));
    }
    let (p3, p4) = (Planner::new(&three), Planner::new(&four));
    let plan_of = |capture: Capture, budget: u32| -> Result<Plan, String> {
        let spec = match capture {
            Capture::ThreeAxisIsotropic => spec_for_budget(study.strategy, budget, &p3),
            Capture::FourAxisAnisotropic => four_axis_spec(study.strategy, budget, &p4),
        };
        let planner = if capture == Capture::ThreeAxisIsotropic { &p3 } else { &p4 };
        spec.map_err(|e| e.to_string()).and_then(|s| planner.plan(&s).map_err(|e| e.to_string()))
    };
    let mut plans = std::collections::HashMap::new();
    for &budget in &study.budgets {
        for capture in Capture::BOTH {
            plans.insert((capture, budget), plan_of(capture, budget));
        }
    }
    let validation = turned_validation_poses(
        three.max_theta_deg,
        study.validation_step_deg,
        study.validation_phi_i_step_deg,
    );
    let rt = paused_runtime()?;
    let total = study.budgets.len() * truths.len() * 2;
    let mut rows = Vec::with_capacity(total);
    for &budget in &study.budgets {
        for (ratio, path, truth) in &truths {
            for capture in Capture::BOTH {
                let model = model_of(capture, truth);
                let mut row = StudyRow {
                    strategy: capture.name().into(),
                    budget,
                    fit_model: super::model_name(model),
                    ..StudyRow::default()
                };
                let row = match &plans[&(capture, budget)] {
                    Err(e) => {
                        row.status = super::CellStatus::PlanFailed;
                        row.fit_status = format!("plan failed: {e}");
                        row
                    }
                    Ok(plan) => {
                        let mut config = if capture == Capture::ThreeAxisIsotropic {
                            three.clone()
                        } else {
                            four.clone()
                        };
                        config.sim.material = path.clone();
                        let kind = if capture == Capture::ThreeAxisIsotropic { "3" } else { "4" };
                        let run_path =
                            runs_dir.join(format!("aniso-{kind}axis-r{ratio}-b{budget}.gonio"));
                        let cell = Cell {
                            config,
                            plan,
                            truth,
                            model,
                            validation: &validation,
                            run_path,
                            row,
                        };
                        rt.block_on(measure(cell))
                    }
                };
                let m_y = study.m_x * ratio;
                rows.push(AnisoRow { capture, ratio: *ratio, m_x: study.m_x, m_y, row });
                progress(rows.len(), total, &rows[rows.len() - 1]);
            }
        }
    }
    let crossings = study
        .budgets
        .iter()
        .map(|&b| {
            let c =
                |capture| ratio_crossing(&report::points(&rows, capture, b), study.target_error);
            (b, c(Capture::ThreeAxisIsotropic), c(Capture::FourAxisAnisotropic))
        })
        .collect();
    let mut outcome = AnisoOutcome { rows, crossings, written: Vec::new() };
    outcome.written = report::write_outputs(study, &outcome)?;
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_brdf::{Brdf, CookTorrance};

    #[test]
    fn the_truth_at_ratio_one_is_the_isotropic_material_and_turns_with_the_ratio() {
        let red = Material::preset("red-plastic").unwrap();
        let t1 = truth_at(&red, 0.08, 1.0).unwrap();
        let Material::CookTorrance(c) = red.clone() else { panic!() };
        let iso: Material = CookTorrance { roughness: 0.08, ..c }.into();
        let poses = turned_validation_poses(80.0, 20.0, 45.0);
        for p in &poses {
            let (a, b) = (t1.eval(p.wi(), p.wo()), iso.eval(p.wi(), p.wo()));
            for ch in 0..3 {
                assert!((a[ch] - b[ch]).abs() <= 1e-12 * b[ch].abs(), "{p:?}: {a:?} vs {b:?}");
            }
        }
        let Material::CookTorranceAniso(a8) = truth_at(&red, 0.08, 8.0).unwrap() else { panic!() };
        assert_eq!(a8.roughness, [0.08, 0.64]);
        assert_eq!(
            model_of(Capture::ThreeAxisIsotropic, &t1),
            ModelChoice::Fixed(FitModel::CookTorrance)
        );
        let al = Material::preset("brushed-aluminium").unwrap();
        let c = model_of(Capture::ThreeAxisIsotropic, &al);
        assert_eq!(c, ModelChoice::Fixed(FitModel::CookTorranceConductor));
        assert!(truth_at(&Material::preset("grey-card").unwrap(), 0.08, 2.0).is_none());
    }

    #[test]
    fn the_validation_set_turns_over_the_whole_circle() {
        let base = validation_poses(80.0, 10.0);
        let turned = turned_validation_poses(80.0, 10.0, 15.0);
        assert_eq!(turned.len(), 24 * base.len());
        let phis: std::collections::BTreeSet<i64> =
            turned.iter().map(|p| p.phi_i_deg.round() as i64).collect();
        assert_eq!(phis.len(), 24);
        assert_eq!((phis.first(), phis.last()), (Some(&0), Some(&345)));
        // φd is kept: each turned pose is a base pose rotated about the normal.
        let k = base.len() * 5;
        assert_eq!(turned[k].phi_o_deg - turned[k].phi_i_deg, base[0].phi_o_deg);
    }

    #[test]
    fn four_axis_plans_have_about_the_budget_and_sample_the_azimuths() {
        let (_, four) = rig_pair(&RigConfig::default_rig()).unwrap();
        let (three, _) = rig_pair(&RigConfig::default_rig_four_axes()).unwrap();
        assert_eq!(four, RigConfig::default_rig_four_axes());
        assert_eq!(three, RigConfig::default_rig());
        let planner = Planner::new(&four);
        // The grid family is coarse at small budgets (θ steps of θmax/k): it is held to less.
        let cases = [
            (StrategyKind::Rusinkiewicz, 100u32, 0.7..1.4),
            (StrategyKind::Rusinkiewicz, 300, 0.7..1.4),
            (StrategyKind::Grid, 300, 0.6..1.6),
        ];
        for (kind, budget, within) in cases {
            let spec = four_axis_spec(kind, budget, &planner).unwrap();
            assert!(spec.anisotropic(), "{spec:?}");
            let n = reachable_count(&spec, &planner).unwrap();
            let r = n as f64 / f64::from(budget);
            assert!(within.contains(&r), "{kind:?} {budget}: {n} poses ({spec:?})");
        }
        assert!(four_axis_spec(StrategyKind::Adaptive, 100, &planner).is_err());
    }
}
