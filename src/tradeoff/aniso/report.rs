//! The anisotropy sweep's outputs: anisotropy.csv (one row per capture), the two charts
//! (error against m_y/m_x per capture, drawn by `chart`; rig time against error), the table
//! the CLI prints, anisotropy.txt, and where an error crosses the target (interpolated).
//! The rig-time chart shows the sweep's ends (smallest and largest m_y/m_x) only.
//! Running the sweep is `aniso`'s.

use std::fmt;
use std::path::PathBuf;

use super::{AnisoOutcome, AnisoRow, AnisoStudy, Capture};
use crate::chart::{
    sweep_chart_styled, tradeoff_chart_styled, ChartStyle, RoughnessRow, SweepText, TradeoffRow,
};
use crate::timefmt::hms;
use crate::tradeoff::{io_err, TradeoffError};

/// Header of anisotropy.csv. Errors are fractions (0.05 = 5 %), blank where undefined:
/// `rms_error` is the fit's RMS relative error of f·cos θi against the truth over the turned
/// validation set, `sample_rms_error` the samples' against the truth at their measured angles.
pub const ANISO_HEADER: [&str; 13] = [
    "capture",
    "budget",
    "ratio",
    "m_x",
    "m_y",
    "poses",
    "rig_s",
    "wall_s",
    "rms_error",
    "sample_rms_error",
    "fit_model",
    "status",
    "fit_status",
];

/// (ratio, error) of `capture` at `budget`, ascending ratio.
pub fn points(rows: &[AnisoRow], capture: Capture, budget: u32) -> Vec<(f64, Option<f64>)> {
    let mut p: Vec<(f64, Option<f64>)> = rows
        .iter()
        .filter(|r| r.capture == capture && r.row.budget == budget)
        .map(|r| (r.ratio, r.row.rms_error.filter(|e| e.is_finite())))
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    p
}

/// Where a capture's error first exceeds the target, walking up in m_y/m_x.
#[derive(Clone, Debug, PartialEq)]
pub enum RatioCrossing {
    /// Within the target up to `below` (error `e_below`), above it at `above` (`e_above`;
    /// `None`: the fit failed there); `ratio` is the crossing interpolated linearly in
    /// (ratio, error) — near m_y/m_x = 1 the error rises from the noise floor about linearly
    /// in m_y/m_x − 1, which a log-log line through the floor would not follow —, `None` when
    /// the fit failed at `above` (then it lies between).
    Crosses {
        ratio: Option<f64>,
        below: f64,
        e_below: f64,
        above: f64,
        e_above: Option<f64>,
    },
    /// Within the target over the whole sweep (up to `up_to`).
    Holds {
        up_to: f64,
    },
    /// Above the target (or failed) already at the smallest ratio swept.
    Already {
        at: f64,
        error: Option<f64>,
    },
    NoData,
}

/// The crossing of `points` (ratio, error; ascending ratio) with `target`: a failed fit counts
/// as above the target.
pub fn ratio_crossing(points: &[(f64, Option<f64>)], target: f64) -> RatioCrossing {
    let within = |e: Option<f64>| e.is_some_and(|e| e <= target);
    let Some(&(first, e0)) = points.first() else { return RatioCrossing::NoData };
    if !within(e0) {
        return RatioCrossing::Already { at: first, error: e0 };
    }
    let Some(i) = points.iter().position(|p| !within(p.1)) else {
        return RatioCrossing::Holds { up_to: points[points.len() - 1].0 };
    };
    let ((r0, e0), (r1, e1)) = (points[i - 1], points[i]);
    // ok: within(e0) holds, so e0 is set
    let e0 = e0.unwrap_or(target);
    let ratio = e1.map(|e1| {
        if e1 <= e0 {
            return r1;
        }
        r0 + (target - e0) / (e1 - e0) * (r1 - r0)
    });
    RatioCrossing::Crosses { ratio, below: r0, e_below: e0, above: r1, e_above: e1 }
}

fn pct(e: f64) -> String {
    format!("{:.2} %", 100.0 * e)
}

