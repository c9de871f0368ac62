//! The trade-off study's charts (issue 8): rig time against error, log-log, one line per
//! strategy with the Pareto front marked; and error against Beckmann roughness m, one line per
//! strategy. Failed cells are crosses on the top edge; a strategy's colour comes from its name
//! (the palette), never from which series happen to have points. Owns the drawing and the
//! Pareto rule; the study that produces the rows is `tradeoff`'s.

use std::path::Path;

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::axes::{
    legend_corner, place_labels, LabelSpec, LogTicks, PxBox, MIN_LABEL_GAP_X_PX as GAP_X,
    MIN_LABEL_GAP_Y_PX as GAP_Y,
};
use super::{caption_style, label_style, render_png, series_color, AxesMap, ChartError, FONT};

/// Default size of the study charts, pixels.
pub const STUDY_CHART_SIZE: (u32, u32) = (1000, 700);

/// One (strategy, budget) cell of the trade-off study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TradeoffRow {
    pub strategy: String,
    /// Sample budget (poses).
    pub budget: u32,
    /// Simulated rig time of the capture, seconds (0 when nothing was captured).
    pub rig_s: f64,
    /// Error against ground truth (e.g. RMS relative error of f·cos θi), a fraction; `None`:
    /// the cell has no fit (fit failed, not converged, budget unreachable) — drawn as a cross
    /// on the top edge.
    pub error: Option<f64>,
}

/// One (strategy, roughness) cell of the failure study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoughnessRow {
    pub strategy: String,
    /// Beckmann m of the simulated material.
    pub roughness: f64,
    /// Error against ground truth, a fraction; `None`: no fit (a cross on the top edge).
    pub error: Option<f64>,
}

fn plottable(a: f64, b: f64) -> bool {
    a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0
}

/// The row's (x, error) when it has a plottable error.
fn point(x: f64, error: Option<f64>) -> Option<(f64, f64)> {
    error.filter(|e| plottable(x, *e)).map(|e| (x, e))
}

/// Indices of the rows on the Pareto front of (rig time, error), both minimized: a row is on
/// the front unless another row is at least as good in both and strictly better in one (so of
/// two rows with the same rig time only the lower error is on it). Sorted by rig time. Rows
/// with no error (failed), non-finite or non-positive values take no part.
pub fn pareto_front(rows: &[TradeoffRow]) -> Vec<usize> {
    let ok: Vec<(usize, (f64, f64))> =
        rows.iter().enumerate().filter_map(|(i, r)| Some((i, point(r.rig_s, r.error)?))).collect();
    let mut front: Vec<(usize, (f64, f64))> = ok
        .iter()
        .copied()
        .filter(|&(_, (ra, ea))| {
            !ok.iter().any(|&(_, (rb, eb))| rb <= ra && eb <= ea && (rb < ra || eb < ea))
        })
        .collect();
    front.sort_by(|a, b| a.1 .0.total_cmp(&b.1 .0));
    front.into_iter().map(|(i, _)| i).collect()
}

/// Each strategy of `names` with its colour: a name in `palette` gets `series_color` of its
/// index there, whatever else is plotted; names not in it follow the palette in first-seen
/// order. Listed in palette order, then the rest.
pub(crate) fn strategy_colors<'a>(
    palette: &[&str],
    names: impl Iterator<Item = &'a str>,
) -> Vec<(String, RGBColor)> {
    let mut seen: Vec<&str> = Vec::new();
    for n in names {
        if !seen.contains(&n) {
            seen.push(n);
        }
    }
    let mut out: Vec<(String, RGBColor)> = palette
        .iter()
        .enumerate()
        .filter(|(_, p)| seen.contains(p))
        .map(|(i, p)| (p.to_string(), series_color(i)))
        .collect();
    let extra = seen.iter().filter(|n| !palette.contains(n));
    out.extend(extra.enumerate().map(|(k, n)| (n.to_string(), series_color(palette.len() + k))));
    out
}

/// A log range covering `values` with a margin of a factor 1.5 each side.
fn log_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0_f64), |(l, h), v| (l.min(v), h.max(v)));
    if hi == 0.0 {
        return None;
    }
    let (lo, hi) = if lo == hi { (lo / 2.0, hi * 2.0) } else { (lo, hi) };
    Some((lo / 1.5, hi * 1.5))
}

