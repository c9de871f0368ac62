//! The speed-vs-accuracy study (`gonio tradeoff`, issue 8, DESIGN §8): for each strategy ×
//! budget (× repeat) plan, capture on the in-process simulator under a paused clock, fit, and
//! measure the fit against the truth; then the failure sweep over Beckmann m at one budget.
//! Owns the study's sequencing and its files (CSV, charts, summary.txt); planning, capture, fitting, error
//! metrics and drawing are `plan`, `engine`, `fit`, `accuracy` and `chart`'s.

pub mod aniso;
pub mod budget;
mod cell;
pub mod cells;
pub mod coverage;
pub mod reach;
pub mod report;
pub mod truth;

use std::collections::HashMap;
use std::path::PathBuf;

use gonio_brdf::Material;

pub use budget::spec_for_budget;
pub use reach::{reach_target, roughness_crossing, Reach, RoughnessReach, StrategyReach};
pub use report::{aggregate, Aggregate, ROUGHNESS_HEADER, TRADEOFF_HEADER};
pub use truth::ParamErrors;

use crate::chart::ChartStyle;
use crate::config::RigConfig;
use crate::fit::ModelChoice;
use crate::plan::{Plan, Planner};

/// A strategy the study compares (`--strategies`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StrategyKind {
    Grid,
    Rusinkiewicz,
    Adaptive,
}

impl StrategyKind {
    pub const ALL: [StrategyKind; 3] =
        [StrategyKind::Grid, StrategyKind::Rusinkiewicz, StrategyKind::Adaptive];

    /// The name as the CLI and the CSV spell it.
    pub fn name(self) -> &'static str {
        match self {
            StrategyKind::Grid => "grid",
            StrategyKind::Rusinkiewicz => "rusinkiewicz",
            StrategyKind::Adaptive => "adaptive",
        }
    }
}

impl std::str::FromStr for StrategyKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        StrategyKind::ALL.into_iter().find(|k| k.name() == s.trim()).ok_or_else(|| {
            format!("unknown strategy `{s}`; expected grid, rusinkiewicz or adaptive")
        })
    }
}

