//! The study's outputs: tradeoff.csv and roughness.csv (csv crate, one header row), the two
//! charts (drawn by `chart`), the rows summarized over repeats, summary.txt and the tables the
//! CLI prints. Running the study is `mod`'s; the target-error crossings are `reach`'s.

pub(crate) use crate::timefmt::hms;
use std::fmt;
use std::path::{Path, PathBuf};

use super::reach::StrategyReach;
use super::{StudyRow, TradeoffError};
use crate::chart::{
    roughness_chart_styled, tradeoff_chart_styled, ChartError, ChartStyle, RoughnessRow,
    TradeoffRow,
};

/// Header of tradeoff.csv. Errors are fractions (0.05 = 5 %), blank where undefined; the
/// parameter errors are relative (|fit − truth| / truth, largest channel for kd and ks).
/// `status` is the cell's outcome in one word (see [`super::CellStatus`]), `fit_status` the same in
/// words ("ok", or why there is no error: "fit failed: …", "plan failed: …").
pub const TRADEOFF_HEADER: [&str; 15] = [
    "strategy",
    "budget",
    "repeat",
    "poses",
    "rig_s",
    "wall_s",
    "rms_error",
    "sample_rms_error",
    "kd_error",
    "ks_error",
    "m_error",
    "n_error",
    "fit_model",
    "status",
    "fit_status",
];

/// Header of roughness.csv: the trade-off columns with the sweep's Beckmann m after `budget`.
pub const ROUGHNESS_HEADER: [&str; 16] = with_roughness(TRADEOFF_HEADER);

/// `header` with `roughness` inserted after its first two columns (strategy, budget).
const fn with_roughness(header: [&'static str; 15]) -> [&'static str; 16] {
    let mut out = [""; 16];
    let mut i = 0;
    while i < 16 {
        out[i] = match i {
            0 | 1 => header[i],
            2 => "roughness",
            _ => header[i - 1],
        };
        i += 1;
    }
    out
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn record(r: &StudyRow, with_roughness: bool) -> Vec<String> {
    let mut out = vec![r.strategy.clone(), r.budget.to_string()];
    if with_roughness {
        out.push(opt(r.roughness));
    }
    out.extend([
        r.repeat.to_string(),
        r.poses.to_string(),
        r.rig_s.to_string(),
        r.wall_s.to_string(),
        opt(r.rms_error),
        opt(r.sample_rms_error),
        opt(r.params.kd),
        opt(r.params.ks),
        opt(r.params.m),
        opt(r.params.n),
        r.fit_model.clone(),
        r.status.name().to_string(),
        r.fit_status.clone(),
    ]);
    out
}

/// Writes `rows` as CSV at `path` (tradeoff.csv, or roughness.csv `with_roughness`).
pub fn write_csv(
    path: &Path,
    rows: &[StudyRow],
    with_roughness: bool,
) -> Result<(), TradeoffError> {
    let csv_err = |source| TradeoffError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    if with_roughness {
        w.write_record(ROUGHNESS_HEADER).map_err(csv_err)?;
    } else {
        w.write_record(TRADEOFF_HEADER).map_err(csv_err)?;
    }
    for r in rows {
        w.write_record(record(r, with_roughness)).map_err(csv_err)?;
    }
    w.flush().map_err(|source| TradeoffError::Io { path: path.to_path_buf(), source })
}

/// One (strategy, budget, roughness) cell over its repeats.
#[derive(Clone, Debug, PartialEq)]
pub struct Aggregate {
    pub strategy: String,
    pub budget: u32,
    pub roughness: Option<f64>,
    pub runs: usize,
    /// Runs whose fit succeeded.
    pub fits_ok: usize,
    /// Means over the runs.
    pub poses: f64,
    pub rig_s: f64,
    pub wall_s: f64,
    /// Medians over the successful fits (`None`: no fit succeeded).
    pub error: Option<f64>,
    pub sample_error: Option<f64>,
    pub m_error: Option<f64>,
    /// The first failure's status, if any run failed.
    pub failure: Option<String>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// Rows grouped by (strategy, budget, roughness) in first-seen order.
pub fn aggregate(rows: &[StudyRow]) -> Vec<Aggregate> {
    let mut keys: Vec<(&str, u32, Option<f64>)> = Vec::new();
    for r in rows {
        let k = (r.strategy.as_str(), r.budget, r.roughness);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(s, b, m)| {
            let g: Vec<&StudyRow> = rows
                .iter()
                .filter(|r| r.strategy == s && r.budget == b && r.roughness == m)
                .collect();
            let ok: Vec<&StudyRow> = g.iter().copied().filter(|r| r.rms_error.is_some()).collect();
            let mean =
                |f: &dyn Fn(&StudyRow) -> f64| g.iter().map(|r| f(r)).sum::<f64>() / g.len() as f64;
            Aggregate {
                strategy: s.to_string(),
                budget: b,
                roughness: m,
                runs: g.len(),
                fits_ok: ok.len(),
                poses: mean(&|r| r.poses as f64),
                rig_s: mean(&|r| r.rig_s),
                wall_s: mean(&|r| r.wall_s),
                error: median(ok.iter().filter_map(|r| r.rms_error).collect()),
                sample_error: median(g.iter().filter_map(|r| r.sample_rms_error).collect()),
                m_error: median(ok.iter().filter_map(|r| r.params.m).collect()),
                failure: g.iter().find(|r| r.fit_status != "ok").map(|r| r.fit_status.clone()),
            }
        })
        .collect()
}

fn pct(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{:.3} %", 100.0 * x))
}

/// One progress line of a finished row.
pub struct ProgressLine<'a>(pub &'a StudyRow);

impl fmt::Display for ProgressLine<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = self.0;
        let what = match r.roughness {
            Some(m) => format!("{} m={m} budget {}", r.strategy, r.budget),
            None => format!("{} budget {} repeat {}", r.strategy, r.budget, r.repeat),
        };
        write!(f, "{what}: {} poses, rig {}, wall {:.2} s", r.poses, hms(r.rig_s), r.wall_s)?;
        match r.rms_error {
            Some(e) if r.fit_status == "ok" => {
                write!(f, ", {} fit error {:.3} %", r.fit_model, 100.0 * e)
            }
            _ => write!(f, ", {}", r.fit_status),
        }
    }
}

