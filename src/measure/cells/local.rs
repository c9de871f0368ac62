//! A cell's local surface (`Cells::samples`): the region's pixels around one cell fitted by
//! weighted least squares, and what the fit says of the cell's mean against the value at its
//! centre — the correction to its stated angles, its noise, the slope, and how far a lower
//! order would differ — over the window of 3 × 3 cells, or where that surface does not describe
//! its pixels, over narrower windows centred on the cell ([`NARROW`]). Owns the fit and its
//! windows; which one a cell takes, the cells' split and values are `cells`'.

use nalgebra::{DMatrix, DVector};

use super::ChannelPixels;
use crate::measure::patch::PatchFit;

/// One channel's pixels as the fit reads them: rates (DN/s, row-major, `width` a row) and the
/// per-pixel noise variance as a function of the rate.
pub(in crate::measure) struct Pixels<'a> {
    pub rate: &'a [f64],
    pub width: u32,
    pub height: u32,
    /// Per-pixel variance of a rate r, (DN/s)².
    pub var: &'a dyn Fn(f64) -> f64,
}

/// A cell's pixels: columns [x0, x1), rows [y0, y1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::measure) struct Span {
    pub x: (u32, u32),
    pub y: (u32, u32),
}

/// What the local fit says of one cell and channel (DN/s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(in crate::measure) struct Local {
    /// Value at the cell's centre minus the mean of its pixels, by the fitted surface (added to
    /// the mean, it gives the value at the cell's stated angles), and its standard deviation
    /// from the pixels' noise.
    pub correction: f64,
    pub correction_std: f64,
    /// The same correction by the surface one order lower: |its difference| measures how far
    /// the correction still depends on the surface's order.
    pub lower_order_change: f64,
    /// Slope at the centre per pixel along columns and rows, and its variance.
    pub slope_px: [f64; 2],
    pub slope_var: [f64; 2],
    /// The surface leaves more than the pixels' noise: χ²/dof beyond 1 + 4·√(2/dof).
    pub misfit: bool,
    /// The window is smaller than the cell: the corrected value is the surface's own at the
    /// centre, M(0, 0), and `correction_std` is its whole noise (the cell's mean cancels).
    pub centre_only: bool,
}

impl Local {
    /// The estimated error of the corrected value by this surface, DN/s: its noise and its
    /// change at one order lower, in quadrature (what a narrow surface is chosen by).
    pub(in crate::measure) fn error(&self) -> f64 {
        self.correction_std.hypot(self.lower_order_change)
    }

    /// The surface as the budget reads a patch fit (`budget::patch_part`, the angle part's
    /// slope): the value is corrected to the centre, so no bias is left to estimate, only the
    /// surface's own model error `residual` (DN/s), always counted, and its noise.
    pub(in crate::measure) fn patch_fit(&self, residual: f64) -> PatchFit {
        PatchFit {
            slope_px: self.slope_px,
            slope_var: self.slope_var,
            bias: 0.0,
            bias_std: self.correction_std,
            lobe_bias: residual,
            lobe_misfit: false,
            misfit: self.misfit,
        }
    }
}

/// Cells a side of the window a cell's surface is fitted over (the cell in its middle, shifted
/// inside the region at its edges; the whole region where that is smaller).
pub(in crate::measure) const WINDOW_CELLS: u32 = 3;
/// Order of the surface (in ln R: a lobe exp(quadratic) is exact at order 2, the cubic
/// follows a lobe's changing curvature across the window).
pub(in crate::measure) const ORDER: u32 = 3;
/// A window pixel's rate must exceed this many of its own standard deviations for the fit to
/// be made in ln R (whose noise is then σ/R); below it the surface is fitted in R.
const LOG_MIN_SNR: f64 = 5.0;

/// The edge of a window a cell's surface is fitted over, along each side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(in crate::measure) enum Edge {
    /// This many cells, the cell in the middle (shifted inside the region at its edges).
    Cells(u32),
    /// The cell's side divided by this, about its centre (2: half the cell).
    Part(u32),
    /// This many pixels about the cell's centre.
    Pixels(u32),
}