/// What went wrong with the study as a whole (a single cell's failure is a row, not this).
#[derive(Debug, thiserror::Error)]
pub enum TradeoffError {
    #[error("{what}: {message}")]
    BadArgument { what: String, message: String },
    #[error("material: {0}")]
    Material(#[from] gonio_brdf::MaterialError),
    #[error("plan: {0}")]
    Plan(#[from] crate::plan::PlanError),
    #[error("chart: {0}")]
    Chart(#[from] crate::chart::ChartError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: writing CSV: {source}")]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
}

/// The study to run. [`Study::new`] gives the defaults.
#[derive(Clone, Debug)]
pub struct Study {
    /// The rig; must be the in-process simulator (`bus.port = "sim"`). `sim.material` and
    /// `sim.seed` are set per run (seed = `sim.seed` + repeat).
    pub config: RigConfig,
    /// The truth: a material preset name or a material file.
    pub material: String,
    pub strategies: Vec<StrategyKind>,
    /// Sample budgets (poses) of the trade-off study.
    pub budgets: Vec<u32>,
    /// Captures per (strategy, budget), each with its own simulator seed.
    pub repeats: u32,
    /// The model to fit; `None` = the truth's family ([`truth::model_for`]).
    pub model: Option<ModelChoice>,
    /// Beckmann m of the failure sweep (empty: no sweep).
    pub roughness: Vec<f64>,
    /// The budget every strategy gets in the failure sweep.
    pub roughness_budget: u32,
    /// Step of the validation set (θi, θo, φd), degrees.
    pub validation_step_deg: f64,
    /// The error whose rig time is reported (5 % = 0.05).
    pub target_error: f64,
    /// Output directory: tradeoff.csv/png, roughness.csv/png, runs/, materials/.
    pub out: PathBuf,
    /// Size of both charts, pixels (width, height).
    pub chart_size: (u32, u32),
}

impl Study {
    /// The default study of `material` into `out`.
    pub fn new(material: &str, out: impl Into<PathBuf>) -> Study {
        Study {
            config: RigConfig::default_rig(),
            material: material.to_string(),
            strategies: StrategyKind::ALL.to_vec(),
            budgets: vec![50, 100, 200, 500, 1000, 2000],
            repeats: 1,
            model: None,
            roughness: vec![0.02, 0.05, 0.1, 0.2, 0.4, 0.8],
            roughness_budget: 200,
            validation_step_deg: 5.0,
            target_error: 0.05,
            out: out.into(),
            chart_size: crate::chart::STUDY_CHART_SIZE,
        }
    }
}

/// A cell's outcome, the `status` column of the CSVs: only `Ok` has an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CellStatus {
    /// Not run yet (a row is never written like this).
    #[default]
    NotRun,
    Ok,
    /// No plan of about the budget (e.g. adaptive: the coarsest grid is over the budget).
    PlanFailed,
    /// The capture did not start or broke off with an error.
    CaptureFailed,
    /// The capture ended before its last pose (aborted, stopped).
    CaptureIncomplete,
    /// The fit failed (too few samples, degenerate data, no start converged).
    FitFailed,
    /// The fit gave a material with no finite error on the validation set.
    NoError,
}

impl CellStatus {
    /// The word in the CSV.
    pub fn name(self) -> &'static str {
        match self {
            CellStatus::NotRun => "not_run",
            CellStatus::Ok => "ok",
            CellStatus::PlanFailed => "plan_failed",
            CellStatus::CaptureFailed => "capture_failed",
            CellStatus::CaptureIncomplete => "capture_incomplete",
            CellStatus::FitFailed => "fit_failed",
            CellStatus::NoError => "no_error",
        }
    }
}

/// One run of the study: a row of tradeoff.csv or roughness.csv.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct StudyRow {
    pub strategy: String,
    pub budget: u32,
    /// The sweep's Beckmann m (roughness.csv); `None` in the trade-off study.
    pub roughness: Option<f64>,
    pub repeat: u32,
    /// Poses measured.
    pub poses: usize,
    /// Simulated rig time of the capture (calibration included), seconds.
    pub rig_s: f64,
    /// Wall time of capture + fit + error, seconds.
    pub wall_s: f64,
    /// RMS relative error of the fitted f·cos θi against the truth on the validation set.
    pub rms_error: Option<f64>,
    /// RMS relative error of the measured samples against the truth at their actual angles.
    pub sample_rms_error: Option<f64>,
    pub params: ParamErrors,
    /// The model fitted (or asked for, when the fit failed).
    pub fit_model: String,
    /// The outcome in one word; `Ok` exactly when `rms_error` is set.
    pub status: CellStatus,
    /// "ok", or why this row has no fit ("fit failed: …", "capture failed: …", "plan failed: …").
    pub fit_status: String,
}

/// Progress of a study: the row just finished, `index` (1-based) of `total`.
pub struct Progress<'a> {
    pub index: usize,
    pub total: usize,
    pub row: &'a StudyRow,
}

/// What a study produced.
#[derive(Clone, Debug)]
pub struct StudyOutcome {
    pub tradeoff: Vec<StudyRow>,
    pub roughness: Vec<StudyRow>,
    /// The trade-off rows per (strategy, budget) over repeats.
    pub summary: Vec<Aggregate>,
    /// Per strategy (in `--strategies` order): the smallest measured rig time with an error at
    /// or below `target_error`, and where the roughness sweep's error crosses it.
    pub reach: Vec<(String, StrategyReach)>,
    /// Why the roughness sweep did not run, if it did not.
    pub roughness_skipped: Option<String>,
    pub written: Vec<PathBuf>,
}

fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> TradeoffError + '_ {
    move |source| TradeoffError::Io { path: path.to_path_buf(), source }
}