/// The trade-off summary as a Markdown table.
pub struct TradeoffTable<'a>(pub &'a [Aggregate]);

impl fmt::Display for TradeoffTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "| strategy | budget | poses | rig time | wall | fit error (validation RMS) | sample error | m error | fits ok |"
        )?;
        writeln!(f, "|---|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        for a in self.0 {
            writeln!(
                f,
                "| {} | {} | {:.0} | {} ({:.0} s) | {:.2} s | {} | {} | {} | {}/{} |",
                a.strategy,
                a.budget,
                a.poses,
                hms(a.rig_s),
                a.rig_s,
                a.wall_s,
                pct(a.error),
                pct(a.sample_error),
                pct(a.m_error),
                a.fits_ok,
                a.runs
            )?;
        }
        Ok(())
    }
}

/// The roughness sweep as a Markdown table.
pub struct RoughnessTable<'a>(pub &'a [StudyRow]);

impl fmt::Display for RoughnessTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "| strategy | m | budget | poses | rig time | fit error | m error | status |")?;
        writeln!(f, "|---|---:|---:|---:|---:|---:|---:|---|")?;
        for r in self.0 {
            writeln!(
                f,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                r.strategy,
                opt(r.roughness),
                r.budget,
                r.poses,
                hms(r.rig_s),
                pct(r.rms_error),
                pct(r.params.m),
                r.fit_status
            )?;
        }
        Ok(())
    }
}

/// Draws one chart, or removes a stale one when there is nothing to draw (every cell failed
/// before capturing): the CSV says why. `true` when the chart was written.
fn chart_or_remove(
    path: &Path,
    drawn: Result<crate::chart::AxesMap, ChartError>,
) -> Result<bool, TradeoffError> {
    match drawn {
        Ok(_) => Ok(true),
        Err(ChartError::NoData { .. }) => {
            remove_stale(path)?;
            Ok(false)
        }
        Err(e) => Err(e.into()),
    }
}