impl Edge {
    /// Pixels a side for a cell of `len` pixels in a region of `full`: at least 2, at most
    /// `full`.
    fn pixels(self, len: u32, full: u32) -> u32 {
        let n = match self {
            Edge::Cells(k) => k * len,
            Edge::Part(k) => len / k.max(1),
            Edge::Pixels(n) => n,
        };
        n.clamp(2, full.max(2))
    }
}

/// The surfaces a cell falls back to when the wide window's ([`WINDOW_CELLS`], [`ORDER`]) does
/// not describe its pixels — a lobe's edge sweeping across the window (at grazing angles near
/// specular on a 40 mm patch seen from 200 mm, ln R rises by ~9 over 10 mm past a flat
/// diffuse floor), which no polynomial follows: each centred on the cell, smaller and of lower
/// order (a window smaller than the cell: the value at the centre read off the surface itself,
/// `fit`).
pub(in crate::measure) const NARROW: [(Edge, u32); 3] =
    [(Edge::Cells(1), ORDER), (Edge::Part(2), 2), (Edge::Pixels(2), 1)];

/// The window of `size` pixels around [a, b) in [0, full), centred on it where it fits.
fn window(a: u32, b: u32, full: u32, size: u32) -> (u32, u32) {
    let size = size.min(full);
    let start = ((a + b).saturating_sub(size) / 2).min(full - size);
    (start, start + size)
}

/// Monomials uᵃvᵇ, a + b ≤ `order`, a ≤ `max_a`, b ≤ `max_b`.
fn basis(order: u32, max_a: u32, max_b: u32, u: f64, v: f64, out: &mut Vec<f64>) {
    out.clear();
    for a in 0..=order.min(max_a) {
        for b in 0..=(order - a).min(max_b) {
            out.push(u.powi(a as i32) * v.powi(b as i32));
        }
    }
}

