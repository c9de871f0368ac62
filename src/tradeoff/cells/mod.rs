//! The cells study (issue 19, `gonio tradeoff --cells 1,4,8`): per material, rig geometry,
//! strategy, cells per side and budget, capture on the simulator, make a MERL table of the
//! samples (no fit) — binned, resampled to the bin centres, or both ([`TableKind`]) — and
//! score it (`metric`). Owns that sequence and the budgets per cells count; the reach and
//! gains are `series`', the bounds `bound`'s, the files `report`'s, the capture
//! `cell::capture_run`'s, reusing a kept run file `kept`'s.

mod bound;
mod budgets;
mod kept;
mod metric;
mod report;
mod series;

use std::path::PathBuf;

use gonio_brdf::{Material, PatchGeometry, PatchWeight};

use super::{budget::spec_for_budget, io_err, paused_runtime};
use super::{StrategyKind, TradeoffError};
use crate::accuracy::sample_error;
use crate::config::RigConfig;
use crate::export::{merl_table, MerlBinning, MerlMethod, Resampling};
use crate::plan::Planner;

pub use bound::{coverage_needed, extrapolated_poses, resolution_floor, Bound, LEVELS};
pub use budgets::CellsBudgets;
pub use kept::{kept_run, Captured, RunSource};
pub use metric::{median_relative_error, table_score, validation_set, NearestBins, TableScore};
pub use report::{header_text, row_text, summary_text};
pub use series::{gain, gain_at, rig_time_to, series_of, CellsReach, Gain, Series};

/// A rig geometry the study compares: the patch edge and the camera's distance (the config's
/// `sample.size_mm` and `camera.distance_mm`; everything else is the study's `config`). The
/// physics is the simulator's and the cells' as for any config.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RigGeometry {
    pub sample_mm: f64,
    pub camera_mm: f64,
}

impl RigGeometry {
    /// The geometry `config` states.
    pub fn of(config: &RigConfig) -> RigGeometry {
        RigGeometry { sample_mm: config.sample.size_mm, camera_mm: config.camera.distance_mm }
    }

    /// `config` with this geometry.
    pub fn apply(&self, config: &RigConfig) -> RigConfig {
        let mut c = config.clone();
        c.sample.size_mm = self.sample_mm;
        c.camera.distance_mm = self.camera_mm;
        c
    }

    /// "20 mm @ 400 mm": patch edge at camera distance.
    pub fn label(&self) -> String {
        format!("{} mm @ {} mm", self.sample_mm, self.camera_mm)
    }

    /// "s20-c400", for file names.
    pub fn tag(&self) -> String {
        format!("s{}-c{}", self.sample_mm, self.camera_mm)
    }
}

/// How the study makes a capture's table from its samples (`--cells-table`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum TableKind {
    /// Each bin the mean of the samples in it (`export::merl_from_samples`).
    Binned,
    /// Each bin the value at its centre from the samples near it (`export::resample`).
    #[default]
    Resampled,
}

impl TableKind {
    pub fn name(self) -> &'static str {
        match self {
            TableKind::Binned => "binned",
            TableKind::Resampled => "resampled",
        }
    }
}

/// The study to run; [`CellsStudy::new`] gives the defaults.
#[derive(Clone, Debug)]
pub struct CellsStudy {
    /// The rig (port `sim`); `measure.cells`, `sim.material` are set per run.
    pub config: RigConfig,
    /// Truths: material presets or files.
    pub materials: Vec<String>,
    pub strategies: Vec<StrategyKind>,
    /// Cells per side compared (1 = one sample per pose).
    pub cells: Vec<u32>,
    /// Budgets in poses, of every cells count `cells_budgets` does not name.
    pub budgets: Vec<u32>,
    /// Budgets of named cells counts, of one strategy or all (`--cells-budgets
    /// adaptive:1=10000,20000`), [`CellsStudy::budgets_of`].
    pub cells_budgets: Vec<CellsBudgets>,
    /// Patch edges and camera distances compared, mm (every pair of the two; empty: the
    /// config's), [`CellsStudy::rigs`].
    pub sample_mm: Vec<f64>,
    pub camera_mm: Vec<f64>,
    /// Poses of the validation set ([`validation_set`]).
    pub validation_poses: usize,
    /// The table error whose rig time is reported (1 % = 0.01).
    pub target_error: f64,
    /// Bins a table's empty bin borrows from when it is built (`MerlBinning::radius`); 0: the
    /// table holds only what was measured, and the reader fills its holes (`metric`).
    pub neighbour_radius: u32,
    /// The tables made of each capture, each scored (a row per capture and table).
    pub tables: Vec<TableKind>,
    /// How a resampled table is made.
    pub resampling: Resampling,
    pub out: PathBuf,
    /// Keep each capture's run file under `out/runs` (a 3,000-pose run at 8 cells holds
    /// 192,000 samples, about 100 MB); false: each is removed once scored.
    pub keep_runs: bool,
    pub chart_size: (u32, u32),
}