/// A planned cell of the study, before it runs.
struct Job {
    kind: StrategyKind,
    budget: u32,
    roughness: Option<f64>,
    repeat: u32,
    /// Index into the study's material list (0: the truth itself; k: roughness k − 1).
    material: usize,
    run_name: String,
}

/// Checks the study's arguments before anything runs.
fn validate(study: &Study) -> Result<(), TradeoffError> {
    let bad = |what: &str, message: String| {
        Err(TradeoffError::BadArgument { what: what.into(), message })
    };
    if study.config.bus.port != "sim" {
        return bad(
            "config",
            format!(
                "the study captures on the in-process simulator; bus.port is {:?}, not \"sim\"",
                study.config.bus.port
            ),
        );
    }
    if study.strategies.is_empty() {
        return bad("--strategies", "name at least one strategy".into());
    }
    if study.budgets.is_empty() || study.budgets.contains(&0) {
        return bad("--budgets", "give one or more budgets of at least 1 pose".into());
    }
    if study.repeats == 0 {
        return bad("--repeats", "must be at least 1".into());
    }
    if let Some(m) = study.roughness.iter().find(|m| !(m.is_finite() && (1e-3..=1.0).contains(*m)))
    {
        return bad("--roughness", format!("{m} is outside Beckmann m's range [0.001, 1]"));
    }
    if !(study.target_error > 0.0 && study.target_error.is_finite()) {
        return bad("--target", format!("must be a positive fraction, got {}", study.target_error));
    }
    let (w, h) = study.chart_size;
    let side = crate::chart::MIN_SIDE..=crate::chart::MAX_SIDE;
    if !side.contains(&w) || !side.contains(&h) {
        return bad(
            "--size",
            format!(
                "{w}×{h} px is outside {}…{} per side",
                crate::chart::MIN_SIDE,
                crate::chart::MAX_SIDE
            ),
        );
    }
    if !(study.validation_step_deg >= 0.5 && study.validation_step_deg <= 45.0) {
        return bad(
            "validation step",
            format!("{}° is outside 0.5…45°", study.validation_step_deg),
        );
    }
    Ok(())
}

/// The runtime every capture of the study shares: current-thread, clock paused, so rig time
/// runs as fast as the machine allows and the results are deterministic.
fn paused_runtime() -> Result<tokio::runtime::Runtime, TradeoffError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .map_err(|source| TradeoffError::Io { path: PathBuf::from("(tokio runtime)"), source })
}