/// Fits cell `cell`'s surface of order `top` over the window of `edge` to `px` (see [`Local`]);
/// `None` when the window holds too few pixels or the fit is singular.
///
/// Model: y = Σ θ_ab uᵃvᵇ (a + b ≤ `top`), u, v the pixel centre's offset from the cell's
/// centre in cell sides, y = ln R where every window pixel is clearly above its noise (weights
/// R²/var(R)) and y = R otherwise (weights 1/var(R)). With M(u, v) the fitted surface in R
/// (exp y or y), the cell's correction is M(0, 0) − mean over its pixels of M, scaled to the
/// data's mean in ln R (R̄·(M(0,0)/M̄ − 1)), its variance JᵀG⁻¹J with G the weighted normal
/// matrix and J the correction's gradient in θ. A window smaller than the cell says nothing of
/// the cell's far pixels: there the correction is M(0, 0) − R̄ (the value the surface itself
/// gives at the centre), its variance from J = ∂M(0, 0)/∂θ. The same at one order lower gives
/// `lower_order_change`.
pub(in crate::measure) fn fit(
    px: &Pixels<'_>,
    cell: Span,
    mean_rate: f64,
    edge: Edge,
    top: u32,
) -> Option<Local> {
    let len = (cell.x.1 - cell.x.0, cell.y.1 - cell.y.0);
    let size = (edge.pixels(len.0, px.width), edge.pixels(len.1, px.height));
    // A window smaller than the cell: its surface says nothing of the cell's far pixels.
    let centre_only = size.0 < len.0 || size.1 < len.1;
    let (wx, wy) = (
        window(cell.x.0, cell.x.1, px.width, size.0),
        window(cell.y.0, cell.y.1, px.height, size.1),
    );
    let p = [f64::from(cell.x.1 - cell.x.0), f64::from(cell.y.1 - cell.y.0)];
    let centre = [f64::from(cell.x.0 + cell.x.1) / 2.0, f64::from(cell.y.0 + cell.y.1) / 2.0];
    let uv = |x: u32, y: u32| {
        ((f64::from(x) + 0.5 - centre[0]) / p[0], (f64::from(y) + 0.5 - centre[1]) / p[1])
    };
    let at = |x: u32, y: u32| px.rate[(y * px.width + x) as usize];
    let log = (wy.0..wy.1).all(|y| {
        (wx.0..wx.1).all(|x| {
            let r = at(x, y);
            r > LOG_MIN_SNR * (px.var)(r).max(0.0).sqrt() && r.is_finite()
        })
    });
    let (max_a, max_b) = (wx.1 - wx.0 - 1, wy.1 - wy.0 - 1);
    if max_a == 0 || max_b == 0 {
        return None;
    }
    let surface = |order: u32| -> Option<Local> {
        let mut phi = Vec::new();
        basis(order, max_a, max_b, 0.0, 0.0, &mut phi);
        let k = phi.len();
        let (mut g, mut rhs) = (DMatrix::<f64>::zeros(k, k), DVector::<f64>::zeros(k));
        let mut rows = Vec::with_capacity(((wx.1 - wx.0) * (wy.1 - wy.0)) as usize);
        for y in wy.0..wy.1 {
            for x in wx.0..wx.1 {
                let r = at(x, y);
                let var = (px.var)(r);
                if !(var > 0.0 && var.is_finite()) {
                    return None;
                }
                let (val, w) = if log { (r.ln(), r * r / var) } else { (r, 1.0 / var) };
                let (u, v) = uv(x, y);
                basis(order, max_a, max_b, u, v, &mut phi);
                let row = DVector::from_column_slice(&phi);
                g += w * &row * row.transpose();
                rhs += w * val * &row;
                rows.push((row, val, w));
            }
        }
        let chol = g.cholesky()?;
        let theta = chol.solve(&rhs);
        let chi2: f64 = rows.iter().map(|(r, y, w)| w * (y - r.dot(&theta)).powi(2)).sum();
        let dof = rows.len().saturating_sub(k).max(1) as f64;
        let misfit = chi2 / dof > 1.0 + 4.0 * (2.0 / dof).sqrt();
        // The cell's mean of M and its gradient in θ.
        let (mut m_sum, mut dm) = (0.0, DVector::<f64>::zeros(k));
        let count = f64::from((cell.x.1 - cell.x.0) * (cell.y.1 - cell.y.0));
        for y in cell.y.0..cell.y.1 {
            for x in cell.x.0..cell.x.1 {
                let (u, v) = uv(x, y);
                basis(order, max_a, max_b, u, v, &mut phi);
                let row = DVector::from_column_slice(&phi);
                let m = if log { row.dot(&theta).exp() } else { row.dot(&theta) };
                m_sum += m;
                dm += if log { m * row } else { row };
            }
        }
        let (m_bar, dm) = (m_sum / count, dm / count);
        // Basis index of u (a = 1, b = 0) and of v (a = 0, b = 1).
        // (a constant has no slope: index 0, whose slope is not read below).
        let iu = if k > 1 { (order.min(max_b) + 1) as usize } else { 0 };
        let iv = usize::from(k > 1);
        let cov = |i: usize| chol.solve(&DVector::from_fn(k, |j, _| f64::from(u8::from(i == j))));
        let (cu, cv) = (cov(iu), cov(iv));
        let mut e0 = DVector::<f64>::zeros(k);
        e0[0] = 1.0;
        let (correction, j) = if centre_only {
            if log {
                let m0 = theta[0].exp();
                (m0 - mean_rate, e0 * m0)
            } else {
                (theta[0] - mean_rate, e0)
            }
        } else if log {
            // R̄ (M(0)/M̄ − 1); ∂ ln(M(0)/M̄)/∂θ = e₀ − ∂M̄/M̄.
            let ratio = theta[0].exp() / m_bar;
            (mean_rate * (ratio - 1.0), (e0 - dm / m_bar) * (mean_rate * ratio))
        } else {
            (theta[0] - m_bar, e0 - dm)
        };
        let var = j.dot(&chol.solve(&j)).max(0.0);
        // Slope of R at the centre, per pixel.
        let r0 = if log { mean_rate + correction } else { 1.0 };
        let (slope, slope_var) = if k > 1 {
            (
                [r0 * theta[iu] / p[0], r0 * theta[iv] / p[1]],
                [r0 * r0 * cu[iu] / (p[0] * p[0]), r0 * r0 * cv[iv] / (p[1] * p[1])],
            )
        } else {
            ([0.0; 2], [0.0; 2])
        };
        Some(Local {
            correction,
            correction_std: var.sqrt(),
            lower_order_change: 0.0,
            slope_px: slope,
            slope_var,
            misfit,
            centre_only,
        })
    };
    let local = surface(top)?;
    let lower = surface(top.saturating_sub(1)).map_or(local.correction, |l| l.correction);
    Some(Local { lower_order_change: (local.correction - lower).abs(), ..local })
}