impl fmt::Display for RatioCrossing {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RatioCrossing::Crosses { ratio: Some(r), below, e_below, above, e_above } => write!(
                f,
                "exceeds the target above m_y/m_x ≈ {r:.2} (interpolated: {} at {below}, {} at \
                 {above})",
                pct(*e_below),
                e_above.map_or("fit failed".into(), pct)
            ),
            RatioCrossing::Crosses { ratio: None, below, above, .. } => write!(
                f,
                "exceeds the target between m_y/m_x = {below} and {above} (the fit failed at \
                 {above})"
            ),
            RatioCrossing::Holds { up_to } => {
                write!(f, "within the target over the whole sweep (up to m_y/m_x = {up_to})")
            }
            RatioCrossing::Already { at, error } => write!(
                f,
                "above the target already at m_y/m_x = {at} ({})",
                error.map_or("fit failed".into(), pct)
            ),
            RatioCrossing::NoData => write!(f, "no rows"),
        }
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn record(r: &AnisoRow) -> Vec<String> {
    let s = &r.row;
    vec![
        r.capture.name().into(),
        s.budget.to_string(),
        r.ratio.to_string(),
        r.m_x.to_string(),
        r.m_y.to_string(),
        s.poses.to_string(),
        s.rig_s.to_string(),
        s.wall_s.to_string(),
        opt(s.rms_error),
        opt(s.sample_rms_error),
        s.fit_model.clone(),
        s.status.name().into(),
        s.fit_status.clone(),
    ]
}

/// The sweep as a Markdown table: per (m_y/m_x, budget) both captures side by side.
pub struct AnisoTable<'a>(pub &'a [AnisoRow]);

impl fmt::Display for AnisoTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "| m_y/m_x | budget | (a) 3-axis poses | (a) rig time | (a) fit error | (b) 4-axis poses | (b) rig time | (b) fit error | (a)/(b) |"
        )?;
        writeln!(f, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        let e = |r: Option<&AnisoRow>| {
            r.map_or("—".to_string(), |r| {
                r.row.rms_error.map_or_else(|| r.row.status.name().to_string(), pct)
            })
        };
        let find = |c: Capture, ratio: f64, budget: u32| {
            self.0.iter().find(|r| r.capture == c && r.ratio == ratio && r.row.budget == budget)
        };
        let mut keys: Vec<(u32, f64)> = self.0.iter().map(|r| (r.row.budget, r.ratio)).collect();
        keys.dedup();
        for (budget, ratio) in keys {
            let a = find(Capture::ThreeAxisIsotropic, ratio, budget);
            let b = find(Capture::FourAxisAnisotropic, ratio, budget);
            let poses = |r: Option<&AnisoRow>| r.map_or("—".into(), |r| r.row.poses.to_string());
            let rig = |r: Option<&AnisoRow>| r.map_or("—".into(), |r| hms(r.row.rig_s));
            let quotient = match (a.and_then(|r| r.row.rms_error), b.and_then(|r| r.row.rms_error))
            {
                (Some(x), Some(y)) if y > 0.0 => format!("{:.1}×", x / y),
                _ => "—".into(),
            };
            writeln!(
                f,
                "| {ratio} | {budget} | {} | {} | {} | {} | {} | {} | {quotient} |",
                poses(a),
                rig(a),
                e(a),
                poses(b),
                rig(b),
                e(b)
            )?;
        }
        Ok(())
    }
}

/// anisotropy.txt and the CLI's summary: what was swept, the table, the crossings.
pub struct SummaryText<'a> {
    pub study: &'a AnisoStudy,
    pub outcome: &'a AnisoOutcome,
}

impl fmt::Display for SummaryText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.study;
        writeln!(
            f,
            "Anisotropy sweep of {} with m_x = {} (tangent as the material's), {} plans: fit \
             error = RMS relative error of f·cos θi against the truth over a {}° validation set \
             turned to every sample-frame φi in {}° steps over 0…360°.",
            s.material,
            s.m_x,
            s.strategy.name(),
            s.validation_step_deg,
            s.validation_phi_i_step_deg
        )?;
        writeln!(
            f,
            "(a) three-axis capture (φi = 0 on the sample) + isotropic fit; (b) four-axis \
             capture ({} sample azimuths) + cook-torrance-aniso fit.",
            super::AZIMUTHS
        )?;
        writeln!(f)?;
        write!(f, "{}", AnisoTable(&self.outcome.rows))?;
        writeln!(f)?;
        for (budget, a, b) in &self.outcome.crossings {
            writeln!(f, "budget {budget}: (a) {a}")?;
            writeln!(f, "{:>width$}(b) {b}", "", width = 8 + budget.to_string().len())?;
        }
        writeln!(f, "target: {} fit error", pct(s.target_error))
    }
}

