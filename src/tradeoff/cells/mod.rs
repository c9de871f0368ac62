//! The cells study (issue 19, `gonio tradeoff --cells 1,4,8`): per material, strategy, cells per
//! side and budget, capture on the in-process simulator, fill a MERL table from the samples (no
//! fit) and score that table against the truth on the validation set (`metric`: the rule, a
//! hole counting 1); then the rig time each (strategy, cells) needs to reach the target error
//! and the gain of N cells over one at equal table error. Owns that sequence; capture is
//! `cell::capture_run`'s, binning `export::merl_out`'s, the files `report`'s.

mod metric;
mod report;

use std::path::PathBuf;

use gonio_brdf::Material;

use super::{budget::spec_for_budget, cell::capture_run, io_err, paused_runtime};
use super::{StrategyKind, TradeoffError};
use crate::accuracy::sample_error;
use crate::config::RigConfig;
use crate::export::{merl_from_samples, MerlBinning};
use crate::plan::Planner;

pub use metric::{median_relative_error, table_score, validation_set, NearestBins, TableScore};
pub use report::summary_text;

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
    /// Budgets in poses.
    pub budgets: Vec<u32>,
    /// Poses of the validation set ([`validation_set`]).
    pub validation_poses: usize,
    /// The table error whose rig time is reported (1 % = 0.01).
    pub target_error: f64,
    /// Bins a table's empty bin borrows from when it is built (`MerlBinning::radius`); 0: the
    /// table holds only what was measured, and the reader fills its holes (`metric`).
    pub neighbour_radius: u32,
    pub out: PathBuf,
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
            validation_poses: VALIDATION_POSES,
            target_error: 0.01,
            neighbour_radius: 0,
            out: out.into(),
            chart_size: crate::chart::STUDY_CHART_SIZE,
        }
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
    pub strategy: String,
    pub cells: u32,
    pub budget: u32,
    /// Poses measured and samples they gave (poses × cells²).
    pub poses: usize,
    pub samples: usize,
    pub rig_s: f64,
    pub wall_s: f64,
    /// RMS relative error of the measured table (MERL bins from the samples, no fit) on the
    /// validation set, a hole counting 1 ([`TableScore::error`]).
    pub table_error: Option<f64>,
    /// The whole score: coverage, the error on covered poses, holes read from the nearest bin.
    pub score: TableScore,
    /// MERL bins holding samples of their own.
    pub bins: usize,
    /// Unflagged samples against the truth at their angles: median relative error and the
    /// share within 3 σ_total.
    pub median_error: f64,
    pub within_3_sigma: f64,
    /// "ok" or what failed.
    pub status: String,
}

/// The rig time to reach the target error per (material, strategy, cells).
#[derive(Clone, Debug, PartialEq)]
pub struct CellsReach {
    pub material: String,
    pub strategy: String,
    pub cells: u32,
    /// Rig seconds at which the table error falls to the target (log-log interpolation between
    /// budgets), `None` when no budget reached it.
    pub rig_s: Option<f64>,
    /// The smallest table error any budget gave.
    pub best_error: Option<f64>,
}

/// What the study produced.
#[derive(Clone, Debug)]
pub struct CellsOutcome {
    pub rows: Vec<CellsRow>,
    pub reach: Vec<CellsReach>,
    pub written: Vec<PathBuf>,
}

/// Rig time at which `points` (rig s, error), in budget order, first reach `target`:
/// log-log interpolation between the last point above and the first at or below it.
pub fn rig_time_to(points: &[(f64, f64)], target: f64) -> Option<f64> {
    let ok: Vec<(f64, f64)> =
        points.iter().copied().filter(|(t, e)| *t > 0.0 && *e > 0.0 && e.is_finite()).collect();
    let k = ok.iter().position(|&(_, e)| e <= target)?;
    if k == 0 {
        return Some(ok[0].0);
    }
    let ((t0, e0), (t1, e1)) = (ok[k - 1], ok[k]);
    let f = (target.ln() - e0.ln()) / (e1.ln() - e0.ln());
    Some((t0.ln() + f * (t1.ln() - t0.ln())).exp())
}

