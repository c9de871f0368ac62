//! From per-pixel rates to one value for the patch: a weight map c_p (Σ c_p = 1) so that the
//! value is Σ c_p R_p — the plain region-of-interest mean, or the patch-centre value of a
//! least-squares quadratic surface — and the surface fits that judge that estimate's model
//! error for the uncertainty budget (`PatchFit`). Owns the weights and fits (each ROI shape's
//! least-squares set-up built once per process: `Surface::of`); merging is `hdr`; the lobe
//! model that predicts the estimate's bias from the quadratic, and its check, are `lobe`'s; the
//! narrower surfaces a patch the quadratic does not describe falls back to, `edge`'s.

pub(super) mod edge;
mod lobe;

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// How the patch's pixels become one value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PatchEstimate {
    /// The value at the centre of the region of interest from a least-squares fit of
    /// a + b·u + c·v + d·u² + e·uv + g·v² to the pixels (u, v: pixel offsets from the centre).
    ///
    /// Pixels see slightly different geometry; where f varies with curvature across the patch
    /// (a specular lobe, cos θi'/r² at oblique light), the patch mean differs from the value at
    /// the actual (centre) angles — by ~0.7 % for `red-plastic` at its specular peak on the
    /// default simulated rig, many standard errors. The centre value removes the linear and
    /// quadratic terms, at the cost of ≈1.9× the mean's noise on a square ROI.
    #[default]
    Centre,
    /// The plain mean over the region of interest (the patch-averaged value, e.g. for a
    /// textured sample whose texture should be averaged).
    Mean,
}

/// Weights c_p, row-major like the frame's pixels, with Σ c_p = 1: the estimate of a linear
/// functional of the per-pixel rates R_p. With independent pixel noise of variance v the
/// estimate's variance is v · Σ c_p².
pub fn weights(estimate: PatchEstimate, width: u32, height: u32) -> Vec<f64> {
    let n = (width as usize) * (height as usize);
    let mean = vec![1.0 / n as f64; n];
    if estimate == PatchEstimate::Mean || n == 0 {
        return mean;
    }
    // The quadratic's terms the ROI's shape supports (a power k needs k + 1 pixels along it).
    match Surface::of(2, width, height) {
        Some(s) => s.centre.clone(),
        None => mean,
    }
}

/// What the patch's pixels say about the estimate's model error, per channel (DN/s): the
/// surface of the patch fitted twice by least squares — the estimate's own quadratic and a full
/// quartic in (u, v) — with the pixel noise known (`noise::pixel_noise_var`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PatchFit {
    /// Slope of the quadratic surface at the centre, DN/s per pixel along x (columns) and y
    /// (rows), and each slope's variance from the pixel noise.
    pub slope_px: [f64; 2],
    pub slope_var: [f64; 2],
    /// Quartic centre value minus the estimate, Δ = Σ (q_p − c_p) R_p, DN/s: the estimate's bias
    /// to fourth order (odd terms do not bias a centre on a symmetric region; the even
    /// quartic terms u⁴, u²v², v⁴ do), and the standard deviation of Δ from pixel noise alone,
    /// √(v Σ (q_p − c_p)²).
    pub bias: f64,
    pub bias_std: f64,
    /// The estimate's bias predicted from its own quadratic surface, DN/s (`lobe::Lobe::bias`):
    /// what the fourth-order terms of a lobe-shaped patch (R = a₀·exp(g), g quadratic) add
    /// to the estimate. Far less noisy than `bias` (it rests on the well-determined slopes and
    /// curvatures), so it reveals a lobe's bias that `bias` cannot tell from its noise.
    pub lobe_bias: f64,
    /// The lobe model behind `lobe_bias` does not describe the patch: its third-order terms
    /// (what exp(quadratic) implies for u³, u²v, uv², v³) disagree with the quartic's own
    /// beyond their noise (`lobe::LOBE_CHECK_CHI2`). A lobe's steep flank over a diffuse
    /// base, or steeper than the lobe's Taylor terms reach: `lobe_bias` is then far too low
    /// (8× on a m = 0.05 plastic 16° past specular) and bounds nothing, and the quartic's
    /// `bias` is the measure whatever its significance (`budget::patch_part`).
    pub lobe_misfit: bool,
    /// The quartic itself leaves more than the pixel noise: its residual variance per pixel
    /// exceeds v by more than four standard errors of a variance (4 √(2/dof)) — structure
    /// finer than the patch (a narrow peak, a kink) that no bound from the surface covers.
    pub misfit: bool,
}

