//! `AxesMap`: where a chart's data coordinates land in pixels, so a caller (or a test) can find
//! a plotted point in the PNG. Owns the mapping arithmetic only.

use serde::Serialize;

/// The plotting area of one chart panel and the data ranges it shows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AxesMap {
    /// Data range of x (left → right) and y (bottom → top), in data units.
    pub x: (f64, f64),
    pub y: (f64, f64),
    /// Whether each axis is logarithmic.
    pub log_x: bool,
    pub log_y: bool,
    /// Pixel extent of the plotting area: columns `px.0..px.1`, rows `py.0..py.1` (top first).
    pub px: (i32, i32),
    pub py: (i32, i32),
}

impl AxesMap {
    /// Pixel (column, row) of data point (x, y); y grows upwards in data, downwards in pixels.
    pub fn to_pixel(&self, x: f64, y: f64) -> (i32, i32) {
        let frac = |v: f64, (a, b): (f64, f64), log: bool| {
            if log {
                (v.ln() - a.ln()) / (b.ln() - a.ln())
            } else {
                (v - a) / (b - a)
            }
        };
        let fx = frac(x, self.x, self.log_x);
        let fy = frac(y, self.y, self.log_y);
        let col = f64::from(self.px.0) + fx * f64::from(self.px.1 - self.px.0 - 1);
        let row = f64::from(self.py.1 - 1) - fy * f64::from(self.py.1 - self.py.0 - 1);
        (col.round() as i32, row.round() as i32)
    }

    pub(crate) fn from_area(
        area: (std::ops::Range<i32>, std::ops::Range<i32>),
        x: (f64, f64),
        y: (f64, f64),
        log_x: bool,
        log_y: bool,
    ) -> Self {
        AxesMap {
            x,
            y,
            log_x,
            log_y,
            px: (area.0.start, area.0.end),
            py: (area.1.start, area.1.end),
        }
    }
}
