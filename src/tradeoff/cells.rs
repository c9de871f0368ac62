//! The cells study (issue 19, `gonio tradeoff --cells 1,4,8`): per material, strategy, cells per
//! side and budget, capture on the in-process simulator, fill a MERL table from the samples (no
//! fit) and measure that table against the truth on the validation set; then the rig time each
//! (strategy, cells) needs to reach the target error. Owns that sequence and its files; capture
//! is `cell::capture_run`'s, binning `export::merl_out`'s, drawing `chart`'s.

use std::path::PathBuf;

use glam::DVec3;
use gonio_brdf::{Brdf, Material, MeasuredTable};

use super::{budget::spec_for_budget, cell::capture_run, io_err, paused_runtime};
use super::{StrategyKind, TradeoffError};
use crate::accuracy::{rms_relative_error, sample_error, validation_poses};
use crate::chart::{tradeoff_chart_styled, ChartStyle, TradeoffRow};
use crate::config::RigConfig;
use crate::export::{merl_from_samples, MerlBinning};
use crate::plan::Planner;
use crate::pose::Pose;
use crate::sample::Sample;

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
    /// Step of the validation set (θi, θo, φd), degrees.
    pub validation_step_deg: f64,
    /// The table error whose rig time is reported (1 % = 0.01).
    pub target_error: f64,
    /// Bins a table's empty bin may borrow from (`MerlBinning::radius`).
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
            budgets: vec![100, 200, 500, 1000, 2000],
            validation_step_deg: 5.0,
            target_error: 0.01,
            neighbour_radius: 2,
            out: out.into(),
            chart_size: crate::chart::STUDY_CHART_SIZE,
        }
    }
}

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
    /// validation set ([`table_error`]: a validation pose without data counts as error 1).
    pub table_error: Option<f64>,
    /// Share of validation poses the table has data for.
    pub coverage: f64,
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

/// A measured table as a BRDF: trilinear between bin centres where the table has data
/// (`MeasuredTable::lookup_interpolated`), 0 where it has none.
struct Interpolated<'a>(&'a MeasuredTable);

impl Brdf for Interpolated<'_> {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        self.0.lookup_interpolated(wi, wo).unwrap_or([0.0; 3])
    }
}

/// The table's RMS relative error against `truth` on `poses` (`accuracy::rms_relative_error`
/// of its interpolated lookup: a pose without data counts as relative error 1 — a renderer
/// gets nothing there) and the share of poses it has data for.
pub fn table_error(table: &MeasuredTable, truth: &dyn Brdf, poses: &[Pose]) -> (f64, f64) {
    let covered = poses.iter().filter(|p| table.lookup_interpolated(p.wi(), p.wo()).is_some());
    let share = covered.count() as f64 / poses.len().max(1) as f64;
    (rms_relative_error(&Interpolated(table), truth, poses), share)
}

