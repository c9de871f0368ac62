//! The lobe model of a patch, R = a₀·exp(g) with g quadratic in (u, v): the estimate's bias it
//! predicts from the quadratic surface alone (`Lobe::bias`), and whether it describes the
//! patch at all, judged by the quartic's third-order terms (`Lobe::misfit`). Owns the model
//! and its check; the surfaces and their fits are `patch`'s, the budget's use of both `budget`'s.

use nalgebra::DVector;

use super::Surface;

/// χ² of the lobe's four third-order terms against the quartic's (`Lobe::misfit`) beyond which
/// the lobe does not describe the patch: the 99th percentile of χ² with 4 degrees of freedom,
/// so a patch the lobe describes fails by chance in 1 of 100.
pub const LOBE_CHECK_CHI2: f64 = 13.28;

/// The quadratic surface read as a lobe: R = a₀·exp(αu + βv + γu² + δuv + εv²), u, v in the
/// basis's scaled units (half the ROI's longer side), R in DN/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Lobe {
    a0: f64,
    alpha: f64,
    beta: f64,
    gamma: f64,
    delta: f64,
    eps: f64,
}

impl Lobe {
    /// The lobe of the quadratic's coefficients `a2` (order of `basis(2, …)`: 1, v, v², u, uv,
    /// u²). To second order R/a₀ = 1 + αu + βv + (γ + α²/2)u² + (δ + αβ)uv + (ε + β²/2)v²,
    /// which gives g. `None` where a₀ is not positive and finite.
    pub(super) fn of_quadratic(a2: &DVector<f64>) -> Option<Lobe> {
        let a0 = a2[0];
        if !(a0 > 0.0 && a0.is_finite()) || a2.len() < 6 {
            return None;
        }
        let (alpha, beta) = (a2[3] / a0, a2[1] / a0);
        Some(Lobe {
            a0,
            alpha,
            beta,
            gamma: a2[5] / a0 - alpha * alpha / 2.0,
            delta: a2[4] / a0 - alpha * beta,
            eps: a2[2] / a0 - beta * beta / 2.0,
        })
    }

    /// The bias Σ c_p R_p − R(0) of the estimate with weights `c_p` on this lobe, DN/s.
    ///
    /// The even fourth-order terms of exp(g), those that bias a centre on a symmetric patch,
    /// are
    ///
    ///   c₄₀ = γ²/2 + α²γ/2 + α⁴/24,   c₀₄ = ε²/2 + β²ε/2 + β⁴/24,
    ///   c₂₂ = (2γε + δ²)/2 + (α²ε + β²γ + 2αβδ)/2 + α²β²/4,
    ///
    /// and the bias is a₀ (c₄₀ Σc_p u⁴ + c₂₂ Σc_p u²v² + c₀₄ Σc_p v⁴) (the quadratic terms are
    /// reproduced exactly by the centre estimate; for the plain mean they are its bias too, not
    /// counted here). A Beckmann lobe is exp(−tan²θh/m²), and over a patch θh moves nearly
    /// linearly with u, v. Limits: where f is not one lobe — a diffuse base under it, a kink,
    /// the grazing rise, a flank steeper than these terms reach — the prediction is low or
    /// off ([`Lobe::misfit`] tells), and the quartic's own `bias` is the measure.
    pub(super) fn bias(&self, quad: &Surface, c_p: &[f64]) -> f64 {
        let Lobe { a0, alpha, beta, gamma, delta, eps } = *self;
        let c40 = gamma * gamma / 2.0 + alpha * alpha * gamma / 2.0 + alpha.powi(4) / 24.0;
        let c04 = eps * eps / 2.0 + beta * beta * eps / 2.0 + beta.powi(4) / 24.0;
        let c22 = (2.0 * gamma * eps + delta * delta) / 2.0
            + (alpha * alpha * eps + beta * beta * gamma + 2.0 * alpha * beta * delta) / 2.0
            + alpha * alpha * beta * beta / 4.0;
        // The rows hold 1, v, v², u, uv, u²: u = row[3], v = row[1].
        let (mut p40, mut p22, mut p04) = (0.0, 0.0, 0.0);
        for (r, c) in quad.rows().zip(c_p) {
            let (u2, v2) = (r[3] * r[3], r[1] * r[1]);
            p40 += c * u2 * u2;
            p22 += c * u2 * v2;
            p04 += c * v2 * v2;
        }
        let b = a0 * (c40 * p40 + c22 * p22 + c04 * p04);
        if b.is_finite() {
            b
        } else {
            0.0
        }
    }

    /// The third-order Taylor coefficients of a₀·exp(g) (from g₁g₂ + g₁³/6, g₁ and g₂ the
    /// linear and quadratic parts of g), DN/s per scaled unit³, for u³, u²v, uv², v³:
    ///
    ///   a₀ (αγ + α³/6),  a₀ (αδ + βγ + α²β/2),  a₀ (αε + βδ + αβ²/2),  a₀ (βε + β³/6).
    fn third_order(&self) -> [f64; 4] {
        let Lobe { a0, alpha: a, beta: b, gamma: g, delta: d, eps: e } = *self;
        [
            a0 * (a * g + a.powi(3) / 6.0),
            a0 * (a * d + b * g + a * a * b / 2.0),
            a0 * (a * e + b * d + a * b * b / 2.0),
            a0 * (b * e + b.powi(3) / 6.0),
        ]
    }

    /// True when the lobe does not describe the patch: the quartic's third-order coefficients
    /// (of `quart`'s terms u³, u²v, uv², v³ in `a4`) differ from the lobe's
    /// ([`Lobe::third_order`]) by χ² = rᵀ (v · G⁻¹₃)⁻¹ r > [`LOBE_CHECK_CHI2`], G⁻¹₃ the
    /// quartic's coefficient covariance over those terms per unit pixel variance `pixel_var`
    /// (v). The third-order terms are the lowest the quadratic does not fit, as well
    /// determined as its curvatures; a base under a lobe's flank (R = b + s·exp(g): the lobe's
    /// slopes are those of s, not of a₀) or a flank steeper than the lobe's Taylor terms reach
    /// shows in them long before its bias is significant in the quartic's noisy `bias`. The
    /// lobe's own prediction, from the better-determined lower orders, is taken as exact (on
    /// a steep, noisy patch that can only fail the check more often, never hide a misfit).
    /// False where the noise is unknown (v ≤ 0) or the quartic lacks the terms.
    pub(super) fn misfit(&self, quart: &Surface, a4: &DVector<f64>, pixel_var: f64) -> bool {
        if !(pixel_var > 0.0 && pixel_var.is_finite()) {
            return false;
        }
        let cubic = [(3, 0), (2, 1), (1, 2), (0, 3)];
        let Some(idx) = cubic
            .iter()
            .map(|t| quart.terms.iter().position(|s| s == t))
            .collect::<Option<Vec<usize>>>()
        else {
            return false;
        };
        let lobe = self.third_order();
        let r = DVector::from_iterator(4, idx.iter().zip(lobe).map(|(&i, l)| a4[i] - l));
        let cov = nalgebra::DMatrix::from_fn(4, 4, |i, j| quart.inverse[(idx[i], idx[j])]);
        let Some(chol) = cov.cholesky() else {
            return false;
        };
        let chi2 = r.dot(&chol.solve(&r)) / pixel_var;
        chi2 > LOBE_CHECK_CHI2
    }
}