/// Exponents (a, b) of the monomials uᵃvᵇ with a + b ≤ `order` that the ROI's shape supports
/// (a power k along an axis needs k + 1 pixels along it), in the basis's order.
fn terms(order: u32, width: u32, height: u32) -> Vec<(u32, u32)> {
    let (max_a, max_b) = (order.min(width.saturating_sub(1)), order.min(height.saturating_sub(1)));
    (0..=max_a).flat_map(|a| (0..=max_b.min(order - a)).map(move |b| (a, b))).collect()
}

/// The monomials of [`terms`] at pixel (x, y); u, v scaled by half the longer side.
fn basis(order: u32, width: u32, height: u32) -> impl Fn(u32, u32) -> Vec<f64> {
    let (cx, cy) = ((f64::from(width) - 1.0) / 2.0, (f64::from(height) - 1.0) / 2.0);
    let scale = f64::from(width.max(height)) / 2.0;
    let terms = terms(order, width, height);
    move |x: u32, y: u32| {
        let u = (f64::from(x) - cx) / scale;
        let v = (f64::from(y) - cy) / scale;
        terms.iter().map(|&(a, c)| u.powi(a as i32) * v.powi(c as i32)).collect()
    }
}

/// Least-squares surface of `order` on a `width`×`height` ROI: the design rows, the Cholesky
/// factor of their Gram matrix (`None`: singular) and the weights of its centre value. They
/// depend on the shape alone, so [`Surface::of`] builds each once.
struct Surface {
    /// The design rows (basis values per pixel), row-major, `k` per pixel.
    rows: Vec<f64>,
    /// The same values term by term: the columns, each over the pixels row-major.
    cols: Vec<f64>,
    k: usize,
    chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// Weights c_p of the centre value (coefficient 0), row-major.
    centre: Vec<f64>,
    /// The monomials' exponents ([`terms`]), `k` of them.
    terms: Vec<(u32, u32)>,
    /// G⁻¹: the covariance of the coefficients per unit pixel variance (`k` × `k`).
    inverse: DMatrix<f64>,
    /// (G⁻¹)ᵢᵢ: the variance of coefficient i per unit pixel variance, `k` of them.
    coef_var: Vec<f64>,
}

/// Terms of the largest surface, the quartic: (4 + 1)(4 + 2)/2.
const MAX_TERMS: usize = 15;

/// Shapes kept by [`Surface::of`] at most (a run has one or two; the cache is cleared past it).
const SURFACES_KEPT: usize = 16;

