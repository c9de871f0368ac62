//! The cells study's files: cells.csv (a row per capture), the charts (rig time against table
//! error; per rig geometry when there are several, per material and table too when one has
//! more lines than colours) and cells.txt (table, rig time and gain per error level, bounds;
//! what the CLI prints). Columns are one list, `COLUMNS`; running the study is `cells`'.

use std::fmt::Write;
use std::path::PathBuf;

use super::{gain, gain_at, CellsOutcome, CellsRow, CellsStudy, Gain, RigGeometry, LEVELS};
use crate::chart::{tradeoff_chart_labelled, ChartStyle, TradeoffRow};
use crate::export::resample;
use crate::tradeoff::{io_err, TradeoffError};

/// One column of the study's table: its CSV name and value (full precision), and its text
/// label, width and value (`None`: CSV only).
struct Column {
    csv: &'static str,
    csv_value: fn(&CellsRow) -> String,
    text: Option<Text>,
}

/// A column as the text table shows it.
struct Text {
    label: &'static str,
    width: usize,
    left: bool,
    value: fn(&CellsRow) -> String,
}

/// A column whose CSV name is its label and whose value reads the same in both.
const fn same(
    name: &'static str,
    width: usize,
    left: bool,
    value: fn(&CellsRow) -> String,
) -> Column {
    Column { csv: name, csv_value: value, text: Some(Text { label: name, width, left, value }) }
}

const fn text(label: &'static str, width: usize, value: fn(&CellsRow) -> String) -> Option<Text> {
    Some(Text { label, width, left: false, value })
}

fn full(v: f64) -> String {
    format!("{v:?}")
}

fn full_opt(v: Option<f64>) -> String {
    v.map(full).unwrap_or_default()
}

/// "12.34 %", or "—" for no value.
fn pct(v: Option<f64>) -> String {
    v.map_or("—".to_string(), |e| format!("{:.2} %", 100.0 * e))
}

/// `Some` of a finite value.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Every column of cells.csv, in order; those with a text part make the text table.
const COLUMNS: &[Column] = &[
    same("material", 12, true, |r| r.material.clone()),
    same("strategy", 9, true, |r| r.strategy.clone()),
    same("cells", 5, false, |r| r.cells.to_string()),
    same("budget", 6, false, |r| r.budget.to_string()),
    same("table", 9, true, |r| r.table.clone()),
    same("poses", 6, false, |r| r.poses.to_string()),
    same("samples", 8, false, |r| r.samples.to_string()),
    same("bins", 7, false, |r| r.bins.to_string()),
    Column {
        csv: "rig_s",
        csv_value: |r| full(r.rig_s),
        text: text("rig s", 7, |r| format!("{:.0}", r.rig_s)),
    },
    Column { csv: "wall_s", csv_value: |r| full(r.wall_s), text: None },
    Column {
        csv: "table_rms_error",
        csv_value: |r| full_opt(r.table_error),
        text: text("table err", 9, |r| pct(r.table_error)),
    },
    Column { csv: "validation_poses", csv_value: |r| r.score.poses.to_string(), text: None },
    Column { csv: "covered_poses", csv_value: |r| r.score.covered.to_string(), text: None },
    Column {
        csv: "table_coverage",
        csv_value: |r| full(r.score.coverage()),
        text: text("covered", 8, |r| pct(Some(r.score.coverage()))),
    },
    Column {
        csv: "covered_rms_error",
        csv_value: |r| full_opt(finite(r.score.covered_error)),
        text: text("cov err", 8, |r| pct(finite(r.score.covered_error))),
    },
    Column {
        csv: "nearest_filled_rms_error",
        csv_value: |r| full_opt(finite(r.score.filled_error)),
        text: text("nearest", 10, |r| pct(finite(r.score.filled_error))),
    },
    Column {
        csv: "sample_median_rel_error",
        csv_value: |r| full(r.median_error),
        text: text("median err", 10, |r| format!("{:.4} %", 100.0 * r.median_error)),
    },
    Column {
        csv: "sample_within_3sigma",
        csv_value: |r| full(r.within_3_sigma),
        text: text("in 3σ", 8, |r| pct(Some(r.within_3_sigma))),
    },
    Column {
        csv: "sample_mm",
        csv_value: |r| full(r.rig.sample_mm),
        text: text("sample", 6, |r| format!("{}", r.rig.sample_mm)),
    },
    Column {
        csv: "camera_mm",
        csv_value: |r| full(r.rig.camera_mm),
        text: text("camera", 6, |r| format!("{}", r.rig.camera_mm)),
    },
    Column { csv: "run", csv_value: |r| r.run.text(), text: None },
    Column {
        csv: "status",
        csv_value: |r| r.status.clone(),
        text: Some(Text {
            label: "",
            width: 0,
            left: true,
            value: |r| if r.status == "ok" { String::new() } else { r.status.clone() },
        }),
    },
];