/// Pixels of the top edge band where failed cells are crossed: this far below the top.
const FAIL_ROW_PX: i32 = 10;

/// One strategy's line: name, colour, and its (x, error, point label) in x order.
type Series = (String, RGBColor, Vec<(f64, f64, String)>);

/// What one study chart shows, in data units, before drawing.
struct Layout<'a> {
    caption: &'a str,
    x_desc: &'a str,
    y_desc: &'a str,
    /// (x, error) points per strategy with the x label of each, in x order.
    series: Vec<Series>,
    /// Failed cells that have an x: (colour, x, label).
    failed: Vec<(RGBColor, f64, String)>,
    /// Failed cells with no x (nothing captured): their description.
    unplaced: Vec<String>,
    /// Pareto front points (trade-off chart only).
    front: Vec<(f64, f64)>,
    target: Option<f64>,
    /// Preferred x tick values (the swept m values), used when they do not crowd.
    x_ticks_at: Vec<f64>,
}

/// One cell of a study as its chart sees it.
struct StudyCell {
    /// Where it sits on the x axis (rig time, or m).
    x: f64,
    /// Its error; `None` when the cell failed.
    error: Option<f64>,
    /// The point's label (its budget), or empty.
    label: String,
    /// How to list a failed cell that has no x under the chart (`None`: not listed).
    unplaced: Option<String>,
}

impl<'a> Layout<'a> {
    /// An empty chart with its captions, the error (y) axis a fit error, and a dashed `target`
    /// line where one is asked for.
    fn new(caption: &'a str, x_desc: &'a str, target: Option<f64>) -> Layout<'a> {
        Layout {
            caption,
            x_desc,
            y_desc: "fit error: RMS relative error (%)",
            series: Vec::new(),
            failed: Vec::new(),
            unplaced: Vec::new(),
            front: Vec::new(),
            target,
            x_ticks_at: Vec::new(),
        }
    }

    /// Adds a line per strategy of `rows` (`strategy` of a row), coloured by `palette` (see
    /// [`strategy_colors`]), each row a cell by `cell`.
    fn add_strategies<R>(
        &mut self,
        palette: &[&str],
        rows: &[R],
        strategy: impl Fn(&R) -> &str,
        cell: impl Fn(&R) -> StudyCell,
    ) {
        for (name, color) in strategy_colors(palette, rows.iter().map(&strategy)) {
            let cells = rows.iter().filter(|r| strategy(r) == name).map(&cell).collect();
            self.add_strategy(name, color, cells);
        }
    }

    /// Adds one strategy's line: cells with a plottable error join it in x order; a failed
    /// cell with a usable x becomes a cross on the top edge, one without is listed under the
    /// chart.
    fn add_strategy(&mut self, name: String, color: RGBColor, cells: Vec<StudyCell>) {
        let mut pts: Vec<(f64, f64, String)> = Vec::new();
        for c in cells {
            match point(c.x, c.error) {
                Some((x, e)) => pts.push((x, e, c.label)),
                None if c.x.is_finite() && c.x > 0.0 => self.failed.push((color, c.x, c.label)),
                None => self.unplaced.extend(c.unplaced),
            }
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        self.series.push((name, color, pts));
    }
}

