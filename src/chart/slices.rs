//! In-plane slices: θo ↦ f for several θi, measured points with error bars and, given a fitted
//! material, its curve. Owns picking the in-plane samples of a run and grouping them by θi.

use std::path::Path;

use gonio_brdf::Brdf;
use plotters::prelude::*;

use super::{
    caption_style, label_style, log_tick, render_png, series_color, tick, AxesMap, ChartError, FONT,
};
use crate::pose::Pose;
use crate::sample::Sample;

/// Largest azimuth offset from the plane of incidence still counted as in-plane, degrees.
const IN_PLANE_TOL_DEG: f64 = 2.0;
/// At most this many slices are drawn (evenly spread over the measured θi).
pub const MAX_SLICES: usize = 6;

/// One measured point of an in-plane slice. `theta_o_signed_deg` is θo from the measured pose,
/// positive on the specular side (camera across the normal from the light), negative on the
/// light's side; `f` and `std` are the mean over R, G, B (std = √(Σσ²)/3), 1/sr.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InPlanePoint {
    pub plan_index: u32,
    pub theta_o_signed_deg: f64,
    pub f: f64,
    pub std: f64,
}

/// The in-plane samples of one nominal θi (rounded to 0.5°), sorted by signed θo.
#[derive(Clone, Debug, PartialEq)]
pub struct Slice {
    pub theta_i_deg: f64,
    pub points: Vec<InPlanePoint>,
}

/// (|θi|, signed θo, in plane?) of a pose: angles from its vectors, so negative θ (far side)
/// and φ = 180° describe the same direction.
fn in_plane_geometry(p: &Pose) -> (f64, f64, bool) {
    let (wi, wo) = (p.wi(), p.wo());
    let ti = wi.z.clamp(-1.0, 1.0).acos().to_degrees();
    let to = wo.z.clamp(-1.0, 1.0).acos().to_degrees();
    // Azimuth difference from the horizontal components.
    let (hi, ho) = (glam::DVec2::new(wi.x, wi.y), glam::DVec2::new(wo.x, wo.y));
    if hi.length() < 1e-9 || ho.length() < 1e-9 {
        // Light or camera on the normal: every azimuth is in the plane.
        return (ti, to, true);
    }
    let cos_d = hi.normalize().dot(ho.normalize());
    let sin_d = hi.normalize().perp_dot(ho.normalize());
    let in_plane = sin_d.abs() <= IN_PLANE_TOL_DEG.to_radians().sin();
    let signed = if cos_d < 0.0 { to } else { -to };
    (ti, signed, in_plane)
}

fn mean_rgb(v: [f64; 3]) -> f64 {
    (v[0] + v[1] + v[2]) / 3.0
}

/// The slices a chart of `samples` at `path` draws (`in_plane_slices`, at most `MAX_SLICES`),
/// or `NoData` when there are none.
pub(crate) fn charted_slices(samples: &[Sample], path: &Path) -> Result<Vec<Slice>, ChartError> {
    let slices = in_plane_slices(samples, MAX_SLICES);
    if slices.is_empty() {
        return Err(ChartError::NoData {
            path: path.to_path_buf(),
            reason: "no θi has two or more in-plane samples (φo − φi = 0° or 180°)".into(),
        });
    }
    Ok(slices)
}

/// Groups the in-plane samples (by their nominal pose) into slices of equal nominal θi, keeping
/// slices of ≥ 2 points, at most `max_slices` of them evenly spread over θi.
pub fn in_plane_slices(samples: &[Sample], max_slices: usize) -> Vec<Slice> {
    let mut groups: std::collections::BTreeMap<i64, Vec<InPlanePoint>> = Default::default();
    for s in samples {
        let (ti, _, in_plane) = in_plane_geometry(&s.nominal);
        if !in_plane {
            continue;
        }
        let (_, signed_o, _) = in_plane_geometry(&s.measured);
        let std = (s.std.iter().map(|x| x * x).sum::<f64>()).sqrt() / 3.0;
        let key = (ti * 2.0).round() as i64;
        groups.entry(key).or_default().push(InPlanePoint {
            plan_index: s.plan_index,
            theta_o_signed_deg: signed_o,
            f: mean_rgb(s.brdf),
            std,
        });
    }
    let mut slices: Vec<Slice> = groups
        .into_iter()
        .filter(|(_, pts)| pts.len() >= 2)
        .map(|(k, mut points)| {
            points.sort_by(|a, b| a.theta_o_signed_deg.total_cmp(&b.theta_o_signed_deg));
            Slice { theta_i_deg: k as f64 / 2.0, points }
        })
        .collect();
    if slices.len() > max_slices && max_slices > 0 {
        let n = slices.len();
        let keep: Vec<usize> = (0..max_slices)
            .map(|j| (j as f64 * (n - 1) as f64 / (max_slices - 1).max(1) as f64).round() as usize)
            .collect();
        slices = slices
            .into_iter()
            .enumerate()
            .filter(|(i, _)| keep.contains(i))
            .map(|(_, s)| s)
            .collect();
    }
    slices
}