impl Surface {
    /// The surface of `order` on a `width`×`height` ROI, built on first use and shared after
    /// (every frame of a run has the same shape: the set-up is the same numbers each time).
    fn of(order: u32, width: u32, height: u32) -> Option<Arc<Surface>> {
        type Cache = Mutex<HashMap<(u32, u32, u32), Option<Arc<Surface>>>>;
        static CACHE: OnceLock<Cache> = OnceLock::new();
        let key = (order, width, height);
        let cache = CACHE.get_or_init(Cache::default);
        // A panic while holding the lock leaves whole entries behind; keep using them.
        if let Some(s) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
            return s.clone();
        }
        let built = Surface::new(order, width, height).map(Arc::new);
        let mut map = cache.lock().unwrap_or_else(|e| e.into_inner());
        if map.len() >= SURFACES_KEPT {
            map.clear();
        }
        map.entry(key).or_insert(built).clone()
    }

    fn new(order: u32, width: u32, height: u32) -> Option<Surface> {
        let b = basis(order, width, height);
        let rows: Vec<Vec<f64>> = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| b(x, y))
            .collect();
        let k = rows.first()?.len();
        if k > MAX_TERMS {
            return None;
        }
        let mut gram = DMatrix::<f64>::zeros(k, k);
        for r in &rows {
            let phi = DVector::from_column_slice(r);
            gram += &phi * phi.transpose();
        }
        let chol = gram.cholesky()?;
        let mut e0 = DVector::<f64>::zeros(k);
        e0[0] = 1.0;
        let g0 = chol.solve(&e0);
        let centre =
            rows.iter().map(|r| r.iter().zip(g0.iter()).map(|(a, b)| a * b).sum()).collect();
        let coef_var = (0..k)
            .map(|i| {
                let mut e = DVector::<f64>::zeros(k);
                e[i] = 1.0;
                chol.solve(&e)[i]
            })
            .collect();
        let inverse = chol.inverse();
        let terms = terms(order, width, height);
        let cols = (0..k).flat_map(|i| rows.iter().map(move |r| r[i])).collect();
        Some(Surface { rows: rows.concat(), cols, k, chol, centre, terms, inverse, coef_var })
    }

    fn k(&self) -> usize {
        self.k
    }

    /// The design rows, one slice of `k` basis values per pixel.
    fn rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.rows.chunks_exact(self.k)
    }

    /// Φᵀv of `values` (row-major like the rows): each term's Σ_p φ_p v_p over the pixels in
    /// order, in a fixed-size array (the terms' sums are independent: they run side by side,
    /// unrolled for the quadratic's and the quartic's number of terms).
    fn moments(&self, values: &[f64]) -> [f64; MAX_TERMS] {
        match self.k {
            6 => self.moments_of_k::<6>(values),
            MAX_TERMS => self.moments_of_k::<MAX_TERMS>(values),
            _ => {
                let mut rhs = [0.0f64; MAX_TERMS];
                let acc = &mut rhs[..self.k()];
                for (r, v) in self.rows().zip(values) {
                    for (acc, b) in acc.iter_mut().zip(r) {
                        *acc += b * v;
                    }
                }
                rhs
            }
        }
    }

    /// [`Surface::moments`] for `K` = `k` terms.
    fn moments_of_k<const K: usize>(&self, values: &[f64]) -> [f64; MAX_TERMS] {
        let mut acc = [0.0f64; K];
        for (r, v) in self.rows.chunks_exact(K).zip(values) {
            for i in 0..K {
                acc[i] += r[i] * v;
            }
        }
        let mut rhs = [0.0f64; MAX_TERMS];
        rhs[..K].copy_from_slice(&acc);
        rhs
    }

    /// Σ_p (v_p − φ_p·a)², the residual sum of squares of the surface with coefficients `a`
    /// (each pixel's φ_p·a summed over the terms in order), pixels summed in order. Worked a
    /// term at a time over every pixel (a column of the design: the pixels side by side).
    fn rss(&self, values: &[f64], a: &[f64]) -> f64 {
        let n = self.cols.len() / self.k; // pixels
        let col = |i: usize| &self.cols[i * n..(i + 1) * n];
        let mut fit: Vec<f64> = col(0).iter().map(|b| b * a[0]).collect();
        for (i, &a) in a.iter().enumerate().take(self.k).skip(1) {
            for (f, b) in fit.iter_mut().zip(col(i)) {
                *f += b * a;
            }
        }
        values.iter().zip(&fit).map(|(v, f)| v - f).map(|e| e * e).sum()
    }

    /// Coefficients of the fit whose Φᵀv is `moments` (the first `k`).
    fn solve(&self, moments: &[f64]) -> DVector<f64> {
        self.chol.solve(&DVector::from_column_slice(&moments[..self.k()]))
    }

    /// [`Surface::moments`] of a surface whose terms are a subset of this one's (`sub`: the
    /// quadratic of this quartic), picked out of this one's `moments`: the same sums of the
    /// same products, so the same numbers. `None` when a term of `sub` is not among these.
    fn moments_of(&self, sub: &Surface, moments: &[f64; MAX_TERMS]) -> Option<[f64; MAX_TERMS]> {
        let mut out = [0.0f64; MAX_TERMS];
        for (o, t) in out.iter_mut().zip(&sub.terms) {
            *o = moments[self.terms.iter().position(|s| s == t)?];
        }
        Some(out)
    }
}