/// Median relative error |f − truth|/truth of the unflagged samples (per channel, pooled) at
/// their measured angles; NaN without any.
pub fn median_relative_error(samples: &[Sample], truth: &dyn Brdf) -> f64 {
    let mut e: Vec<f64> = Vec::new();
    for s in samples.iter().filter(|s| s.flags == 0) {
        let t = truth.eval(s.measured.wi(), s.measured.wo());
        for (v, t) in s.brdf.iter().zip(t) {
            if t > 0.0 {
                e.push(((v - t) / t).abs());
            }
        }
    }
    if e.is_empty() {
        return f64::NAN;
    }
    e.sort_by(f64::total_cmp);
    e[e.len() / 2]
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
    let validation = validation_poses(study.config.max_theta_deg, study.validation_step_deg);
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
                                    let (table, _) = merl_from_samples(&samples, binning);
                                    let (e, cov) = table_error(&table, truth, &validation);
                                    row.poses = summary.done;
                                    row.samples = samples.len();
                                    row.rig_s = summary.rig_time_s;
                                    row.table_error = e.is_finite().then_some(e);
                                    row.coverage = cov;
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
    let written = write(study, &rows, &reach)?;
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

/// The chart's rows: one series per (material, strategy, cells).
pub(super) fn chart_rows(rows: &[CellsRow]) -> Vec<TradeoffRow> {
    rows.iter()
        .map(|r| TradeoffRow {
            strategy: format!("{} {} ×{}", r.material, r.strategy, r.cells),
            budget: r.budget,
            rig_s: r.rig_s,
            error: r.table_error,
        })
        .collect()
}

/// Draws the chart (rig time against table error) to `path`.
pub(super) fn chart(
    study: &CellsStudy,
    rows: &[CellsRow],
    path: &std::path::Path,
) -> Result<(), TradeoffError> {
    let style =
        ChartStyle { size: study.chart_size, palette: &[], target: Some(study.target_error) };
    tradeoff_chart_styled(&chart_rows(rows), path, style)?;
    Ok(())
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

/// cells.csv, cells.png and cells.txt in the study's directory.
fn write(
    study: &CellsStudy,
    rows: &[CellsRow],
    reach: &[CellsReach],
) -> Result<Vec<PathBuf>, TradeoffError> {
    let csv_path = study.out.join("cells.csv");
    let csv_err = |source| TradeoffError::Csv { path: csv_path.clone(), source };
    let mut w = csv::Writer::from_path(&csv_path).map_err(csv_err)?;
    w.write_record([
        "material",
        "strategy",
        "cells",
        "budget",
        "poses",
        "samples",
        "rig_s",
        "wall_s",
        "table_rms_error",
        "table_coverage",
        "sample_median_rel_error",
        "sample_within_3sigma",
        "status",
    ])
    .map_err(csv_err)?;
    for r in rows {
        let opt = |v: Option<f64>| v.map(|x| format!("{x:?}")).unwrap_or_default();
        w.write_record([
            r.material.clone(),
            r.strategy.clone(),
            r.cells.to_string(),
            r.budget.to_string(),
            r.poses.to_string(),
            r.samples.to_string(),
            format!("{:?}", r.rig_s),
            format!("{:?}", r.wall_s),
            opt(r.table_error),
            format!("{:?}", r.coverage),
            format!("{:?}", r.median_error),
            format!("{:?}", r.within_3_sigma),
            r.status.clone(),
        ])
        .map_err(csv_err)?;
    }
    w.flush().map_err(|e| TradeoffError::Io { path: csv_path.clone(), source: e })?;
    let png = study.out.join("cells.png");
    chart(study, rows, &png)?;
    let txt = study.out.join("cells.txt");
    std::fs::write(&txt, summary_text(study, rows, reach)).map_err(io_err(&txt))?;
    Ok(vec![csv_path, png, txt])
}

/// The study's table and reach as text (cells.txt, and what the CLI prints).
pub fn summary_text(study: &CellsStudy, rows: &[CellsRow], reach: &[CellsReach]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let pct = |v: Option<f64>| v.map_or("—".to_string(), |e| format!("{:.3} %", 100.0 * e));
    let _ = writeln!(
        s,
        "Measured table (MERL bins from the samples, neighbour radius {}, no fit, read \
         interpolated) against the truth on a {}° validation set; a pose without data counts \
         as error 1 ('covered': the share with data).",
        study.neighbour_radius, study.validation_step_deg
    );
    let _ = writeln!(
        s,
        "{:<12} {:<9} {:>5} {:>6} {:>6} {:>8} {:>10} {:>11} {:>8} {:>10} {:>8}",
        "material",
        "strategy",
        "cells",
        "budget",
        "poses",
        "samples",
        "rig s",
        "table err",
        "covered",
        "median err",
        "in 3σ"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<12} {:<9} {:>5} {:>6} {:>6} {:>8} {:>10.1} {:>11} {:>7.2}% {:>9.4}% {:>7.2}%  {}",
            r.material,
            r.strategy,
            r.cells,
            r.budget,
            r.poses,
            r.samples,
            r.rig_s,
            pct(r.table_error),
            100.0 * r.coverage,
            100.0 * r.median_error,
            100.0 * r.within_3_sigma,
            if r.status == "ok" { "" } else { r.status.as_str() }
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "Rig time to reach {} table error:", pct(Some(study.target_error)));
    for r in reach {
        let t = r.rig_s.map_or("not reached".to_string(), |t| format!("{t:.0} s"));
        let _ = writeln!(
            s,
            "  {:<12} {:<9} ×{:<2} {:>12}   (best {})",
            r.material,
            r.strategy,
            r.cells,
            t,
            pct(r.best_error)
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "Gain in rig time over one cell at equal table error:");
    for name in &study.materials {
        for kind in &study.strategies {
            for &n in study.cells.iter().filter(|&&n| n > 1) {
                match gain(rows, name, kind.name(), n, study.target_error) {
                    Some((level, g)) => {
                        let _ = writeln!(
                            s,
                            "  {:<12} {:<9} ×{:<2} {:>6.2}× at {}",
                            name,
                            kind.name(),
                            n,
                            g,
                            pct(Some(level))
                        );
                    }
                    None => {
                        let _ = writeln!(
                            s,
                            "  {name:<12} {:<9} ×{n:<2}      — (no common error)",
                            kind.name()
                        );
                    }
                }
            }
        }
    }
    s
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