/// Joins the text cells of a row (or the labels) at their widths.
fn text_line(cell: impl Fn(&Text) -> String) -> String {
    let mut s = String::new();
    for t in COLUMNS.iter().filter_map(|c| c.text.as_ref()) {
        let v = cell(t);
        let pad = t.width.saturating_sub(v.chars().count());
        if !s.is_empty() {
            s.push(' ');
        }
        if t.left {
            s.push_str(&v);
            s.push_str(&" ".repeat(pad));
        } else {
            s.push_str(&" ".repeat(pad));
            s.push_str(&v);
        }
    }
    s.trim_end().to_string()
}

/// The text table's header line.
pub fn header_text() -> String {
    text_line(|t| t.label.to_string())
}

/// One capture as a line of the text table (also the CLI's progress line).
pub fn row_text(r: &CellsRow) -> String {
    text_line(|t| (t.value)(r))
}

/// Lines a chart tells apart by colour (`chart::series_color`'s palette); a chart of more
/// is drawn again per material and table, each line its own colour.
const DISTINCT_COLOURS: usize = 8;

/// The chart's rows, a series per name `name` gives a row.
fn chart_rows(rows: &[&CellsRow], name: impl Fn(&CellsRow) -> String) -> Vec<TradeoffRow> {
    rows.iter()
        .map(|r| TradeoffRow {
            strategy: name(r),
            budget: r.budget,
            rig_s: r.rig_s,
            error: r.table_error,
        })
        .collect()
}

/// Draws the chart (rig time against table error) of `rows` to `path`, titled `title`, a
/// series per `name`, coloured in `palette` order (empty: first seen).
fn chart(
    study: &CellsStudy,
    rows: &[&CellsRow],
    title: &str,
    palette: &[&str],
    name: impl Fn(&CellsRow) -> String,
    path: &std::path::Path,
) -> Result<(), TradeoffError> {
    let labels = (title, "table error: RMS relative error, a hole counting 100 % (%)");
    let style = ChartStyle { size: study.chart_size, palette, target: Some(study.target_error) };
    tradeoff_chart_labelled(&chart_rows(rows, name), path, style, labels)?;
    Ok(())
}

/// `s` fit for a file name: ASCII letters, digits, `-`, `_` and `.` kept, the rest `_`.
fn file_tag(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' })
        .collect()
}

/// The charts of one rig geometry's `rows` (`rig`: `None` when the study has one): the
/// overview, every series (`cells.png`, `cells-<rig>.png`), and when it has more series than
/// colours, one per material and table (`cells[-<rig>]-<material>-<table>.png`), a line per
/// strategy and cells in the same colour on each. The paths written.
fn charts(
    study: &CellsStudy,
    rows: &[&CellsRow],
    rig: Option<RigGeometry>,
) -> Result<Vec<PathBuf>, TradeoffError> {
    let (stem, title) = match rig {
        None => (
            "cells".to_string(),
            "Rig time against the measured table's error, per material, strategy and cells"
                .to_string(),
        ),
        Some(rig) => (
            format!("cells-{}", rig.tag()),
            format!(
                "Rig time against the measured table's error: {} mm patch, camera at {} mm",
                rig.sample_mm, rig.camera_mm
            ),
        ),
    };
    let full = |r: &CellsRow| format!("{} {} {} ×{}", r.material, r.strategy, r.table, r.cells);
    let png = study.out.join(format!("{stem}.png"));
    chart(study, rows, &title, &[], full, &png)?;
    let mut written = vec![png];
    let mut names: Vec<String> = rows.iter().map(|r| full(r)).collect();
    names.sort();
    names.dedup();
    if names.len() <= DISTINCT_COLOURS {
        return Ok(written);
    }
    let line = |r: &CellsRow| format!("{} ×{}", r.strategy, r.cells);
    let palette: Vec<String> = study
        .strategies
        .iter()
        .flat_map(|s| study.cells.iter().map(move |n| format!("{} ×{n}", s.name())))
        .collect();
    let palette: Vec<&str> = palette.iter().map(String::as_str).collect();
    for material in &study.materials {
        for table in &study.tables {
            let part: Vec<&CellsRow> = rows
                .iter()
                .copied()
                .filter(|r| &r.material == material && r.table == table.name())
                .collect();
            if part.is_empty() {
                continue;
            }
            let title = format!("{title} — {material}, {} table", table.name());
            let png = study.out.join(format!("{stem}-{}-{}.png", file_tag(material), table.name()));
            chart(study, &part, &title, &palette, line, &png)?;
            written.push(png);
        }
    }
    Ok(written)
}