/// Draws a study chart of `layout` into `path`; the axes map of its plotting area.
fn draw(layout: Layout<'_>, path: &Path, size: (u32, u32)) -> Result<AxesMap, ChartError> {
    let pts = || layout.series.iter().flat_map(|s| s.2.iter());
    let no_data = || ChartError::NoData {
        path: path.to_path_buf(),
        reason: "no row with a positive, finite x and either an error or a failure".into(),
    };
    let x = log_range(pts().map(|p| p.0).chain(layout.failed.iter().map(|f| f.1)))
        .ok_or_else(no_data)?;
    // The error axis spans the data and the target, or a default decade pair when every cell
    // failed; the top band above the data holds the failure crosses.
    // The target joins the range when it is within a factor 10 of the data (else the data
    // would be squeezed into a sliver); otherwise the legend says where it lies.
    let data_y = log_range(pts().map(|p| p.1));
    let target_on_chart =
        layout.target.filter(|t| data_y.is_none_or(|(lo, hi)| *t <= hi * 10.0 && *t >= lo / 10.0));
    let y = log_range(pts().map(|p| p.1).chain(target_on_chart)).unwrap_or((1e-3, 1.0));
    let y = if layout.failed.is_empty() { y } else { (y.0, y.1 * 1.3) };
    let (w, h) = (f64::from(size.0), f64::from(size.1));
    let x_ticks = LogTicks::at(&layout.x_ticks_at, x.0, x.1, 1.0, w - 110.0, GAP_X);
    let y_ticks = LogTicks::new(y.0, y.1, 100.0, h - 130.0, GAP_Y);
    let bottom = if layout.unplaced.is_empty() { 50 } else { 72 };
    render_png(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(layout.caption, caption_style())
            .margin(14)
            .x_label_area_size(bottom)
            .y_label_area_size(72)
            .build_cartesian_2d(
                (x.0..x.1).log_scale().with_key_points(x_ticks.values.clone()),
                (y.0..y.1).log_scale().with_key_points(y_ticks.values.clone()),
            )?;
        let fx = |v: &f64| x_ticks.label(*v);
        let fy = |v: &f64| y_ticks.label(*v);
        chart
            .configure_mesh()
            .x_desc(layout.x_desc)
            .y_desc(layout.y_desc)
            .label_style(label_style())
            .axis_desc_style((FONT, 15))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .bold_line_style(RGBColor(225, 225, 225))
            .light_line_style(TRANSPARENT)
            .draw()?;
        let map = AxesMap::from_area(chart.plotting_area().get_pixel_range(), x, y, true, true);
        let top = map.py.0 + FAIL_ROW_PX;
        // Everything the legend must not cover, in pixels.
        let mut occupied: Vec<(i32, i32)> = Vec::new();
        let gray = RGBColor(120, 120, 120);
        let mut legend: Vec<String> = Vec::new();
        if let Some(t) = layout.target {
            let pct = super::axes::tick_label(100.0 * t);
            if target_on_chart.is_some() {
                let style = ShapeStyle::from(gray).stroke_width(1);
                legend.push(format!("target: {pct} % error (dashed)"));
                chart
                    .draw_series(DashedLineSeries::new([(x.0, t), (x.1, t)], 8, 5, style))?
                    .label(legend[legend.len() - 1].clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], gray));
            } else {
                let side = if data_y.is_some_and(|(_, hi)| t > hi) { "above" } else { "below" };
                legend.push(format!("target {pct} % error: off the chart, {side} every point"));
                chart
                    .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                    .label(legend[legend.len() - 1].clone())
                    .legend(move |(x, y)| {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (8, 0)], gray)
                            + PathElement::new(vec![(12, 0), (20, 0)], gray)
                    });
            }
        }
        if !layout.front.is_empty() {
            let band = gray.mix(0.45).stroke_width(8);
            legend.push("Pareto front (circled)".into());
            chart
                .draw_series(LineSeries::new(layout.front.clone(), band))?
                .label("Pareto front (circled)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], band));
            chart.draw_series(
                layout.front.iter().map(|&p| Circle::new(p, 8, BLACK.stroke_width(2))),
            )?;
        }
        // Point labels: placed clear of the points, the front's circles, the lines and each
        // other.
        let mut obstacles: Vec<(PxBox, u32)> = Vec::new();
        for (_, _, pts) in &layout.series {
            let px: Vec<(i32, i32)> = pts.iter().map(|p| map.to_pixel(p.0, p.1)).collect();
            obstacles.extend(px.iter().map(|a| ((a.0 - 5, a.1 - 5, a.0 + 5, a.1 + 5), 5)));
            for w in px.windows(2) {
                let (a, b) = (w[0], w[1]);
                obstacles.extend((1..12).map(|k| {
                    let c = (a.0 + (b.0 - a.0) * k / 12, a.1 + (b.1 - a.1) * k / 12);
                    ((c.0 - 2, c.1 - 2, c.0 + 2, c.1 + 2), 1)
                }));
            }
        }
        for p in &layout.front {
            let a = map.to_pixel(p.0, p.1);
            obstacles.push(((a.0 - 10, a.1 - 10, a.0 + 10, a.1 + 10), 5));
        }
        let anchors: Vec<LabelSpec> = layout
            .series
            .iter()
            .flat_map(|s| s.2.iter())
            .filter(|p| !p.2.is_empty())
            .map(|p| (map.to_pixel(p.0, p.1), (7 * p.2.len() as i32, 12)))
            .collect();
        let area = (map.px.0, map.py.0 + 2 * FAIL_ROW_PX, map.px.1, map.py.1);
        let mut offsets = place_labels(&anchors, &obstacles, area).into_iter();
        for (a, (w, h)) in &anchors {
            occupied.extend([*a, (a.0 - w, a.1 - h - 5), (a.0 + w + 6, a.1 + h + 5)]);
        }
        for (name, color, pts) in &layout.series {
            let color = *color;
            let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
            legend.push(name.clone());
            chart
                .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))?
                .label(name.clone())
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (20, 0)], color.stroke_width(2))
                        + Circle::new((10, 0), 4, color.filled())
                });
            chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
            let text = (FONT, 12).into_font().color(&color);
            let labelled: Vec<(f64, f64, String, (i32, i32))> = pts
                .iter()
                .filter(|p| !p.2.is_empty())
                .map(|p| (p.0, p.1, p.2.clone(), offsets.next().unwrap_or((6, -17))))
                .collect();
            chart.draw_series(labelled.into_iter().map(|(x, y, label, off)| {
                EmptyElement::at((x, y)) + Text::new(label, off, text.clone())
            }))?;
            occupied.extend(pts.iter().map(|p| map.to_pixel(p.0, p.1)));
            for w in line.windows(2) {
                let (a, b) = (map.to_pixel(w[0].0, w[0].1), map.to_pixel(w[1].0, w[1].1));
                occupied
                    .extend((1..8).map(|k| (a.0 + (b.0 - a.0) * k / 8, a.1 + (b.1 - a.1) * k / 8)));
            }
        }
        if !layout.failed.is_empty() {
            for (color, fx, label) in &layout.failed {
                let col = map.to_pixel(*fx, y.1).0;
                let cross = Cross::new((col, top), 6, color.stroke_width(3));
                root.draw(&cross)?;
                let text = (FONT, 12).into_font().color(color);
                root.draw(&Text::new(label.clone(), (col + 9, top - 5), text))?;
                occupied.extend([(col, top), (col + 9 + 7 * label.len() as i32, top)]);
            }
            legend.push("fit failed (cross on the top edge)".into());
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label("fit failed (cross on the top edge)")
                .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(3)));
        }
        if !layout.unplaced.is_empty() {
            let note = format!("no capture, not placed: {}", layout.unplaced.join("; "));
            root.draw(&Text::new(note, (14, size.1 as i32 - 22), (FONT, 13).into_font()))?;
        }
        // plotters' legend box: 30 px of key, 10 px margins, ~8 px a character, ~19 px a row.
        let longest = legend.iter().map(|l| l.chars().count()).max().unwrap_or(0) as i32;
        let legend_px = (8 * longest + 50, 19 * legend.len() as i32 + 20);
        chart
            .configure_series_labels()
            .position(legend_corner(&map, &occupied, legend_px))
            .label_font(label_style())
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()?;
        Ok(map)
    })
}

