//! Polar plot of the in-plane slices: each slice's f as the radius (normalized to that slice's
//! largest measured value) at its signed θo from the normal, the light direction dashed. Owns
//! the polar layout only; the slices come from `slices`.

use std::path::Path;

use gonio_brdf::Brdf;
use plotters::prelude::*;

use super::slices::{fitted_curve, Slice};
use super::{caption_style, label_style, render_png, series_color, AxesMap, ChartError};

fn polar(theta_deg: f64, r: f64) -> (f64, f64) {
    let t = theta_deg.to_radians();
    (r * t.sin(), r * t.cos())
}

/// Draws the polar plot of the in-plane `slices` to a `size` PNG at `path`. The normal points
/// up, the specular side is right.
pub(super) fn polar_chart(
    slices: &[Slice],
    fit: Option<&dyn Brdf>,
    path: &Path,
    size: (u32, u32),
) -> Result<AxesMap, ChartError> {
    render_png(path, size, |root| {
        let area = root.titled("Polar plot: radius = f / max f of each slice", caption_style())?;
        // Equal scales on x and y, so circles stay circles: widen whichever span is short.
        const MARGIN: u32 = 12;
        let (w, h) = area.dim_in_pixel();
        let aspect = f64::from(w.saturating_sub(2 * MARGIN).max(1))
            / f64::from(h.saturating_sub(2 * MARGIN).max(1));
        let (mut xs, mut ys) = (2.3, 1.2);
        if ys * aspect < xs {
            ys = xs / aspect;
        } else {
            xs = ys * aspect;
        }
        let (x, y) = ((-xs / 2.0, xs / 2.0), (-0.05, ys - 0.05));
        let mut chart =
            ChartBuilder::on(&area).margin(MARGIN).build_cartesian_2d(x.0..x.1, y.0..y.1)?;
        let grid = RGBColor(200, 200, 200);
        for r in [0.25, 0.5, 0.75, 1.0] {
            let arc: Vec<_> = (-90..=90).map(|t| polar(f64::from(t), r)).collect();
            chart.draw_series(LineSeries::new(arc, grid))?;
        }
        for t in (-90..=90).step_by(30) {
            let t = f64::from(t);
            chart.draw_series(LineSeries::new(vec![(0.0, 0.0), polar(t, 1.05)], grid))?;
            let (lx, ly) = polar(t, 1.1);
            chart.draw_series(std::iter::once(Text::new(
                format!("{t}°"),
                (lx - 0.04, ly + 0.03),
                label_style(),
            )))?;
        }
        for (k, s) in slices.iter().enumerate() {
            let color = series_color(k);
            let max = s.points.iter().map(|p| p.f).fold(0.0_f64, f64::max);
            if max <= 0.0 {
                continue;
            }
            // Light direction: on the negative (light) side at θi.
            let light: Vec<_> =
                (0..=20).step_by(2).map(|j| polar(-s.theta_i_deg, f64::from(j) / 20.0)).collect();
            for seg in light.chunks(2) {
                chart.draw_series(LineSeries::new(seg.to_vec(), color.mix(0.6)))?;
            }
            if let Some(m) = fit {
                let curve: Vec<_> = fitted_curve(m, s.theta_i_deg)
                    .into_iter()
                    .map(|(t, f)| polar(t, (f / max).min(1.1)))
                    .collect();
                chart.draw_series(LineSeries::new(curve, color.stroke_width(2)))?;
            }
            chart
                .draw_series(s.points.iter().filter(|p| p.f > 0.0).map(|p| {
                    Circle::new(polar(p.theta_o_signed_deg, p.f / max), 3, color.filled())
                }))?
                .label(format!("θi = {}° (max f = {:.3} 1/sr)", s.theta_i_deg, max))
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        super::draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        let area = chart.plotting_area().get_pixel_range();
        Ok(AxesMap::from_area(area, x, y, false, false))
    })
}