/// Writes anisotropy.csv, anisotropy.png (error against m_y/m_x), anisotropy_rig_time.png
/// (rig time against error through the budgets, at the smallest and largest m_y/m_x) and
/// anisotropy.txt into the study's directory.
pub fn write_outputs(
    study: &AnisoStudy,
    outcome: &AnisoOutcome,
) -> Result<Vec<PathBuf>, TradeoffError> {
    let dir = &study.out;
    let csv_path = dir.join("anisotropy.csv");
    let csv_err = |source| TradeoffError::Csv { path: csv_path.clone(), source };
    let mut w = csv::Writer::from_path(&csv_path).map_err(csv_err)?;
    w.write_record(ANISO_HEADER).map_err(csv_err)?;
    for r in &outcome.rows {
        w.write_record(record(r)).map_err(csv_err)?;
    }
    w.flush().map_err(io_err(&csv_path))?;
    let several = study.budgets.len() > 1;
    let series = |r: &AnisoRow| {
        if several {
            format!("{} (budget {})", r.capture.name(), r.row.budget)
        } else {
            r.capture.name().to_string()
        }
    };
    let sweep: Vec<RoughnessRow> = outcome
        .rows
        .iter()
        .map(|r| RoughnessRow { strategy: series(r), roughness: r.ratio, error: r.row.rms_error })
        .collect();
    let palette = Capture::BOTH.map(Capture::name);
    let text = SweepText {
        caption: "Fit error against anisotropy m_y/m_x: three-axis isotropic vs four-axis",
        x_desc: "anisotropy m_y / m_x of the truth (m_x fixed)",
    };
    let chart = dir.join("anisotropy.png");
    let target = Some(study.target_error);
    let style = ChartStyle { size: study.chart_size, palette: &palette, target };
    sweep_chart_styled(&sweep, text, &chart, style)?;
    let (lo, hi) =
        study.ratios.iter().fold((f64::MAX, f64::MIN), |(a, b), &r| (a.min(r), b.max(r)));
    let timed: Vec<TradeoffRow> = outcome
        .rows
        .iter()
        .filter(|r| r.ratio == lo || r.ratio == hi)
        .map(|r| TradeoffRow {
            strategy: format!("{}, m_y/m_x = {}", r.capture.name(), r.ratio),
            budget: r.row.budget,
            rig_s: r.row.rig_s,
            error: r.row.rms_error,
        })
        .collect();
    let timed_chart = dir.join("anisotropy_rig_time.png");
    tradeoff_chart_styled(&timed, &timed_chart, ChartStyle { palette: &[], ..style })?;
    let summary = dir.join("anisotropy.txt");
    let text = SummaryText { study, outcome }.to_string();
    std::fs::write(&summary, text).map_err(io_err(&summary))?;
    Ok(vec![csv_path, chart, timed_chart, summary])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crossing_is_interpolated_linearly_and_named_when_there_is_none() {
        // 1 % at 1, 25 % at 4: the line through them meets 5 % at 1 + 3 · 4/24 = 1.5.
        let p = [(1.0, Some(0.01)), (4.0, Some(0.25)), (8.0, Some(0.6))];
        let RatioCrossing::Crosses { ratio: Some(r), below, above, .. } = ratio_crossing(&p, 0.05)
        else {
            panic!("{:?}", ratio_crossing(&p, 0.05))
        };
        assert!((r - 1.5).abs() < 1e-12 && below == 1.0 && above == 4.0, "{r}");
        assert!(ratio_crossing(&p, 0.05).to_string().contains("≈ 1.50"));
        assert_eq!(ratio_crossing(&p, 0.7), RatioCrossing::Holds { up_to: 8.0 });
        let a = ratio_crossing(&p, 0.005);
        assert_eq!(a, RatioCrossing::Already { at: 1.0, error: Some(0.01) });
        let failed = [(1.0, Some(0.01)), (2.0, None)];
        let c = ratio_crossing(&failed, 0.05);
        assert!(matches!(c, RatioCrossing::Crosses { ratio: None, above, .. } if above == 2.0));
        assert_eq!(ratio_crossing(&[], 0.05), RatioCrossing::NoData);
    }
}