/// The [`PatchFit`] of per-pixel rates `values` (row-major, `width`×`height`) with per-pixel
/// noise variance `pixel_var`, for the estimate with weights `c_p` (`weights`). `None` when the
/// ROI is too small for a quartic (5 pixels along each side) or a fit is singular.
pub fn patch_fit(
    width: u32,
    height: u32,
    values: &[f64],
    pixel_var: f64,
    c_p: &[f64],
) -> Option<PatchFit> {
    if width < 5 || height < 5 || values.len() != c_p.len() {
        return None;
    }
    let quad = Surface::of(2, width, height)?;
    let quart = Surface::of(4, width, height)?;
    let scale = f64::from(width.max(height)) / 2.0;
    // The quadratic's sums are the quartic's own (its terms are among the quartic's).
    let m4 = quart.moments(values);
    let m2 = quart.moments_of(&quad, &m4).unwrap_or_else(|| quad.moments(values));
    // Basis order of `basis(2, …)`: 1, v, v², u, uv, u²: the u slope is index 3, v's index 1.
    let a2 = quad.solve(&m2);
    let slope_px = [a2[3] / scale, a2[1] / scale];
    let slope_var = [quad.coef_var[3], quad.coef_var[1]].map(|g| g * pixel_var / (scale * scale));
    // d_p = q_p − c_p: the quartic's centre weights less the estimate's.
    let d = || quart.centre.iter().zip(c_p).map(|(q, c)| q - c);
    let bias = d().zip(values).map(|(d, v)| d * v).sum();
    let bias_std = (pixel_var * d().map(|x| x * x).sum::<f64>()).sqrt();
    let lobe = lobe::Lobe::of_quadratic(&a2);
    let lobe_bias = lobe.map_or(0.0, |l| l.bias(&quad, c_p));
    let a4 = quart.solve(&m4);
    let lobe_misfit = lobe.is_some_and(|l| l.misfit(&quart, &a4, pixel_var));
    let rss = quart.rss(values, a4.as_slice());
    let dof = values.len().saturating_sub(quart.k()).max(1) as f64;
    let misfit = rss / dof > pixel_var * (1.0 + 4.0 * (2.0 / dof).sqrt());
    Some(PatchFit { slope_px, slope_var, bias, bias_std, lobe_bias, lobe_misfit, misfit })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(w: &[f64], width: u32, f: impl Fn(f64, f64) -> f64) -> f64 {
        w.iter()
            .enumerate()
            .map(|(i, c)| c * f(f64::from(i as u32 % width), f64::from(i as u32 / width)))
            .sum()
    }

    #[test]
    fn centre_weights_reproduce_any_quadratic_at_the_centre() {
        let (w, h) = (32, 24);
        let c = weights(PatchEstimate::Centre, w, h);
        assert!((c.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // Centre pixel coordinates (15.5, 11.5): q(centre) = 7 − 0.3·0 … evaluated by hand below.
        let q = |x: f64, y: f64| {
            7.0 + 0.3 * (x - 15.5) - 0.2 * (y - 11.5) + 0.01 * (x - 15.5).powi(2)
                - 0.02 * (x - 15.5) * (y - 11.5)
                + 0.03 * (y - 11.5).powi(2)
        };
        assert!((apply(&c, w, q) - 7.0).abs() < 1e-9);
        // The mean of the same surface carries the quadratic terms' averages: not 7.
        let m = weights(PatchEstimate::Mean, w, h);
        assert!((apply(&m, w, q) - 7.0).abs() > 0.5);
        // Noise cost on a square ROI: Σc² · N ≈ 3.5 for a continuous square (1/(1 − 5/7)).
        let c = weights(PatchEstimate::Centre, 32, 32);
        let cost = c.iter().map(|x| x * x).sum::<f64>() * 1024.0;
        assert!((cost / 3.5 - 1.0).abs() < 0.05, "{cost}");
    }

    /// The shared set-up is the shape's own: more shapes than the cache keeps, in two rounds,
    /// each time the same numbers as a surface built afresh.
    #[test]
    fn shared_surfaces_are_their_shapes_own() {
        let shapes: Vec<(u32, u32)> =
            (0..SURFACES_KEPT as u32 + 4).map(|i| (5 + i, 7 + 2 * i)).collect();
        for _round in 0..2 {
            for &(w, h) in &shapes {
                for order in [2, 4] {
                    let shared = Surface::of(order, w, h).unwrap();
                    let fresh = Surface::new(order, w, h).unwrap();
                    assert_eq!((shared.rows.clone(), shared.k), (fresh.rows.clone(), fresh.k));
                    assert_eq!(shared.centre, fresh.centre, "{order} {w}x{h}");
                }
                assert_eq!(
                    weights(PatchEstimate::Centre, w, h),
                    Surface::new(2, w, h).unwrap().centre
                );
            }
        }
        assert!(Surface::of(2, 0, 0).is_none());
    }

    #[test]
    fn thin_rois_fit_what_they_can() {
        let c = weights(PatchEstimate::Centre, 5, 2);
        assert!((apply(&c, 5, |x, _| 1.0 + (x - 2.0).powi(2)) - 1.0).abs() < 1e-9);
        assert_eq!(weights(PatchEstimate::Centre, 1, 1), vec![1.0]);
    }

    fn surface(w: u32, h: u32, f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| f(f64::from(x), f64::from(y)))
            .collect()
    }

    #[test]
    fn patch_fit_finds_slope_and_the_centre_bias_of_a_quartic() {
        let (w, h) = (32, 32);
        let (cx, cy) = (15.5, 15.5);
        // 100 + 2 per pixel along x, −1 along y, plus a quartic bump along x.
        let a4 = 1e-4;
        let q = |x: f64, y: f64| 100.0 + 2.0 * (x - cx) - (y - cy) + a4 * (x - cx).powi(4);
        let vals = surface(w, h, q);
        let c = weights(PatchEstimate::Centre, w, h);
        let fit = patch_fit(w, h, &vals, 1e-6, &c).unwrap();
        // The quartic's centre value is exactly 100; the quadratic's is off by −bias.
        let quad_centre: f64 = c.iter().zip(&vals).map(|(c, v)| c * v).sum();
        assert!((quad_centre + fit.bias - 100.0).abs() < 1e-9, "{fit:?}");
        // Continuous closed form: a quadratic fit to a·x⁴ on [−L, L] leaves (8/35)·a·L⁴·P4(x/L),
        // P4(0) = 3/8: the quadratic's centre is low by (3/35)·a·L⁴ (L = 16 pixels).
        let closed = 3.0 / 35.0 * a4 * 16f64.powi(4);
        assert!((fit.bias / closed - 1.0).abs() < 0.02, "{} vs {closed}", fit.bias);
        // Slopes at the centre: the quartic is even, so the linear terms are exact.
        assert!((fit.slope_px[0] - 2.0).abs() < 1e-9 && (fit.slope_px[1] + 1.0).abs() < 1e-9);
        assert!(!fit.misfit, "a quartic is described by a quartic");
        // A Gaussian lobe R = exp(−κ(u² + v²)) (u, v in half-sides): its bias, from the
        // quadratic surface alone, against the exact Σ c_p R_p − R(0).
        let kappa = 0.1;
        let lobe = surface(w, h, |x, y| {
            let (u, v) = ((x - cx) / 16.0, (y - cy) / 16.0);
            (-kappa * (u * u + v * v)).exp()
        });
        let exact: f64 = c.iter().zip(&lobe).map(|(c, v)| c * v).sum::<f64>() - 1.0;
        let lf = patch_fit(w, h, &lobe, 1e-12, &c).unwrap();
        assert!((lf.lobe_bias / exact - 1.0).abs() < 0.1, "{} vs {exact}", lf.lobe_bias);
        // Continuum: −κ²/2 · (2·3/35 + 2·1/9) ≈ −0.197 κ².
        assert!((exact / (-0.197 * kappa * kappa) - 1.0).abs() < 0.1, "{exact}");
        // Off-centre (the lobe's flank: slopes as well as curvature).
        let flank = surface(w, h, |x, y| {
            let (u, v) = ((x - cx) / 16.0 + 0.8, (y - cy) / 16.0 - 0.3);
            (-kappa * (u * u + v * v)).exp()
        });
        let r0 = (-kappa * (0.64f64 + 0.09)).exp();
        let exact: f64 = c.iter().zip(&flank).map(|(c, v)| c * v).sum::<f64>() - r0;
        let ff = patch_fit(w, h, &flank, 1e-12, &c).unwrap();
        assert!((ff.lobe_bias / exact - 1.0).abs() < 0.15, "{} vs {exact}", ff.lobe_bias);
        // A peak far narrower than the patch is not.
        let peak = surface(w, h, |x, y| {
            100.0 + 50.0 * (-((x - cx).powi(2) + (y - cy).powi(2)) / 2.0).exp()
        });
        assert!(patch_fit(w, h, &peak, 1e-2, &c).unwrap().misfit);
        assert_eq!(patch_fit(4, 4, &[1.0; 16], 1.0, &weights(PatchEstimate::Centre, 4, 4)), None);
        // The Gaussian lobe is the lobe model: its third-order terms are the lobe's.
        let sigma = 1.0 / 60.0; // per pixel, of the centre value: the simulator's ~60
        assert!(!patch_fit(w, h, &flank, (sigma * r0).powi(2), &c).unwrap().lobe_misfit);
    }

    /// A lobe's steep flank over a base 9× its centre value, R = 9 + exp(2u − u²/2 − 0.3v²)
    /// (u, v in half-sides; a m = 0.05 plastic 16° past specular on a 20 mm patch: ln f of
    /// the lobe falls by ~4 across it): the lobe model, which takes the slopes as all the
    /// lobe's, predicts 1/30 of the estimate's exact bias; the third-order terms show it, and
    /// the budget's patch part takes the quartic's Δ although it is not significant (1.6 σ_Δ).
    #[test]
    fn a_flank_over_a_base_fails_the_lobe_check_and_the_quartic_counts() {
        let (w, h) = (32, 32);
        let c = weights(PatchEstimate::Centre, w, h);
        let r = |x: f64, y: f64| {
            let (u, v) = ((x - 15.5) / 16.0, (y - 15.5) / 16.0);
            9.0 + (2.0 * u - 0.5 * u * u - 0.3 * v * v).exp()
        };
        let vals = surface(w, h, r);
        let exact: f64 = c.iter().zip(&vals).map(|(c, v)| c * v).sum::<f64>() - 10.0;
        let var = 0.5f64.powi(2); // 1/20 of the value per pixel: Δ within its noise
        let fit = patch_fit(w, h, &vals, var, &c).unwrap();
        assert!(fit.lobe_misfit, "{fit:?}");
        assert!(fit.lobe_bias.abs() < exact.abs() / 10.0, "{} vs {exact}", fit.lobe_bias);
        assert!((-fit.bias / exact - 1.0).abs() < 0.1, "Δ {} vs {exact}", fit.bias);
        assert!(fit.bias.abs() < crate::measure::budget::PATCH_BIAS_SIGNIFICANCE * fit.bias_std);
        assert_eq!(crate::measure::budget::patch_part(&fit), fit.bias.abs());
        // Without the misfit the insignificant Δ would not count: the lobe's 1/30 would.
        let trusted = PatchFit { lobe_misfit: false, ..fit };
        assert_eq!(crate::measure::budget::patch_part(&trusted), fit.lobe_bias.abs());
    }
}
