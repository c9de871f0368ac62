//! The cells study's files: cells.csv (a row per capture), cells.png (rig time against table
//! error, a series per material × strategy × cells) and cells.txt (the rule, the table, the rig
//! time to the target and the gain at equal error — also what the CLI prints). Running the
//! study is `cells`', scoring a table `metric`'s.

use std::path::PathBuf;

use super::{gain, CellsReach, CellsRow, CellsStudy};
use crate::chart::{tradeoff_chart_labelled, ChartStyle, TradeoffRow};
use crate::tradeoff::{io_err, TradeoffError};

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
    let labels = (
        "Rig time against the measured table's error, per material, strategy and cells",
        "table error: RMS relative error, a hole counting 100 % (%)",
    );
    let target = Some(study.target_error);
    let style = ChartStyle { size: study.chart_size, palette: &[], target };
    tradeoff_chart_labelled(&chart_rows(rows), path, style, labels)?;
    Ok(())
}

/// cells.csv, cells.png and cells.txt in the study's directory.
pub(super) fn write(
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
        "bins",
        "rig_s",
        "wall_s",
        "table_rms_error",
        "validation_poses",
        "covered_poses",
        "table_coverage",
        "covered_rms_error",
        "nearest_filled_rms_error",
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
            r.bins.to_string(),
            format!("{:?}", r.rig_s),
            format!("{:?}", r.wall_s),
            opt(r.table_error),
            r.score.poses.to_string(),
            r.score.covered.to_string(),
            format!("{:?}", r.score.coverage()),
            opt(finite(r.score.covered_error)),
            opt(finite(r.score.filled_error)),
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
    let pct = |v: Option<f64>| v.map_or("—".to_string(), |e| format!("{:.2} %", 100.0 * e));
    let poses = rows.iter().map(|r| r.score.poses).max().unwrap_or(0);
    let _ = writeln!(
        s,
        "Measured table: MERL bins from the samples (no fit; neighbour radius {}), read as a \
         MERL reader does (trilinear between the filled bins of a pose's 8-bin stencil). \
         Scored on {poses} validation poses the rig reaches (R3 sequence over θi, θo, φd): \
         'table err' is the RMS relative error of f·cos θi with every hole (a pose with no \
         filled bin in its stencil) counted as 1 — the figure the target applies to; 'covered' \
         the share of poses with data, 'cov err' the error on those alone, 'nearest' the error \
         with holes read from the nearest filled bin (shown, not used).",
        study.neighbour_radius
    );
    let _ = writeln!(
        s,
        "{:<12} {:<9} {:>5} {:>6} {:>6} {:>8} {:>8} {:>9} {:>10} {:>8} {:>9} {:>9} {:>10} {:>8}",
        "material",
        "strategy",
        "cells",
        "budget",
        "poses",
        "samples",
        "bins",
        "rig s",
        "table err",
        "covered",
        "cov err",
        "nearest",
        "median err",
        "in 3σ"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<12} {:<9} {:>5} {:>6} {:>6} {:>8} {:>8} {:>9.0} {:>10} {:>7.2}% {:>9} {:>9} \
             {:>9.4}% {:>7.2}%  {}",
            r.material,
            r.strategy,
            r.cells,
            r.budget,
            r.poses,
            r.samples,
            r.bins,
            r.rig_s,
            pct(r.table_error),
            100.0 * r.score.coverage(),
            pct(finite(r.score.covered_error)),
            pct(finite(r.score.filled_error)),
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

/// `Some` of a finite value.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}