impl CellsStudy {
    /// The study: a glossy plastic (m 0.1) and red-plastic, grid and adaptive, 1, 4 and
    /// 8 cells per side, into `out`.
    pub fn new(out: impl Into<PathBuf>) -> CellsStudy {
        CellsStudy {
            config: RigConfig::default_rig(),
            materials: vec![GLOSSY.into(), "red-plastic".into()],
            strategies: vec![StrategyKind::Grid, StrategyKind::Adaptive],
            cells: vec![1, 4, 8],
            budgets: vec![100, 300, 1000, 3000],
            cells_budgets: Vec::new(),
            sample_mm: Vec::new(),
            camera_mm: Vec::new(),
            validation_poses: VALIDATION_POSES,
            target_error: 0.01,
            neighbour_radius: 0,
            tables: vec![TableKind::Binned, TableKind::Resampled],
            resampling: Resampling::default(),
            out: out.into(),
            keep_runs: true,
            chart_size: crate::chart::STUDY_CHART_SIZE,
        }
    }

    /// The rig geometries compared: every (patch edge, camera distance) pair of `sample_mm` ×
    /// `camera_mm`, an empty list standing for the config's value.
    pub fn rigs(&self) -> Vec<RigGeometry> {
        let base = RigGeometry::of(&self.config);
        let or_base = |v: &[f64], b: f64| if v.is_empty() { vec![b] } else { v.to_vec() };
        let cameras = or_base(&self.camera_mm, base.camera_mm);
        or_base(&self.sample_mm, base.sample_mm)
            .into_iter()
            .flat_map(|s| cameras.iter().map(move |&c| RigGeometry { sample_mm: s, camera_mm: c }))
            .collect()
    }
}

/// Poses of the default validation set: about as many as the 5° lattice of the fit study has
/// within the default rig's reach (9,170).
pub const VALIDATION_POSES: usize = 8192;

/// The study's glossy plastic: red-plastic's colours at Beckmann m = 0.1 (written to
/// `materials/glossy.toml` in the study's directory).
pub const GLOSSY: &str = "glossy";

/// One capture of the study.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct CellsRow {
    pub material: String,
    pub rig: RigGeometry,
    pub strategy: String,
    /// How the table was made (`TableKind::name`).
    pub table: String,
    pub cells: u32,
    pub budget: u32,
    /// Poses measured and samples they gave (poses × cells²).
    pub poses: usize,
    pub samples: usize,
    pub rig_s: f64,
    pub wall_s: f64,
    /// Captured now or a kept run file rescored ([`RunSource`]).
    pub run: RunSource,
    /// RMS relative error of the measured table (MERL bins from the samples, no fit) on the
    /// validation set, a hole counting 1 ([`TableScore::error`]).
    pub table_error: Option<f64>,
    /// The whole score: coverage, the error on covered poses, holes read from the nearest bin.
    pub score: TableScore,
    /// MERL bins holding data (binned: those holding samples of their own).
    pub bins: usize,
    /// Unflagged samples against the truth at their angles: median relative error and the
    /// share within 3 σ_total.
    pub median_error: f64,
    pub within_3_sigma: f64,
    /// "ok" or what failed.
    pub status: String,
}

