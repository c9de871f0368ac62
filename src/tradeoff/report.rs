//! The study's outputs: tradeoff.csv and roughness.csv (csv crate, one header row), the two
//! charts (drawn by `chart`), the rows summarized over repeats, the rig time to reach a target
//! error, and the tables the CLI prints. Running the study is `mod`'s.

use std::fmt;
use std::path::{Path, PathBuf};

use super::{StudyRow, TradeoffError};
use crate::chart::{roughness_chart_sized, tradeoff_chart_sized, RoughnessRow, TradeoffRow};

/// Header of tradeoff.csv. Errors are fractions (0.05 = 5 %), blank where undefined; the
/// parameter errors are relative (|fit − truth| / truth, largest channel for kd and ks).
pub const TRADEOFF_HEADER: [&str; 14] = [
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
    "fit_status",
];

/// Header of roughness.csv: the trade-off columns with the sweep's Beckmann m after `budget`.
pub const ROUGHNESS_HEADER: [&str; 15] = [
    "strategy",
    "budget",
    "roughness",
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
    "fit_status",
];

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

/// The rig time a strategy needs to reach a target error.
#[derive(Clone, Debug, PartialEq)]
pub enum Reach {
    /// Interpolated in log-log (log rig time against log error) between the bracketing budgets.
    /// `above_again`: the first larger budget whose error is above the target once more (the
    /// error does not fall monotonically), if any.
    Interpolated { rig_s: f64, from_budget: u32, to_budget: u32, above_again: Option<u32> },
    /// Already at or below the target at the smallest budget with a fit: at most `rig_s`.
    AtFirst { rig_s: f64, budget: u32, above_again: Option<u32> },
    /// No budget reached it; the smallest error seen, if any fit succeeded.
    NotReached { best: Option<f64> },
}

/// Where `strategy`'s error (median over repeats, budgets in rig-time order) first falls to
/// `target`. Budgets whose fits all failed take no part.
pub fn reach_target(summary: &[Aggregate], strategy: &str, target: f64) -> Reach {
    let mut pts: Vec<(f64, f64, u32)> = summary
        .iter()
        .filter(|a| a.strategy == strategy && a.roughness.is_none() && a.rig_s > 0.0)
        .filter_map(|a| a.error.filter(|e| *e > 0.0).map(|e| (a.rig_s, e, a.budget)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let above_after = |i: usize| pts[i + 1..].iter().find(|p| p.1 > target).map(|p| p.2);
    let Some(&(r0, e0, b0)) = pts.first() else { return Reach::NotReached { best: None } };
    if e0 <= target {
        return Reach::AtFirst { rig_s: r0, budget: b0, above_again: above_after(0) };
    }
    for (i, w) in pts.windows(2).enumerate() {
        let ((ra, ea, ba), (rb, eb, bb)) = (w[0], w[1]);
        if ea > target && eb <= target {
            let t = (target.ln() - ea.ln()) / (eb.ln() - ea.ln());
            let rig_s = (ra.ln() + t * (rb.ln() - ra.ln())).exp();
            let above_again = above_after(i + 1);
            return Reach::Interpolated { rig_s, from_budget: ba, to_budget: bb, above_again };
        }
    }
    Reach::NotReached { best: pts.iter().map(|p| p.1).reduce(f64::min) }
}

/// `h:mm:ss` of seconds.
fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

fn pct(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{:.3} %", 100.0 * x))
}

impl fmt::Display for Reach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let again = |f: &mut fmt::Formatter<'_>, a: &Option<u32>| match a {
            Some(b) => write!(f, "; but above the target again at budget {b}"),
            None => Ok(()),
        };
        match self {
            Reach::Interpolated { rig_s, from_budget, to_budget, above_again } => {
                write!(
                    f,
                    "{rig_s:.0} s ({}), interpolated between budgets {from_budget} and {to_budget}",
                    hms(*rig_s)
                )?;
                again(f, above_again)
            }
            Reach::AtFirst { rig_s, budget, above_again } => {
                write!(
                    f,
                    "≤ {rig_s:.0} s ({}): already reached at budget {budget}, the smallest with a \
                     fit",
                    hms(*rig_s)
                )?;
                again(f, above_again)
            }
            Reach::NotReached { best: Some(e) } => {
                write!(f, "not reached (best {:.2} %)", 100.0 * e)
            }
            Reach::NotReached { best: None } => write!(f, "not reached (no fit succeeded)"),
        }
    }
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