/// Runs the study, reporting each finished row to `progress`, and writes its files.
pub fn run(
    study: &Study,
    progress: &mut dyn FnMut(&Progress<'_>),
) -> Result<StudyOutcome, TradeoffError> {
    validate(study)?;
    let truth = Material::resolve(&study.material)?;
    let model = study.model.unwrap_or_else(|| truth::model_for(&truth));
    let runs_dir = study.out.join("runs");
    std::fs::create_dir_all(&runs_dir).map_err(io_err(&runs_dir))?;

    // Materials: the truth, then its roughness copies (written as files the simulator mounts).
    let mut materials: Vec<(String, Material)> = vec![(study.material.clone(), truth.clone())];
    let mut roughness_skipped = None;
    if !study.roughness.is_empty() {
        if truth::with_roughness(&truth, 0.1).is_none() {
            roughness_skipped =
                Some(format!("a {} material has no roughness to sweep", truth.model_name()));
        } else {
            let dir = study.out.join("materials");
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            for &m in &study.roughness {
                // ok: checked above that the truth has a roughness
                let copy = truth::with_roughness(&truth, m).expect("microfacet truth");
                let path = dir.join(format!("m{m}.toml"));
                std::fs::write(&path, copy.to_toml_string()?).map_err(io_err(&path))?;
                materials.push((path.display().to_string(), copy));
            }
        }
    }

    let mut jobs = Vec::new();
    for &kind in &study.strategies {
        for &budget in &study.budgets {
            for repeat in 0..study.repeats {
                let run_name = format!("{}-b{budget}-r{repeat}.gonio", kind.name());
                jobs.push(Job { kind, budget, roughness: None, repeat, material: 0, run_name });
            }
        }
    }
    for (k, &m) in study.roughness.iter().enumerate().take(materials.len().saturating_sub(1)) {
        for &kind in &study.strategies {
            let budget = study.roughness_budget;
            let run_name = format!("roughness-{}-m{m}-b{budget}.gonio", kind.name());
            jobs.push(Job {
                kind,
                budget,
                roughness: Some(m),
                repeat: 0,
                material: k + 1,
                run_name,
            });
        }
    }

    let planner = Planner::new(&study.config);
    let mut plans: HashMap<(StrategyKind, u32), Result<Plan, String>> = HashMap::new();
    let validation =
        crate::accuracy::validation_poses(study.config.max_theta_deg, study.validation_step_deg);
    let rt = paused_runtime()?;
    let total = jobs.len();
    let (mut tradeoff, mut roughness) = (Vec::new(), Vec::new());
    for (i, job) in jobs.iter().enumerate() {
        let plan = plans.entry((job.kind, job.budget)).or_insert_with(|| {
            spec_for_budget(job.kind, job.budget, &planner)
                .and_then(|spec| Ok(planner.plan(&spec)?))
                .map_err(|e| e.to_string())
        });
        let (spec_string, truth_m) = &materials[job.material];
        let mut row = StudyRow {
            strategy: job.kind.name().to_string(),
            budget: job.budget,
            roughness: job.roughness,
            repeat: job.repeat,
            fit_model: model_name(model),
            ..StudyRow::default()
        };
        let row = match plan {
            Err(e) => {
                row.status = CellStatus::PlanFailed;
                row.fit_status = format!("plan failed: {e}");
                row
            }
            Ok(plan) => {
                let mut config = study.config.clone();
                config.sim.material = spec_string.clone();
                config.sim.seed = study.config.sim.seed.wrapping_add(job.repeat as u64);
                let c = cell::Cell {
                    config,
                    plan,
                    truth: truth_m,
                    model,
                    validation: &validation,
                    run_path: runs_dir.join(&job.run_name),
                    row,
                };
                rt.block_on(cell::measure(c))
            }
        };
        progress(&Progress { index: i + 1, total, row: &row });
        if job.roughness.is_some() {
            roughness.push(row)
        } else {
            tradeoff.push(row)
        }
    }

    let summary = aggregate(&tradeoff);
    let sweep = aggregate(&roughness);
    let target = study.target_error;
    let reach: Vec<(String, StrategyReach)> = study
        .strategies
        .iter()
        .map(|k| {
            let budget = reach_target(&summary, k.name(), target);
            let roughness = (!roughness.is_empty())
                .then(|| (study.roughness_budget, roughness_crossing(&sweep, k.name(), target)));
            (k.name().to_string(), StrategyReach { budget, roughness })
        })
        .collect();
    // Colours by strategy name: the same in both charts and in every study.
    let palette = StrategyKind::ALL.map(StrategyKind::name);
    let charts = ChartStyle { size: study.chart_size, palette: &palette, target: Some(target) };
    let mut written = report::write_outputs(&study.out, &tradeoff, &roughness, &summary, charts)?;
    let failed: Vec<&StudyRow> =
        tradeoff.iter().chain(&roughness).filter(|r| r.status != CellStatus::Ok).collect();
    let text = report::SummaryText {
        material: &study.material,
        validation_step_deg: study.validation_step_deg,
        repeats: study.repeats,
        target,
        summary: &summary,
        reach: &reach,
        roughness: &roughness,
        roughness_budget: study.roughness_budget,
        failed: &failed,
    };
    let path = study.out.join("summary.txt");
    std::fs::write(&path, text.to_string()).map_err(io_err(&path))?;
    written.push(path);
    Ok(StudyOutcome { tradeoff, roughness, summary, reach, roughness_skipped, written })
}

fn model_name(m: ModelChoice) -> String {
    match m {
        ModelChoice::Fixed(f) => f.name().to_string(),
        ModelChoice::Auto => "auto".into(),
    }
}