/// What the study produced.
#[derive(Clone, Debug)]
pub struct CellsOutcome {
    pub rows: Vec<CellsRow>,
    pub reach: Vec<CellsReach>,
    /// Per material: the error of a table holding the truth in every bin
    /// ([`resolution_floor`]), the least any capture's table can score.
    pub floors: Vec<(String, f64)>,
    /// Per series and cells: what bounds its error ([`Bound`]).
    pub bounds: Vec<Bound>,
    pub written: Vec<PathBuf>,
}

/// The study's rigs as configs, each checked: the config's own rules and a patch that fits
/// between the light and the camera.
fn rig_configs(study: &CellsStudy) -> Result<Vec<(RigGeometry, RigConfig)>, TradeoffError> {
    let mut out = Vec::new();
    for rig in study.rigs() {
        let config = rig.apply(&study.config);
        let bad = |message: String| TradeoffError::BadArgument {
            what: format!("rig {}", rig.label()),
            message,
        };
        config.validate().map_err(|e| bad(e.to_string()))?;
        PatchGeometry::new(
            rig.sample_mm,
            config.light.distance_mm,
            rig.camera_mm,
            PatchWeight::Mean,
        )
        .map_err(|e| bad(e.to_string()))?;
        out.push((rig, config));
    }
    Ok(out)
}

/// The study's truths: (name, the `sim.material` spec, the material, whether gonio's code
/// defines it: a preset or the study's glossy).
fn truths(study: &CellsStudy) -> Result<Vec<(String, String, Material, bool)>, TradeoffError> {
    let mut truths = Vec::new();
    for name in &study.materials {
        if name == GLOSSY {
            let base = Material::resolve("red-plastic")?;
            // ok: red-plastic is a microfacet material
            let m = super::truth::with_roughness(&base, 0.1).expect("red-plastic has a roughness");
            let dir = study.out.join("materials");
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            let path = dir.join("glossy.toml");
            // Written only when it changes, so a kept run of it is not newer than the file.
            let text = m.to_toml_string()?;
            if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
                std::fs::write(&path, text).map_err(io_err(&path))?;
            }
            truths.push((name.clone(), path.display().to_string(), m, true));
        } else {
            let preset = Material::preset_names().contains(&name.as_str());
            truths.push((name.clone(), name.clone(), Material::resolve(name)?, preset));
        }
    }
    Ok(truths)
}

