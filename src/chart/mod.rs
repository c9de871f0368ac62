//! PNG charts (DESIGN §7): in-plane slices, a polar plot and fit residuals of a run, and the
//! trade-off study's rig-time-vs-error and error-vs-roughness charts. Rendered by plotters into
//! an RGB buffer and encoded by `image`, with DejaVu Sans embedded so no system font is needed.
//! Owns drawing only: data come from `store`/`fit`, the study itself is the lead's.

mod axes;
mod drift;
mod polar;
mod residuals;
mod run_charts;
mod slices;
mod study;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

pub use axes::AxesMap;
pub use drift::drift_chart;
pub use residuals::{residuals, residuals_chart};
pub use run_charts::{run_charts, RunCharts, RUN_CHART_SIZE};
pub use slices::{in_plane_slices, slices_chart, InPlanePoint, Slice, SliceView};
pub use study::{
    pareto_front, roughness_chart, roughness_chart_styled, sweep_chart_styled, tradeoff_chart,
    tradeoff_chart_labelled, tradeoff_chart_styled, ChartStyle, RoughnessRow, SweepText,
    TradeoffRow, STUDY_CHART_SIZE,
};

/// Font family name every chart uses (registered from the embedded DejaVu Sans).
pub(crate) const FONT: &str = "sans-serif";

/// Smallest and largest accepted chart side, pixels.
pub const MIN_SIDE: u32 = 200;
pub const MAX_SIDE: u32 = 8192;

/// An error of `chart`.
#[derive(Debug, thiserror::Error)]
pub enum ChartError {
    #[error("{path}: chart size {width}×{height} px is outside {MIN_SIDE}…{MAX_SIDE} per side")]
    Size { path: PathBuf, width: u32, height: u32 },
    #[error("{path}: nothing to plot: {reason}")]
    NoData { path: PathBuf, reason: String },
    #[error("{path}: drawing the chart: {reason}")]
    Draw { path: PathBuf, reason: String },
    #[error("{path}: writing the PNG: {source}")]
    Png {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("embedded font did not load: {0}")]
    Font(String),
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
}

pub(crate) type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

/// Draws a chart's series legend at `position` in the house style: a white, slightly
/// see-through box with a black border, in the label font.
pub(crate) fn draw_legend<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    position: SeriesLabelPosition,
) -> DrawResult<()> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(label_style())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// Registers the embedded DejaVu Sans (regular and bold) under [`FONT`] once per process.
fn register_fonts() -> Result<(), ChartError> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        for (style, bytes) in
            [(FontStyle::Normal, dejavu::sans::regular()), (FontStyle::Bold, dejavu::sans::bold())]
        {
            plotters::style::register_font(FONT, style, bytes)
                .map_err(|_| format!("DejaVu Sans {} is not a valid font", style.as_str()))?;
        }
        Ok(())
    })
    .clone()
    .map_err(ChartError::Font)
}

/// Draws into a white `size` RGB canvas with `draw` and writes it to `path` as PNG.
pub(crate) fn render_png<T>(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult<T>,
) -> Result<T, ChartError> {
    let (w, h) = size;
    if !(MIN_SIDE..=MAX_SIDE).contains(&w) || !(MIN_SIDE..=MAX_SIDE).contains(&h) {
        return Err(ChartError::Size { path: path.to_path_buf(), width: w, height: h });
    }
    register_fonts()?;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    let out = {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let draw_err = |e: Box<dyn std::error::Error>| ChartError::Draw {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        root.fill(&WHITE).map_err(|e| draw_err(e.into()))?;
        let out = draw(&root).map_err(draw_err)?;
        root.present().map_err(|e| draw_err(e.into()))?;
        out
    };
    let img = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| ChartError::Draw {
        path: path.to_path_buf(),
        reason: "canvas buffer has the wrong size".into(),
    })?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|source| ChartError::Io { path: dir.to_path_buf(), source })?;
    }
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|source| ChartError::Png { path: path.to_path_buf(), source })?;
    Ok(out)
}

/// The i-th series colour (distinct, readable on white): strategy or slice `i` of a chart.
pub fn series_color(i: usize) -> RGBColor {
    const COLORS: [RGBColor; 8] = [
        RGBColor(0x1f, 0x77, 0xb4),
        RGBColor(0xd6, 0x27, 0x28),
        RGBColor(0x2c, 0xa0, 0x2c),
        RGBColor(0xff, 0x7f, 0x0e),
        RGBColor(0x94, 0x67, 0xbd),
        RGBColor(0x8c, 0x56, 0x4b),
        RGBColor(0xe3, 0x77, 0xc2),
        RGBColor(0x17, 0xbe, 0xcf),
    ];
    COLORS[i % COLORS.len()]
}

/// Caption and label styles.
pub(crate) fn caption_style() -> TextStyle<'static> {
    (FONT, 20).into_font().style(FontStyle::Bold).into()
}
pub(crate) fn label_style() -> TextStyle<'static> {
    (FONT, 14).into_font().into()
}

/// Axis tick text with at most 3 significant digits and no float noise (`0.3`, `1500`, `2e-5`).
pub(crate) fn tick(v: &f64) -> String {
    let v = *v;
    let a = v.abs();
    if a == 0.0 || !a.is_finite() {
        return if a == 0.0 { "0".into() } else { format!("{v}") };
    }
    if (1e-3..1e5).contains(&a) {
        let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0")); // ok: `{:e}` always has an 'e'
        let m = if m.contains('.') { m.trim_end_matches('0').trim_end_matches('.') } else { m };
        format!("{m}e{e}")
    }
}

/// Tick text for a log axis: only 1, 2 and 5 times a power of ten are labelled (the other
/// gridlines stay, unlabelled), so decades do not crowd.
pub(crate) fn log_tick(v: &f64) -> String {
    let e = v.abs().log10().floor();
    let mantissa = (v.abs() / 10f64.powf(e) * 10.0).round() / 10.0;
    if [1.0, 2.0, 5.0, 10.0].contains(&mantissa) {
        tick(v)
    } else {
        String::new()
    }
}
