//! Fit residuals against the half angle θh: (f − f_fit)/σ per channel for every sample, at its
//! measured angles, with the ±3σ band. Owns this chart only; the fit is `fit`'s.

use std::path::Path;

use gonio_brdf::Brdf;
use plotters::prelude::*;

use super::{caption_style, label_style, render_png, tick, AxesMap, ChartError, FONT};
use crate::sample::Sample;

/// θh (degrees) of a sample's measured pose: the angle between the normal and h = ωi + ωo.
pub(crate) fn theta_h_deg(s: &Sample) -> Option<f64> {
    let h = s.measured.wi() + s.measured.wo();
    (h.length() > 1e-12).then(|| h.normalize().z.clamp(-1.0, 1.0).acos().to_degrees())
}

/// Normalized residuals (θh in degrees, channel, (f − f_fit)/σ) of the samples with σ > 0.
pub fn residuals(samples: &[Sample], fit: &dyn Brdf) -> Vec<(f64, usize, f64)> {
    let mut out = Vec::new();
    for s in samples {
        let Some(th) = theta_h_deg(s) else { continue };
        let model = fit.eval(s.measured.wi(), s.measured.wo());
        for (c, ((f, m), sd)) in s.brdf.iter().zip(model).zip(s.std).enumerate() {
            let z = (f - m) / sd;
            if sd > 0.0 && z.is_finite() {
                out.push((th, c, z));
            }
        }
    }
    out
}

/// Draws the residuals of `samples` against `fit` to a `size` PNG at `path`. Errors with
/// `NoData` when no sample has a positive standard error.
pub fn residuals_chart(
    samples: &[Sample],
    fit: &dyn Brdf,
    path: &Path,
    size: (u32, u32),
) -> Result<AxesMap, ChartError> {
    let res = residuals(samples, fit);
    if res.is_empty() {
        return Err(ChartError::NoData {
            path: path.to_path_buf(),
            reason: "no sample with a positive standard error to normalize a residual".into(),
        });
    }
    let zmax = res.iter().map(|r| r.2.abs()).fold(4.0_f64, f64::max) * 1.1;
    let th_max = res.iter().map(|r| r.0).fold(10.0_f64, f64::max).min(90.0);
    let (x, y) = ((0.0, th_max * 1.05), (-zmax, zmax));
    render_png(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Fit residuals (f − f_fit)/σ against θh", caption_style())
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
        chart
            .configure_mesh()
            .x_desc("θh (deg)")
            .y_desc("(f − f_fit) / σ")
            .label_style(label_style())
            .axis_desc_style((FONT, 15))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_labels(10)
            .y_labels(10)
            .draw()?;
        for (z, color) in
            [(0.0, BLACK), (3.0, RGBColor(150, 150, 150)), (-3.0, RGBColor(150, 150, 150))]
        {
            chart.draw_series(LineSeries::new(vec![(x.0, z), (x.1, z)], color))?;
        }
        let channel = [
            ("R", RGBColor(0xd6, 0x27, 0x28)),
            ("G", RGBColor(0x2c, 0xa0, 0x2c)),
            ("B", RGBColor(0x1f, 0x77, 0xb4)),
        ];
        for (c, (name, color)) in channel.into_iter().enumerate() {
            chart
                .draw_series(
                    res.iter()
                        .filter(|r| r.1 == c)
                        .map(|r| Circle::new((r.0, r.2), 2, color.filled())),
                )?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        super::draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        let area = chart.plotting_area().get_pixel_range();
        Ok(AxesMap::from_area(area, x, y, false, false))
    })
}