/// cells.csv, the charts ([`charts`] of each rig geometry) and cells.txt in the study's
/// directory.
pub(super) fn write(
    study: &CellsStudy,
    outcome: &CellsOutcome,
) -> Result<Vec<PathBuf>, TradeoffError> {
    let csv_path = study.out.join("cells.csv");
    let csv_err = |source| TradeoffError::Csv { path: csv_path.clone(), source };
    let mut w = csv::Writer::from_path(&csv_path).map_err(csv_err)?;
    w.write_record(COLUMNS.iter().map(|c| c.csv)).map_err(csv_err)?;
    for r in &outcome.rows {
        w.write_record(COLUMNS.iter().map(|c| (c.csv_value)(r))).map_err(csv_err)?;
    }
    w.flush().map_err(|e| TradeoffError::Io { path: csv_path.clone(), source: e })?;
    let mut written = vec![csv_path];
    let rigs = study.rigs();
    if rigs.len() == 1 {
        written.extend(charts(study, &outcome.rows.iter().collect::<Vec<_>>(), None)?);
    } else {
        for rig in rigs {
            let rows: Vec<&CellsRow> = outcome.rows.iter().filter(|r| r.rig == rig).collect();
            written.extend(charts(study, &rows, Some(rig))?);
        }
    }
    let txt = study.out.join("cells.txt");
    std::fs::write(&txt, summary_text(study, outcome)).map_err(io_err(&txt))?;
    written.push(txt);
    Ok(written)
}