/// How a study chart is drawn: its size in pixels, each strategy's colour by name (see
/// [`strategy_colors`]; empty: first-seen order) and a target error (a fraction) drawn as a
/// dashed line.
#[derive(Clone, Copy, Debug)]
pub struct ChartStyle<'a> {
    pub size: (u32, u32),
    pub palette: &'a [&'a str],
    pub target: Option<f64>,
}

impl Default for ChartStyle<'_> {
    fn default() -> Self {
        ChartStyle { size: STUDY_CHART_SIZE, palette: &[], target: None }
    }
}

/// `tradeoff.png`: rig time against error (log-log), one line per strategy through its budgets,
/// each point labelled with its budget, the Pareto front drawn under them and circled.
pub fn tradeoff_chart(rows: &[TradeoffRow], path: &Path) -> Result<AxesMap, ChartError> {
    tradeoff_chart_styled(rows, path, ChartStyle::default())
}

/// [`tradeoff_chart`] in a chosen [`ChartStyle`]. Failed cells with a rig time are crosses on
/// the top edge at their rig time (legend "fit failed"); ones with none are listed under the
/// chart.
pub fn tradeoff_chart_styled(
    rows: &[TradeoffRow],
    path: &Path,
    style: ChartStyle,
) -> Result<AxesMap, ChartError> {
    let labels = ("Rig time against fit error, per strategy", "fit error: RMS relative error (%)");
    tradeoff_chart_labelled(rows, path, style, labels)
}