/// Runs the study, reporting each finished row, and writes cells.csv, the charts and cells.txt.
pub fn run(
    study: &CellsStudy,
    progress: &mut dyn FnMut(usize, usize, &CellsRow),
) -> Result<CellsOutcome, TradeoffError> {
    if study.config.bus.port != "sim" {
        return Err(TradeoffError::BadArgument {
            what: "config".into(),
            message: "the cells study captures on the in-process simulator (bus.port = \"sim\")"
                .into(),
        });
    }
    if let Some(&n) = study.cells.iter().find(|&&n| !(1..=crate::config::MAX_CELLS).contains(&n)) {
        return Err(TradeoffError::BadArgument {
            what: "--cells".into(),
            message: format!("{n} is outside 1…{}", crate::config::MAX_CELLS),
        });
    }
    budgets::check(study)?;
    let rigs = rig_configs(study)?;
    let runs = study.out.join("runs");
    std::fs::create_dir_all(&runs).map_err(io_err(&runs))?;
    let truths = truths(study)?;
    // One validation set for every rig: the geometries differ in lengths, not in the angles
    // the arms reach.
    let validation = validation_set(&Planner::new(&study.config), study.validation_poses);
    let rt = paused_runtime()?;
    if study.tables.is_empty() {
        return Err(TradeoffError::BadArgument {
            what: "--cells-table".into(),
            message: "no table to score (binned, resampled)".into(),
        });
    }
    study
        .resampling
        .check()
        .map_err(|message| TradeoffError::BadArgument { what: "resampling".into(), message })?;
    let total = truths.len() * rigs.len() * study.captures() * study.tables.len();
    let mut rows = Vec::with_capacity(total);
    let mut floors = Vec::with_capacity(truths.len());
    for (name, spec, truth, built_in) in &truths {
        floors.push((name.clone(), resolution_floor(truth, &validation)));
        for (rig, rig_config) in &rigs {
            let planner = Planner::new(rig_config);
            for &kind in &study.strategies {
                for budget in study.budgets_of_strategy(kind) {
                    let plan = spec_for_budget(kind, budget, &planner)
                        .and_then(|s| Ok(planner.plan(&s)?))
                        .map_err(|e| e.to_string());
                    for &n in
                        study.cells.iter().filter(|&&n| study.budgets_of(kind, n).contains(&budget))
                    {
                        let row = CellsRow {
                            material: name.clone(),
                            rig: *rig,
                            strategy: kind.name().into(),
                            cells: n,
                            budget,
                            ..CellsRow::default()
                        };
                        let t0 = std::time::Instant::now();
                        let done = match &plan {
                            Err(e) => failed(study, &row, format!("plan failed: {e}")),
                            Ok(plan) => {
                                let mut config = rig_config.clone();
                                config.sim.material = spec.clone();
                                config.measure.cells = n;
                                // A material file's path names the run by its characters
                                // ("/" and the like as "_"), inside `runs`.
                                let file = format!(
                                    "{}-{}-{}-c{n}-b{budget}.gonio",
                                    file_safe(name),
                                    rig.tag(),
                                    kind.name()
                                );
                                let path = runs.join(file);
                                let (captured, source) = kept::capture_or_keep(
                                    &rt,
                                    &config,
                                    plan,
                                    &path,
                                    (name, *built_in),
                                );
                                let row = CellsRow { run: source, ..row };
                                let mut done = score(&row, captured, truth, &validation, study);
                                if !study.keep_runs {
                                    if let Err(e) = crate::store::remove_run_files(&path) {
                                        for r in &mut done {
                                            r.status =
                                                format!("{} (run not removed: {e})", r.status);
                                        }
                                    }
                                }
                                done
                            }
                        };
                        let wall_s = t0.elapsed().as_secs_f64();
                        for mut r in done {
                            r.wall_s = wall_s;
                            rows.push(r);
                            progress(rows.len(), total, &rows[rows.len() - 1]);
                        }
                    }
                }
            }
        }
    }
    let reach = series::reach_of(study, &rows);
    let bounds = bound::bounds(study, &rows);
    let mut outcome = CellsOutcome { rows, reach, floors, bounds, written: Vec::new() };
    outcome.written = report::write(study, &outcome)?;
    Ok(outcome)
}

/// `name` with every character but ASCII letters, digits, `.`, `-` and `_` as `_`: one file
/// name, whatever path it spells.
fn file_safe(name: &str) -> String {
    let keep = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_');
    name.chars().map(|c| if keep(c) { c } else { '_' }).collect()
}

/// `row` once per table of the study, with the status `why`.
fn failed(study: &CellsStudy, row: &CellsRow, why: String) -> Vec<CellsRow> {
    study
        .tables
        .iter()
        .map(|t| CellsRow { table: t.name().into(), status: why.clone(), ..row.clone() })
        .collect()
}

/// `row` completed from a capture's outcome once per table of the study: the table's score
/// and the samples against the truth.
fn score(
    row: &CellsRow,
    captured: Result<Captured, String>,
    truth: &Material,
    validation: &[crate::pose::Pose],
    study: &CellsStudy,
) -> Vec<CellsRow> {
    let Captured { poses, rig_s, samples } = match captured {
        Err(e) => return failed(study, row, format!("capture failed: {e}")),
        Ok(x) => x,
    };
    let median_error = median_relative_error(&samples, truth);
    let within_3_sigma = sample_error(&samples, truth).within_3_sigma;
    study
        .tables
        .iter()
        .map(|&kind| {
            let method = match kind {
                TableKind::Binned => {
                    MerlMethod::Binned(MerlBinning { radius: study.neighbour_radius })
                }
                TableKind::Resampled => MerlMethod::Resampled(study.resampling),
            };
            let (table, fill, _) = merl_table(&samples, method);
            let score = table_score(&table, truth, validation);
            CellsRow {
                table: kind.name().into(),
                poses,
                samples: samples.len(),
                rig_s,
                table_error: score.error.is_finite().then_some(score.error),
                score,
                bins: match kind {
                    TableKind::Binned => fill.bins_with_samples,
                    TableKind::Resampled => fill.filled_bins,
                },
                median_error,
                within_3_sigma,
                status: "ok".into(),
                ..row.clone()
            }
        })
        .collect()
}