/// Writes tradeoff.csv/png and (when there are rows) roughness.csv/png into `dir`; returns the
/// paths written. Failed cells are rows of the CSVs (`status`, `fit_status`) and crosses on
/// the charts' top edge.
pub fn write_outputs(
    dir: &Path,
    tradeoff: &[StudyRow],
    roughness: &[StudyRow],
    summary: &[Aggregate],
    charts: ChartStyle<'_>,
) -> Result<Vec<PathBuf>, TradeoffError> {
    let mut written = Vec::new();
    let csv = dir.join("tradeoff.csv");
    write_csv(&csv, tradeoff, false)?;
    written.push(csv);
    let rows: Vec<TradeoffRow> = summary
        .iter()
        .map(|a| TradeoffRow {
            strategy: a.strategy.clone(),
            budget: a.budget,
            rig_s: a.rig_s,
            error: a.error,
        })
        .collect();
    let png = dir.join("tradeoff.png");
    if chart_or_remove(&png, tradeoff_chart_styled(&rows, &png, charts))? {
        written.push(png);
    }
    if !roughness.is_empty() {
        let csv = dir.join("roughness.csv");
        write_csv(&csv, roughness, true)?;
        written.push(csv);
        let rows: Vec<RoughnessRow> = aggregate(roughness)
            .into_iter()
            .filter_map(|a| {
                Some(RoughnessRow { strategy: a.strategy, roughness: a.roughness?, error: a.error })
            })
            .collect();
        let png = dir.join("roughness.png");
        if chart_or_remove(&png, roughness_chart_styled(&rows, &png, charts))? {
            written.push(png);
        }
    }
    Ok(written)
}

/// summary.txt: what the CLI prints after the progress lines — the trade-off table, each
/// strategy's rig time to the target error and roughness crossing, the sweep's table, and the
/// cells with no error.
pub struct SummaryText<'a> {
    pub material: &'a str,
    pub validation_step_deg: f64,
    pub repeats: u32,
    pub target: f64,
    pub summary: &'a [Aggregate],
    pub reach: &'a [(String, StrategyReach)],
    pub roughness: &'a [StudyRow],
    pub roughness_budget: u32,
    pub failed: &'a [&'a StudyRow],
}

impl fmt::Display for SummaryText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Trade-off on {} (fit error: RMS relative error of f·cos θi on a {}° validation set; \
             median over {} repeat(s)):\n",
            self.material, self.validation_step_deg, self.repeats
        )?;
        writeln!(f, "{}", TradeoffTable(self.summary))?;
        writeln!(
            f,
            "Rig time to reach {} % RMS error (smallest measured rig time at or below it):",
            100.0 * self.target
        )?;
        for (name, reach) in self.reach {
            writeln!(f, "  {name:<13} {reach}")?;
        }
        if !self.roughness.is_empty() {
            writeln!(
                f,
                "\nWhere strategies fail (error against roughness m, budget {}):\n",
                self.roughness_budget
            )?;
            write!(f, "{}", RoughnessTable(self.roughness))?;
        }
        if !self.failed.is_empty() {
            writeln!(f, "\nCells with no error (crosses on the charts' top edge):")?;
            for r in self.failed {
                let at = match r.roughness {
                    Some(m) => format!("m={m} budget {}", r.budget),
                    None => format!("budget {} repeat {}", r.budget, r.repeat),
                };
                writeln!(f, "  {} {at}: {}: {}", r.strategy, r.status.name(), r.fit_status)?;
            }
        }
        Ok(())
    }
}

fn remove_stale(path: &Path) -> Result<(), TradeoffError> {
    if path.exists() {
        std::fs::remove_file(path)
            .map_err(|source| TradeoffError::Io { path: path.to_path_buf(), source })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeats_aggregate_to_medians_of_the_successful_fits() {
        let row = |e: Option<f64>, rig_s| StudyRow {
            strategy: "g".into(),
            budget: 10,
            rig_s,
            rms_error: e,
            fit_status: if e.is_some() { "ok".into() } else { "fit failed: x".into() },
            ..StudyRow::default()
        };
        let a = aggregate(&[row(Some(0.3), 1.0), row(None, 2.0), row(Some(0.1), 3.0)]);
        assert_eq!(a.len(), 1);
        assert_eq!((a[0].runs, a[0].fits_ok), (3, 2));
        assert!((a[0].error.unwrap() - 0.2).abs() < 1e-12);
        assert!((a[0].rig_s - 2.0).abs() < 1e-12);
        assert_eq!(a[0].failure.as_deref(), Some("fit failed: x"));
    }
}