/// [`tradeoff_chart_styled`] of another error than the fit's: `labels` = (caption, y axis).
pub fn tradeoff_chart_labelled(
    rows: &[TradeoffRow],
    path: &Path,
    style: ChartStyle,
    labels: (&str, &str),
) -> Result<AxesMap, ChartError> {
    let mut layout = Layout::new(labels.0, "simulated rig time (s)", style.target);
    layout.y_desc = labels.1;
    layout.front = pareto_front(rows)
        .into_iter()
        .filter_map(|i| point(rows[i].rig_s, rows[i].error))
        .collect();
    layout.add_strategies(
        style.palette,
        rows,
        |r| &r.strategy,
        |r| StudyCell {
            x: r.rig_s,
            error: r.error,
            label: r.budget.to_string(),
            unplaced: Some(format!("{} budget {}", r.strategy, r.budget)),
        },
    );
    draw(layout, path, style.size)
}

/// The roughness chart: error against Beckmann m (log-log, m from the rows, e.g. 0.02…0.8), one
/// line per strategy — where the specular peak gets narrower than a strategy's sampling step,
/// its error climbs.
pub fn roughness_chart(rows: &[RoughnessRow], path: &Path) -> Result<AxesMap, ChartError> {
    roughness_chart_styled(rows, path, ChartStyle::default())
}

/// [`roughness_chart`] in a chosen [`ChartStyle`]; failed cells are crosses on the top edge at
/// their m. The x ticks are the swept m values where they do not crowd.
pub fn roughness_chart_styled(
    rows: &[RoughnessRow],
    path: &Path,
    style: ChartStyle,
) -> Result<AxesMap, ChartError> {
    let text = SweepText {
        caption: "Fit error against roughness m, per strategy",
        x_desc: "Beckmann roughness m (dimensionless; narrower specular peak to the left)",
    };
    sweep_chart_styled(rows, text, path, style)
}

/// The words of a sweep chart: its caption and what its x axis is.
#[derive(Clone, Copy, Debug)]
pub struct SweepText<'a> {
    pub caption: &'a str,
    pub x_desc: &'a str,
}

/// [`roughness_chart_styled`] of any swept parameter (log-log): each row's `roughness` is its
/// x value (e.g. the anisotropy m_y/m_x), `text` names the chart and that axis.
pub fn sweep_chart_styled(
    rows: &[RoughnessRow],
    text: SweepText<'_>,
    path: &Path,
    style: ChartStyle,
) -> Result<AxesMap, ChartError> {
    let mut layout = Layout::new(text.caption, text.x_desc, style.target);
    layout.x_ticks_at =
        rows.iter().map(|r| r.roughness).filter(|m| m.is_finite() && *m > 0.0).collect();
    layout.x_ticks_at.sort_by(f64::total_cmp);
    layout.x_ticks_at.dedup();
    layout.add_strategies(
        style.palette,
        rows,
        |r| &r.strategy,
        |r| StudyCell { x: r.roughness, error: r.error, label: String::new(), unplaced: None },
    );
    draw(layout, path, style.size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_follow_the_palette_not_the_plotted_series() {
        let palette = ["grid", "rusinkiewicz", "adaptive"];
        let all = strategy_colors(&palette, ["grid", "rusinkiewicz", "adaptive"].into_iter());
        let some = strategy_colors(&palette, ["adaptive", "rusinkiewicz"].into_iter());
        assert_eq!(all[1], ("rusinkiewicz".into(), series_color(1)));
        assert_eq!(some, vec![("rusinkiewicz".into(), series_color(1)), all[2].clone()]);
        // A name outside the palette comes after it.
        let other = strategy_colors(&palette, ["list", "grid"].into_iter());
        assert_eq!(other, vec![("grid".into(), series_color(0)), ("list".into(), series_color(3))]);
        // No palette: first-seen order.
        let plain = strategy_colors(&[], ["b", "a", "b"].into_iter());
        assert_eq!(plain, vec![("b".into(), series_color(0)), ("a".into(), series_color(1))]);
    }
}