/// Writes tradeoff.csv/png and (when there are rows) roughness.csv/png into `dir`, the charts
/// `size` pixels; returns the paths written. A chart with nothing plottable (every fit failed)
/// is left out — and a stale one from an earlier study removed — not an error: the CSV says why.
pub fn write_outputs(
    dir: &Path,
    tradeoff: &[StudyRow],
    roughness: &[StudyRow],
    summary: &[Aggregate],
    size: (u32, u32),
) -> Result<Vec<PathBuf>, TradeoffError> {
    let mut written = Vec::new();
    let csv = dir.join("tradeoff.csv");
    write_csv(&csv, tradeoff, false)?;
    written.push(csv);
    let rows: Vec<TradeoffRow> = summary
        .iter()
        .filter_map(|a| {
            a.error.map(|error| TradeoffRow {
                strategy: a.strategy.clone(),
                budget: a.budget,
                rig_s: a.rig_s,
                error,
            })
        })
        .collect();
    let png = dir.join("tradeoff.png");
    if rows.is_empty() {
        remove_stale(&png)?;
    } else {
        tradeoff_chart_sized(&rows, &png, size)?;
        written.push(png);
    }
    if !roughness.is_empty() {
        let csv = dir.join("roughness.csv");
        write_csv(&csv, roughness, true)?;
        written.push(csv);
        let mut rows: Vec<RoughnessRow> = aggregate(roughness)
            .into_iter()
            .filter_map(|a| {
                Some(RoughnessRow {
                    strategy: a.strategy,
                    roughness: a.roughness?,
                    error: a.error?,
                })
            })
            .collect();
        // The chart colours strategies in first-seen order: keep the study's order even when a
        // strategy's first (smallest m) fit failed, so both charts colour a strategy alike.
        let order = |name: &str| roughness.iter().position(|r| r.strategy == name);
        rows.sort_by_key(|r| order(&r.strategy));
        let png = dir.join("roughness.png");
        if rows.is_empty() {
            remove_stale(&png)?;
        } else {
            roughness_chart_sized(&rows, &png, size)?;
            written.push(png);
        }
    }
    Ok(written)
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

    fn agg(strategy: &str, budget: u32, rig_s: f64, error: Option<f64>) -> Aggregate {
        Aggregate {
            strategy: strategy.into(),
            budget,
            roughness: None,
            runs: 1,
            fits_ok: usize::from(error.is_some()),
            poses: budget as f64,
            rig_s,
            wall_s: 0.1,
            error,
            sample_error: None,
            m_error: None,
            failure: None,
        }
    }

    #[test]
    fn the_target_is_interpolated_in_log_log_between_the_bracketing_budgets() {
        // error ∝ 1/rig: 0.1 at 100 s, 0.025 at 400 s → 0.05 at exactly 200 s.
        let s = [agg("g", 50, 100.0, Some(0.1)), agg("g", 200, 400.0, Some(0.025))];
        let Reach::Interpolated { rig_s, from_budget, to_budget, above_again } =
            reach_target(&s, "g", 0.05)
        else {
            panic!()
        };
        assert!((rig_s - 200.0).abs() < 1e-9, "{rig_s}");
        assert_eq!((from_budget, to_budget, above_again), (50, 200, None));
        // Not monotone: reached at 200, above again at 500.
        let s = [s[0].clone(), s[1].clone(), agg("g", 500, 900.0, Some(0.08))];
        let Reach::Interpolated { above_again, .. } = reach_target(&s, "g", 0.05) else { panic!() };
        assert_eq!(above_again, Some(500));
    }

    #[test]
    fn reached_at_once_not_reached_and_failed_budgets_are_told_apart() {
        let s = [agg("g", 50, 100.0, Some(0.01))];
        let first = Reach::AtFirst { rig_s: 100.0, budget: 50, above_again: None };
        assert_eq!(reach_target(&s, "g", 0.05), first);
        let s = [agg("g", 50, 100.0, Some(0.2)), agg("g", 100, 200.0, Some(0.1))];
        assert_eq!(reach_target(&s, "g", 0.05), Reach::NotReached { best: Some(0.1) });
        let s = [agg("g", 50, 100.0, None), agg("g", 100, 200.0, Some(0.01))];
        let first = Reach::AtFirst { rig_s: 200.0, budget: 100, above_again: None };
        assert_eq!(reach_target(&s, "g", 0.05), first);
        assert_eq!(reach_target(&s, "other", 0.05), Reach::NotReached { best: None });
    }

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
