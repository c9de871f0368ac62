//! The trade-off study's charts (issue 8): rig time against error, log-log, one line per
//! strategy with the Pareto front marked; and error against Beckmann roughness m, one line per
//! strategy. Owns the drawing and the Pareto rule; the study that produces the rows is the lead's.

use std::path::Path;

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::{
    caption_style, label_style, log_tick, render_png, series_color, AxesMap, ChartError, FONT,
};

/// Default size of the study charts, pixels.
pub const STUDY_CHART_SIZE: (u32, u32) = (1000, 700);

/// One (strategy, budget) cell of the trade-off study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TradeoffRow {
    pub strategy: String,
    /// Sample budget (poses).
    pub budget: u32,
    /// Simulated rig time of the capture, seconds.
    pub rig_s: f64,
    /// Error against ground truth (e.g. RMS relative error of f·cos θi), a fraction.
    pub error: f64,
}

/// One (strategy, roughness) cell of the failure study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoughnessRow {
    pub strategy: String,
    /// Beckmann m of the simulated material.
    pub roughness: f64,
    /// Error against ground truth, a fraction.
    pub error: f64,
}

fn plottable(a: f64, b: f64) -> bool {
    a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0
}

/// Indices of the rows on the Pareto front of (rig time, error), both minimized: no other row
/// is at least as good in both and better in one. Sorted by rig time. Rows with non-finite or
/// non-positive values take no part.
pub fn pareto_front(rows: &[TradeoffRow]) -> Vec<usize> {
    let ok: Vec<usize> =
        (0..rows.len()).filter(|&i| plottable(rows[i].rig_s, rows[i].error)).collect();
    let mut front: Vec<usize> = ok
        .iter()
        .copied()
        .filter(|&i| {
            let a = &rows[i];
            !ok.iter().any(|&j| {
                let b = &rows[j];
                b.rig_s <= a.rig_s && b.error <= a.error && (b.rig_s < a.rig_s || b.error < a.error)
            })
        })
        .collect();
    front.sort_by(|&a, &b| rows[a].rig_s.total_cmp(&rows[b].rig_s));
    front
}

/// Strategies in first-seen order.
fn strategies<'a>(names: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for n in names {
        if !out.contains(&n) {
            out.push(n);
        }
    }
    out
}

/// A log range covering `values` with a margin of a factor 1.5 each side.
fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, 0.0_f64), |(l, h), v| (l.min(v), h.max(v)));
    let (lo, hi) = if lo == hi { (lo / 2.0, hi * 2.0) } else { (lo, hi) };
    (lo / 1.5, hi * 1.5)
}

/// `tradeoff.png`: rig time against error (log-log), one line per strategy through its budgets,
/// each point labelled with its budget, the Pareto front drawn under them and circled.
pub fn tradeoff_chart(rows: &[TradeoffRow], path: &Path) -> Result<AxesMap, ChartError> {
    tradeoff_chart_sized(rows, path, STUDY_CHART_SIZE)
}