/// Runs the study, reporting each finished row, and writes cells.csv, cells.png, cells.txt.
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
    let runs = study.out.join("runs");
    std::fs::create_dir_all(&runs).map_err(io_err(&runs))?;
    let mut truths: Vec<(String, String, Material)> = Vec::new();
    for name in &study.materials {
        if name == GLOSSY {
            let base = Material::resolve("red-plastic")?;
            // ok: red-plastic is a microfacet material
            let m = super::truth::with_roughness(&base, 0.1).expect("red-plastic has a roughness");
            let dir = study.out.join("materials");
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            let path = dir.join("glossy.toml");
            std::fs::write(&path, m.to_toml_string()?).map_err(io_err(&path))?;
            truths.push((name.clone(), path.display().to_string(), m));
        } else {
            truths.push((name.clone(), name.clone(), Material::resolve(name)?));
        }
    }
    let planner = Planner::new(&study.config);
    let validation = validation_set(&planner, study.validation_poses);
    let rt = paused_runtime()?;
    let total = truths.len() * study.strategies.len() * study.cells.len() * study.budgets.len();
    let mut rows = Vec::with_capacity(total);
    for (name, spec, truth) in &truths {
        for &kind in &study.strategies {
            for &budget in &study.budgets {
                let plan = spec_for_budget(kind, budget, &planner)
                    .and_then(|s| Ok(planner.plan(&s)?))
                    .map_err(|e| e.to_string());
                for &n in &study.cells {
                    let mut row = CellsRow {
                        material: name.clone(),
                        strategy: kind.name().into(),
                        cells: n,
                        budget,
                        ..CellsRow::default()
                    };
                    let t0 = std::time::Instant::now();
                    match &plan {
                        Err(e) => row.status = format!("plan failed: {e}"),
                        Ok(plan) => {
                            let mut config = study.config.clone();
                            config.sim.material = spec.clone();
                            config.measure.cells = n;
                            let path =
                                runs.join(format!("{name}-{}-c{n}-b{budget}.gonio", kind.name()));
                            match rt.block_on(capture_run(&config, plan, &path, name.clone())) {
                                Err(e) => row.status = format!("capture failed: {e}"),
                                Ok((summary, samples)) => {
                                    let binning = MerlBinning { radius: study.neighbour_radius };
                                    let (table, fill) = merl_from_samples(&samples, binning);
                                    let score = table_score(&table, truth, &validation);
                                    row.poses = summary.done;
                                    row.samples = samples.len();
                                    row.rig_s = summary.rig_time_s;
                                    row.table_error =
                                        score.error.is_finite().then_some(score.error);
                                    row.score = score;
                                    row.bins = fill.bins_with_samples;
                                    row.median_error = median_relative_error(&samples, truth);
                                    row.within_3_sigma =
                                        sample_error(&samples, truth).within_3_sigma;
                                    row.status = "ok".into();
                                }
                            }
                        }
                    }
                    row.wall_s = t0.elapsed().as_secs_f64();
                    rows.push(row);
                    progress(rows.len(), total, &rows[rows.len() - 1]);
                }
            }
        }
    }
    let reach = reach_of(study, &rows);
    let written = report::write(study, &rows, &reach)?;
    Ok(CellsOutcome { rows, reach, written })
}

/// [`CellsReach`] of every (material, strategy, cells) in study order.
fn reach_of(study: &CellsStudy, rows: &[CellsRow]) -> Vec<CellsReach> {
    let mut out = Vec::new();
    for name in &study.materials {
        for kind in &study.strategies {
            for &n in &study.cells {
                let points: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| &r.material == name && r.strategy == kind.name() && r.cells == n)
                    .filter_map(|r| Some((r.rig_s, r.table_error?)))
                    .collect();
                out.push(CellsReach {
                    material: name.clone(),
                    strategy: kind.name().into(),
                    cells: n,
                    rig_s: rig_time_to(&points, study.target_error),
                    best_error: points.iter().map(|p| p.1).min_by(f64::total_cmp),
                });
            }
        }
    }
    out
}

/// The gain of `n` cells over one for (material, strategy): rig time at one cell over rig time
/// at `n` for the same table error — at the target when both reach it, else at the smallest
/// error both reach (the larger of their best errors). (error level, gain).
pub fn gain(
    rows: &[CellsRow],
    material: &str,
    strategy: &str,
    n: u32,
    target: f64,
) -> Option<(f64, f64)> {
    let points = |c: u32| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|r| r.material == material && r.strategy == strategy && r.cells == c)
            .filter_map(|r| Some((r.rig_s, r.table_error?)))
            .collect()
    };
    let (one, many) = (points(1), points(n));
    let best = |p: &[(f64, f64)]| p.iter().map(|x| x.1).min_by(f64::total_cmp);
    let level = best(&one)?.max(best(&many)?).max(target);
    Some((level, rig_time_to(&one, level)? / rig_time_to(&many, level)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_time_to_a_target_interpolates_log_log_between_budgets() {
        // Error ∝ t^(−1/2): 10 % at 100 s, 5 % at 400 s; 7.07 % is reached at 200 s.
        let pts = [(100.0, 0.1), (400.0, 0.05), (1600.0, 0.025)];
        let t = rig_time_to(&pts, 0.1 / 2f64.sqrt()).unwrap();
        assert!((t / 200.0 - 1.0).abs() < 1e-12, "{t}");
        assert_eq!(rig_time_to(&pts, 0.2), Some(100.0));
        assert_eq!(rig_time_to(&pts, 0.01), None);
        // Four times less rig time for the same error: a gain of 4.
        let row = |cells, rig_s, e| CellsRow {
            material: "m".into(),
            strategy: "grid".into(),
            cells,
            rig_s,
            table_error: Some(e),
            ..CellsRow::default()
        };
        let rows: Vec<CellsRow> = pts
            .iter()
            .map(|&(t, e)| row(1, t, e))
            .chain(pts.iter().map(|&(t, e)| row(8, t / 4.0, e)))
            .collect();
        let (level, g) = gain(&rows, "m", "grid", 8, 0.03).unwrap();
        assert!((level - 0.03).abs() < 1e-15 && (g - 4.0).abs() < 1e-9, "{level} {g}");
    }
}