/// One channel's merged pixels ([`ChannelPixels`]) on a `roi` of (width, height) pixels, fitted
/// with each pixel's variance by its noise model (`ChannelPixels::pixel_var`).
pub(in crate::measure) struct Surfaces<'a> {
    pixels: &'a ChannelPixels,
    roi: (u32, u32),
    mean: f64,
}

impl<'a> Surfaces<'a> {
    pub(in crate::measure) fn new(pixels: &'a ChannelPixels, roi: (u32, u32)) -> Self {
        Surfaces { pixels, roi, mean: pixels.mean() }
    }

    /// [`fit`] of `cell` (its pixels' mean `mean_rate`) over the window of `edge` at `order`,
    /// where its correction and noise are finite.
    pub(in crate::measure) fn fit(
        &self,
        cell: Span,
        mean_rate: f64,
        edge: Edge,
        order: u32,
    ) -> Option<Local> {
        let var = |r: f64| self.pixels.pixel_var(r, self.mean);
        let (width, height) = self.roi;
        let px = Pixels { rate: &self.pixels.rate, width, height, var: &var };
        let ok = |l: &Local| l.correction.is_finite() && l.correction_std.is_finite();
        fit(&px, cell, mean_rate, edge, order).filter(ok)
    }

    /// Of the surfaces `narrow` (edge, order) centred on `cell`, those that describe their
    /// pixels (not `misfit`) and give a positive value (`mean_rate` + correction > 0: a value
    /// at or below 0 is the noise of a dim centre, not the centre's value), the one of least
    /// [`Local::error`]; `None` when none does.
    pub(in crate::measure) fn narrow(
        &self,
        cell: Span,
        mean_rate: f64,
        narrow: &[(Edge, u32)],
    ) -> Option<Local> {
        narrow
            .iter()
            .filter_map(|&(edge, order)| self.fit(cell, mean_rate, edge, order))
            .filter(|l| !l.misfit && mean_rate + l.correction > 0.0)
            .min_by(|a, b| a.error().total_cmp(&b.error()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixels(w: u32, h: u32, f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| f(x.into(), y.into()))
            .collect()
    }

    #[test]
    fn a_cubic_under_the_noise_is_fitted_in_r_and_its_correction_is_exact() {
        // SNR ≈ 1 per pixel: fitted in R, where a cubic is the surface's own family.
        let f = |x: f64, y: f64| {
            1.0 + 0.02 * x - 0.01 * y + 3e-3 * x * x - 1e-4 * x * x * x + 2e-3 * y * y
        };
        let rate = pixels(24, 24, f);
        let var = |_r: f64| 1.0;
        let px = Pixels { rate: &rate, width: 24, height: 24, var: &var };
        let cell = Span { x: (0, 8), y: (8, 16) };
        let mean: f64 =
            (8..16).flat_map(|y| (0..8).map(move |x| f(x.into(), y.into()))).sum::<f64>() / 64.0;
        let l = fit(&px, cell, mean, Edge::Cells(WINDOW_CELLS), ORDER).unwrap();
        // The cell's centre, pixel coordinates (3.5, 11.5).
        assert!((mean + l.correction - f(3.5, 11.5)).abs() < 1e-9, "{l:?}");
        let slope = 0.02 + 6e-3 * 3.5 - 3e-4 * 3.5 * 3.5;
        assert!(
            (l.slope_px[0] - slope).abs() < 1e-9
                && (l.slope_px[1] - (-0.01 + 4e-3 * 11.5)).abs() < 1e-9
        );
        // The quadratic one order lower misses the cubic's term at this edge cell.
        assert!(l.lower_order_change > 1e-4, "{l:?}");
        // Its noise: a fit over 24 × 24 pixels of variance 1 leaves the correction a small
        // fraction of the cell mean's own 1/8.
        assert!(l.correction_std > 0.0 && l.correction_std < 0.125, "{l:?}");
    }

    #[test]
    fn a_window_stays_inside_the_region() {
        assert_eq!(window(0, 4, 32, 12), (0, 12));
        assert_eq!(window(28, 32, 32, 12), (20, 32));
        assert_eq!(window(12, 16, 32, 12), (8, 20));
        assert_eq!(window(0, 16, 32, 48), (0, 32));
    }
}