/// [`tradeoff_chart`] at a chosen size.
pub fn tradeoff_chart_sized(
    rows: &[TradeoffRow],
    path: &Path,
    size: (u32, u32),
) -> Result<AxesMap, ChartError> {
    let good: Vec<&TradeoffRow> = rows.iter().filter(|r| plottable(r.rig_s, r.error)).collect();
    if good.is_empty() {
        return Err(ChartError::NoData {
            path: path.to_path_buf(),
            reason: "no row with a positive, finite rig time and error".into(),
        });
    }
    let x = log_range(good.iter().map(|r| r.rig_s));
    let y = log_range(good.iter().map(|r| r.error));
    let front = pareto_front(rows);
    render_png(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Rig time against error, per strategy", caption_style())
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d((x.0..x.1).log_scale(), (y.0..y.1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("rig time (s)")
            .y_desc("error against ground truth")
            .label_style(label_style())
            .axis_desc_style((FONT, 15))
            .x_label_formatter(&log_tick)
            .y_label_formatter(&log_tick)
            .light_line_style(TRANSPARENT)
            .x_labels(20)
            .y_labels(20)
            .draw()?;
        let front_pts: Vec<(f64, f64)> =
            front.iter().map(|&i| (rows[i].rig_s, rows[i].error)).collect();
        let gray = RGBColor(120, 120, 120);
        chart
            .draw_series(LineSeries::new(front_pts.clone(), gray.mix(0.45).stroke_width(8)))?
            .label("Pareto front")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], gray.mix(0.45).stroke_width(8))
            });
        chart.draw_series(front_pts.iter().map(|&p| Circle::new(p, 8, BLACK.stroke_width(2))))?;
        for (k, name) in
            strategies(good.iter().map(|r| r.strategy.as_str())).into_iter().enumerate()
        {
            let color = series_color(k);
            let mut pts: Vec<&TradeoffRow> =
                good.iter().copied().filter(|r| r.strategy == name).collect();
            pts.sort_by(|a, b| a.rig_s.total_cmp(&b.rig_s));
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|r| (r.rig_s, r.error)),
                    color.stroke_width(2),
                ))?
                .label(name.to_string())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart.draw_series(
                pts.iter().map(|r| Circle::new((r.rig_s, r.error), 4, color.filled())),
            )?;
            chart.draw_series(pts.iter().map(|r| {
                EmptyElement::at((r.rig_s, r.error))
                    + Text::new(format!("{}", r.budget), (6, -16), (FONT, 12).into_font())
            }))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(label_style())
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        let area = chart.plotting_area().get_pixel_range();
        Ok(AxesMap::from_area(area, x, y, true, true))
    })
}

/// The roughness chart: error against Beckmann m (log-log, m from the rows, e.g. 0.02…0.8), one
/// line per strategy — where the specular peak gets narrower than a strategy's sampling step,
/// its error climbs.
pub fn roughness_chart(rows: &[RoughnessRow], path: &Path) -> Result<AxesMap, ChartError> {
    roughness_chart_sized(rows, path, STUDY_CHART_SIZE)
}

/// [`roughness_chart`] at a chosen size.
pub fn roughness_chart_sized(
    rows: &[RoughnessRow],
    path: &Path,
    size: (u32, u32),
) -> Result<AxesMap, ChartError> {
    let good: Vec<&RoughnessRow> =
        rows.iter().filter(|r| plottable(r.roughness, r.error)).collect();
    if good.is_empty() {
        return Err(ChartError::NoData {
            path: path.to_path_buf(),
            reason: "no row with a positive, finite roughness and error".into(),
        });
    }
    // Whole decades of m, so the log axis labels its small-m end (where strategies fail); the
    // start is nudged below the decade because plotters rounds ln(0.01)/ln(10) up to −1.
    let (m0, m1) = log_range(good.iter().map(|r| r.roughness));
    let x = (10f64.powf((m0 * 1.5).log10().floor()) * 0.999, 10f64.powf((m1 / 1.5).log10().ceil()));
    let y = log_range(good.iter().map(|r| r.error));
    render_png(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Error against roughness m, per strategy", caption_style())
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d((x.0..x.1).log_scale(), (y.0..y.1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("Beckmann roughness m")
            .y_desc("error against ground truth")
            .label_style(label_style())
            .axis_desc_style((FONT, 15))
            .x_label_formatter(&log_tick)
            .y_label_formatter(&log_tick)
            .light_line_style(TRANSPARENT)
            .x_labels(20)
            .y_labels(10)
            .draw()?;
        for (k, name) in
            strategies(good.iter().map(|r| r.strategy.as_str())).into_iter().enumerate()
        {
            let color = series_color(k);
            let mut pts: Vec<(f64, f64)> = good
                .iter()
                .filter(|r| r.strategy == name)
                .map(|r| (r.roughness, r.error))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
                .label(name.to_string())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(label_style())
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        let area = chart.plotting_area().get_pixel_range();
        Ok(AxesMap::from_area(area, x, y, true, true))
    })
}