/// The fitted material's mean-RGB f along the slice at `theta_i_deg` (light at φ = 0), for
/// signed θo in [−89°, 89°] every 0.5°; non-positive values are left out (log axis).
pub(crate) fn fitted_curve(fit: &dyn Brdf, theta_i_deg: f64) -> Vec<(f64, f64)> {
    (-178..=178)
        .filter_map(|k| {
            let x = f64::from(k) * 0.5;
            let phi_o = if x >= 0.0 { 180.0 } else { 0.0 };
            let p = Pose::new(theta_i_deg, 0.0, x.abs(), phi_o);
            let f = mean_rgb(fit.eval(p.wi(), p.wo()));
            (f.is_finite() && f > 0.0).then_some((x, f))
        })
        .collect()
}

/// How a chart of the in-plane slices shows them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SliceView {
    /// `slices.png`: log f against signed θo, with error bars and the fit's curves.
    Log,
    /// `polar.png`: each slice's f / its largest f as the radius at its signed θo.
    Polar,
}

impl SliceView {
    /// The chart's name (its file stem and its name in the dashboard).
    pub fn name(self) -> &'static str {
        match self {
            SliceView::Log => "slices",
            SliceView::Polar => "polar",
        }
    }
}

/// Draws the in-plane slices of `samples` (and the `fit`'s curves) to a `size` PNG at `path`,
/// as `view` says. Errors with `NoData` when no slice has two in-plane points.
pub fn slices_chart(
    samples: &[Sample],
    fit: Option<&dyn Brdf>,
    path: &Path,
    size: (u32, u32),
    view: SliceView,
) -> Result<AxesMap, ChartError> {
    let slices = charted_slices(samples, path)?;
    if view == SliceView::Polar {
        return super::polar::polar_chart(&slices, fit, path, size);
    }
    let curves: Vec<Vec<(f64, f64)>> = match fit {
        Some(m) => slices.iter().map(|s| fitted_curve(m, s.theta_i_deg)).collect(),
        None => Vec::new(),
    };
    let positive = slices
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.f))
        .chain(curves.iter().flatten().map(|&(_, f)| f))
        .filter(|f| f.is_finite() && *f > 0.0);
    let (lo, hi) = positive.fold((f64::INFINITY, 0.0_f64), |(lo, hi), f| (lo.min(f), hi.max(f)));
    if hi <= 0.0 {
        return Err(ChartError::NoData {
            path: path.to_path_buf(),
            reason: "no positive BRDF value to draw on a log axis".into(),
        });
    }
    let (y0, y1) = (lo / 2.0, hi * 2.0);
    render_png(path, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("In-plane slices: f (mean of R, G, B) against θo", caption_style())
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(-90.0..90.0, (y0..y1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("θo (deg), + = specular side, − = light side")
            .y_desc("f (1/sr)")
            .label_style(label_style())
            .axis_desc_style((FONT, 15))
            .x_label_formatter(&tick)
            .y_label_formatter(&log_tick)
            .light_line_style(TRANSPARENT)
            .x_labels(10)
            .y_labels(20)
            .draw()?;
        for (k, s) in slices.iter().enumerate() {
            let color = series_color(k);
            if let Some(curve) = curves.get(k) {
                chart.draw_series(LineSeries::new(curve.iter().copied(), color.stroke_width(2)))?;
            }
            for p in s.points.iter().filter(|p| p.f > 0.0) {
                let (a, b) = ((p.f - p.std).max(y0), (p.f + p.std).min(y1));
                let x = p.theta_o_signed_deg;
                chart
                    .draw_series(std::iter::once(PathElement::new(vec![(x, a), (x, b)], color)))?;
            }
            chart
                .draw_series(
                    s.points
                        .iter()
                        .filter(|p| p.f > 0.0)
                        .map(|p| Circle::new((p.theta_o_signed_deg, p.f), 3, color.filled())),
                )?
                .label(format!("θi = {}°", s.theta_i_deg))
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        super::draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        let area = chart.plotting_area().get_pixel_range();
        Ok(AxesMap::from_area(area, (-90.0, 90.0), (y0, y1), false, true))
    })
}
