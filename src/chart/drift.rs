//! `drift.png`: the run's sentinel series — each sentinel's ratio to the first (per channel,
//! ±1σ error bars) against rig time, with the lines the samples are corrected by; flagged
//! sentinels (left out of the correction) hollow. Owns this chart only; the ratios are
//! `store::drift`'s.

use std::path::Path;

use plotters::prelude::*;

use super::{caption_style, label_style, render_png, tick, AxesMap, ChartError, FONT};
use crate::store::drift::ratios;
use crate::store::Sentinel;

/// The channels' names and colours.
const CHANNELS: [(&str, RGBColor); 3] = [
    ("R", RGBColor(0xd6, 0x27, 0x28)),
    ("G", RGBColor(0x2c, 0xa0, 0x2c)),
    ("B", RGBColor(0x1f, 0x77, 0xb4)),
];

/// Draws the sentinel ratios of `series` against rig time (minutes) to a `size` PNG at `path`.
/// `NoData` when the run has no usable sentinel.
pub fn drift_chart(
    series: &[Sentinel],
    path: &Path,
    size: (u32, u32),
) -> Result<AxesMap, ChartError> {
    let points = ratios(series);
    if points.is_empty() {
        return Err(ChartError::NoData {
            path: path.to_path_buf(),
            reason: "the run has no usable sentinel poses ([capture] sentinel_every)".into(),
        });
    }
    let minutes = |t: f64| t / 60.0;
    let t_max = points.iter().map(|p| minutes(p.rig_time_s)).fold(1.0_f64, f64::max) * 1.05;
    let (mut lo, mut hi) = (1.0_f64, 1.0_f64);
    for p in points.iter().filter(|p| p.used) {
        for c in 0..3 {
            lo = lo.min(p.ratio[c] - p.std[c]);
            hi = hi.max(p.ratio[c] + p.std[c]);
        }
    }
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let (x, y) = ((0.0, t_max), (lo - pad, hi + pad));
    render_png(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Lamp drift: sentinel ratio to the first sentinel", caption_style())
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
        chart
            .configure_mesh()
            .x_desc("rig time (min)")
            .y_desc("S / S₀")
            .label_style(label_style())
            .axis_desc_style((FONT, 15))
            .x_label_formatter(&tick)
            .y_label_formatter(&|v: &f64| format!("{v:.4}"))
            .x_labels(10)
            .y_labels(10)
            .draw()?;
        chart.draw_series(LineSeries::new(vec![(x.0, 1.0), (x.1, 1.0)], BLACK))?;
        for (c, (name, color)) in CHANNELS.into_iter().enumerate() {
            let used: Vec<_> = points.iter().filter(|p| p.used).collect();
            for pair in used.windows(2).filter(|w| w[0].session == w[1].session) {
                let line = pair.iter().map(|p| (minutes(p.rig_time_s), p.ratio[c]));
                chart.draw_series(LineSeries::new(line, color.mix(0.5)))?;
            }
            for p in &points {
                let t = minutes(p.rig_time_s);
                let (a, b) = (p.ratio[c] - p.std[c], p.ratio[c] + p.std[c]);
                chart
                    .draw_series(std::iter::once(PathElement::new(vec![(t, a), (t, b)], color)))?;
            }
            chart
                .draw_series(points.iter().map(|p| {
                    let style = if p.used { color.filled() } else { color.stroke_width(1) };
                    Circle::new((minutes(p.rig_time_s), p.ratio[c]), 3, style)
                }))?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        super::draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        let area = chart.plotting_area().get_pixel_range();
        Ok(AxesMap::from_area(area, x, y, false, false))
    })
}
