//! From per-pixel rates to one value for the patch: a weight map c_p (Σ c_p = 1) so that the
//! value is Σ c_p R_p — the plain region-of-interest mean, or the patch-centre value of a
//! least-squares quadratic surface. Owns only the weights; merging frames is `hdr`.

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
    let (cx, cy) = ((f64::from(width) - 1.0) / 2.0, (f64::from(height) - 1.0) / 2.0);
    let scale = f64::from(width.max(height)) / 2.0;
    // The basis terms the ROI's shape can support (a quadratic needs 3 pixels along its axis).
    let (fit_u, fit_v) = (width >= 3, height >= 3);
    let basis = |x: u32, y: u32| -> Vec<f64> {
        let u = (f64::from(x) - cx) / scale;
        let v = (f64::from(y) - cy) / scale;
        let mut b = vec![1.0];
        if fit_u {
            b.extend([u, u * u]);
        }
        if fit_v {
            b.extend([v, v * v]);
        }
        if fit_u && fit_v {
            b.push(u * v);
        }
        b
    };
    let rows: Vec<Vec<f64>> = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| basis(x, y))
        .collect();
    let k = rows[0].len(); // ok: n > 0
    let mut gram = DMatrix::<f64>::zeros(k, k);
    for r in &rows {
        let phi = DVector::from_column_slice(r);
        gram += &phi * phi.transpose();
    }
    let Some(chol) = gram.cholesky() else {
        return mean;
    };
    // c_p = (G⁻¹ φ_p)_0 = φ_p · (G⁻¹ e_0), G symmetric.
    let mut e0 = DVector::<f64>::zeros(k);
    e0[0] = 1.0;
    let g0 = chol.solve(&e0);
    rows.iter().map(|r| r.iter().zip(g0.iter()).map(|(a, b)| a * b).sum()).collect()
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

    #[test]
    fn thin_rois_fit_what_they_can() {
        let c = weights(PatchEstimate::Centre, 5, 2);
        assert!((apply(&c, 5, |x, _| 1.0 + (x - 2.0).powi(2)) - 1.0).abs() < 1e-9);
        assert_eq!(weights(PatchEstimate::Centre, 1, 1), vec![1.0]);
    }
}