/// Rig time as "1234 s" or "5.6 h".
fn duration(s: f64) -> String {
    if s < 36_000.0 {
        format!("{s:.0} s")
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// The study's table, rig times, gains and bounds as text (cells.txt, and what the CLI prints).
pub fn summary_text(study: &CellsStudy, outcome: &CellsOutcome) -> String {
    let mut s = String::new();
    let rows = &outcome.rows;
    let poses = rows.iter().map(|r| r.score.poses).max().unwrap_or(0);
    let _ = writeln!(
        s,
        "Measured table: MERL bins from the samples, no fit — 'binned': each bin the mean of \
         the samples in it (neighbour radius {}); 'resampled': each bin the value at its \
         centre by a local quadratic in ln f through the {} nearest samples within {} bins, \
         filled where at least {} lie there and the estimate's effective sample count is at \
         least {}; at the edge of the samples' reach (a sample within {} bins) the quadratic \
         at an effective count of at least {}, else a local linear, else the weighted mean of \
         the nearest {}; an estimate outside its neighbours' values ±{}σ refused or clamped \
         (export::resample) — read as a MERL reader does (trilinear between the filled bins of a pose's 8-bin stencil). \
         Scored on {poses} validation poses the rig reaches (R3 sequence over θi, θo, φd): \
         'table err' is the RMS relative error of f·cos θi with every hole (a pose with no \
         filled bin in its stencil) counted as 1 — the figure the target applies to; 'covered' \
         the share of poses with data, 'cov err' the error on those alone, 'nearest' the error \
         with holes read from the nearest filled bin (shown, not used); 'sample' the patch \
         edge and 'camera' its distance, mm.",
        study.neighbour_radius,
        study.resampling.neighbours,
        study.resampling.radius_bins,
        resample::MIN_SAMPLES,
        study.resampling.min_effective,
        resample::EDGE_REACH_BINS,
        resample::EDGE_MIN_EFFECTIVE,
        resample::MEAN_NEIGHBOURS,
        resample::RANGE_SIGMAS,
    );
    let _ = writeln!(s, "{}", header_text());
    for r in rows {
        let _ = writeln!(s, "{}", row_text(r));
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "Resolution floor (the truth's own table, every bin at its centre value, scored alike):"
    );
    for (name, e) in &outcome.floors {
        let _ = writeln!(s, "  {name:<12} {}", pct(Some(*e)));
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "Rig time to reach {} table error:", pct(Some(study.target_error)));
    for r in &outcome.reach {
        let t = r.rig_s.map_or("not reached".to_string(), duration);
        let _ = writeln!(
            s,
            "  {:<50} ×{:<2} {:>12}   (best {})",
            r.series.label(),
            r.cells,
            t,
            pct(r.best_error)
        );
    }
    levels_text(&mut s, study, outcome);
    let _ = writeln!(s);
    let _ = writeln!(s, "Gain in rig time over one cell at the least table error both reach:");
    for series in super::series_of(rows) {
        for &n in study.cells.iter().filter(|&&n| n > 1) {
            let g = gain(rows, &series, n, study.target_error)
                .map_or("     — (no common error)".to_string(), |(level, g)| {
                    format!("{:>7} at {}", gain_text(g), pct(Some(level)))
                });
            let _ = writeln!(s, "  {:<50} ×{n:<2} {g}", series.label());
        }
    }
    bounds_text(&mut s, study, outcome);
    s
}

/// The error levels some series reached, and the target.
fn levels(study: &CellsStudy, rows: &[CellsRow]) -> Vec<f64> {
    let best = rows.iter().filter_map(|r| r.table_error).fold(f64::INFINITY, f64::min);
    let mut v: Vec<f64> = LEVELS.iter().copied().filter(|&l| l >= best).collect();
    if !v.iter().any(|&l| (l - study.target_error).abs() < 1e-12) {
        v.push(study.target_error);
    }
    v
}

/// "6.31×", or "≥2.6×" for a lower bound.
fn gain_text(g: Gain) -> String {
    match g {
        Gain::Exact(g) => format!("{g:.2}×"),
        Gain::AtLeast(g) => format!("≥{g:.1}×"),
    }
}

/// Rig time per series and cells at each level, and the gain of cells over one there.
fn levels_text(s: &mut String, study: &CellsStudy, outcome: &CellsOutcome) {
    let rows = &outcome.rows;
    let levels = levels(study, rows);
    let head: String = levels.iter().map(|l| format!(" {:>8}", pct(Some(*l)))).collect();
    let _ = writeln!(s);
    let _ =
        writeln!(s, "Rig time to reach each table error (log-log between budgets; — not reached):");
    let _ = writeln!(s, "  {:<54}{head}", "");
    for series in super::series_of(rows) {
        for &n in &study.cells {
            let points = series.points(rows, n);
            let cells: String = levels
                .iter()
                .map(|&l| {
                    let t = super::rig_time_to(&points, l);
                    format!(" {:>8}", t.map_or("—".to_string(), duration))
                })
                .collect();
            let _ = writeln!(s, "  {:<50} ×{n:<2}{cells}", series.label());
        }
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "Gain in rig time over one cell at each table error ('≥': a lower bound — one cell did \
         not reach the error by its largest budget, or N cells were below it at their smallest; \
         '—': not reached, or one cell below it at its smallest budget):"
    );
    let _ = writeln!(s, "  {:<54}{head}", "");
    for series in super::series_of(rows) {
        for &n in study.cells.iter().filter(|&&n| n > 1) {
            let cells: String = levels
                .iter()
                .map(|&l| {
                    let g = gain_at(rows, &series, n, l).map_or("—".into(), gain_text);
                    format!(" {g:>8}")
                })
                .collect();
            let _ = writeln!(s, "  {:<50} ×{n:<2}{cells}", series.label());
        }
    }
}

/// What bounds each series' error at its largest budget.
fn bounds_text(s: &mut String, study: &CellsStudy, outcome: &CellsOutcome) {
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "What bounds the table error, at each series' largest budget: bins per pose, coverage, \
         the error on covered poses; the coverage {} needs given that error ('none' when the \
         covered error alone exceeds it); the poses and rig time at which coverage would leave \
         no hole (extrapolated: −ln(1 − coverage) as a power of the poses through the two \
         largest budgets).",
        pct(Some(study.target_error))
    );
    let _ = writeln!(
        s,
        "  {:<54} {:>6} {:>9} {:>8} {:>8} {:>10} {:>10} {:>10}",
        "", "poses", "bins/pose", "covered", "cov err", "needs", "no hole", "rig time"
    );
    for b in &outcome.bounds {
        let needs = b.coverage_needed.map_or("none".to_string(), |c| format!("{:.3} %", 100.0 * c));
        let _ = writeln!(
            s,
            "  {:<50} ×{:<2} {:>6} {:>9.1} {:>8} {:>8} {:>10} {:>10} {:>10}",
            b.series.label(),
            b.cells,
            b.poses,
            b.bins_per_pose,
            pct(Some(b.coverage)),
            pct(finite(b.covered_error)),
            needs,
            b.poses_no_hole.map_or("—".to_string(), |p| format!("{p:.0}")),
            b.rig_s_no_hole.map_or("—".to_string(), duration)
        );
    }
}
