//! The RGB → spectrum step of spectral `.bsdf` files: a linear uplift. Each RGB value becomes
//! the piecewise-linear spectrum through (λB, B), (λG, G), (λR, R), constant below λB and
//! above λR — the `wavelengths` field holds exactly these three knots, so the readers' linear
//! interpolation in λ (Mitsuba's and pbrt-v4's `spectra` interpolant) reproduces it exactly.
//! Owns the knots, the basis and the CIE ȳ check of luminance; the file layout is `rgl`'s.
//!
//! Why this uplift: it is linear, so uplifting the fitted kd/ks of a Cook–Torrance material or
//! the RGB f of any model (the conductor's per-channel complex IOR included) gives the same
//! spectrum; it is a convex combination of the channels at every λ (a spectrum stays within
//! [min, max] of its RGB, so an albedo ≤ 1 stays ≤ 1 and a grey stays flat); and its knots are
//! chosen so that CIE Y of the spectrum is the BT.709 luminance of the RGB value
//! (0.2126 R + 0.7152 G + 0.0722 B), the `luminance` field of either kind of file. It does not
//! keep sRGB chromaticity exactly (no linear non-negative uplift can): a spectral render of
//! the file matches the RGB render in luminance, not in hue.

/// The knots (nm, increasing): λB, λG, λR. λG = 540 nm is chosen; λB and λR solve
/// ∫ b_B ȳ dλ / ∫ ȳ dλ = 0.0722 and ∫ b_R ȳ dλ / ∫ ȳ dλ = 0.2126 over 360–830 nm (the range
/// Mitsuba and pbrt-v4 sample) with [`cie_y_bar`].
pub const WAVELENGTHS_NM: [f32; 3] = [425.27, 540.0, 674.58];

/// The basis spectra at λ (nm), in RGB order [b_R, b_G, b_B]: b_B = 1 below λB falling
/// linearly to 0 at λG, b_R = 0 below λG rising linearly to 1 at λR, b_G = 1 − b_R − b_B
/// (a tent on [λB, λR] peaking at λG). Non-negative, summing to 1 at every λ.
pub fn basis(lambda_nm: f64) -> [f64; 3] {
    let [lb, lg, lr] = WAVELENGTHS_NM.map(f64::from);
    let b = ((lg - lambda_nm) / (lg - lb)).clamp(0.0, 1.0);
    let r = ((lambda_nm - lg) / (lr - lg)).clamp(0.0, 1.0);
    [r, 1.0 - r - b, b]
}

/// The uplifted spectrum of `rgb` at λ (nm): Σ_c b_c(λ) rgb_c, in the unit of `rgb`.
pub fn spectrum(rgb: [f64; 3], lambda_nm: f64) -> f64 {
    let b = basis(lambda_nm);
    b[0] * rgb[0] + b[1] * rgb[1] + b[2] * rgb[2]
}

/// The spectrum of `rgb` at the knots, in `wavelengths` order: [B, G, R].
pub fn at_knots(rgb: [f64; 3]) -> [f64; 3] {
    [rgb[2], rgb[1], rgb[0]]
}

/// The RGB value whose uplift passes through `s` at the knots (`s` in `wavelengths` order):
/// the inverse of [`at_knots`]. For a spectrum from another source, its samples at λR, λG, λB.
pub fn rgb_of_knots(s: [f64; 3]) -> [f64; 3] {
    [s[2], s[1], s[0]]
}

/// One piecewise Gaussian lobe of Wyman, Sloan & Shirley 2013: exp(−½ ((λ − μ)/σ)²) with σ = σ1
/// below μ and σ2 above.
fn lobe(lambda: f64, mu: f64, s1: f64, s2: f64) -> f64 {
    let t = (lambda - mu) / if lambda < mu { s1 } else { s2 };
    (-0.5 * t * t).exp()
}

/// CIE 1931 2° ȳ(λ) (λ in nm, dimensionless, peak ≈ 1 at 555 nm) by the multi-lobe fit of
/// Wyman, Sloan & Shirley 2013, "Simple Analytic Approximations to the CIE XYZ Color Matching
/// Functions" (JCGT 2(2), eq. 2): ȳ = 0.821 g(568.8, 46.9, 40.5) + 0.286 g(530.9, 16.3, 31.1).
pub fn cie_y_bar(lambda_nm: f64) -> f64 {
    0.821 * lobe(lambda_nm, 568.8, 46.9, 40.5) + 0.286 * lobe(lambda_nm, 530.9, 16.3, 31.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CIE Y of each basis spectrum, ∫ b_c ȳ dλ / ∫ ȳ dλ over 360–830 nm (1/20 nm steps).
    fn luminance_weights() -> [f64; 3] {
        let (mut w, mut total) = ([0.0; 3], 0.0);
        let n = 470 * 20;
        for s in 0..=n {
            let l = 360.0 + 470.0 * s as f64 / n as f64;
            let y = cie_y_bar(l) * if s == 0 || s == n { 0.5 } else { 1.0 };
            let b = basis(l);
            (0..3).for_each(|c| w[c] += b[c] * y);
            total += y;
        }
        w.map(|v| v / total)
    }

    #[test]
    fn the_fit_of_y_bar_matches_cie_tabulated_values() {
        // CIE 1931 2° ȳ, tabulated (CIE 015:2004, table T.4).
        for (l, y) in [(450.0, 0.038), (500.0, 0.323), (555.0, 1.0), (600.0, 0.631), (650.0, 0.107)]
        {
            assert!((cie_y_bar(l) - y).abs() < 0.02, "ȳ({l}) = {} vs {y}", cie_y_bar(l));
        }
    }

    #[test]
    fn luminance_of_the_uplift_is_bt709_luminance() {
        let w = luminance_weights();
        let bt709 = [0.2126, 0.7152, 0.0722];
        for c in 0..3 {
            assert!((w[c] - bt709[c]).abs() < 2e-4, "channel {c}: {} vs {}", w[c], bt709[c]);
        }
    }

    #[test]
    fn the_uplift_is_a_convex_combination_through_the_knots() {
        let rgb = [0.45, 0.12, 0.06];
        for (k, &l) in WAVELENGTHS_NM.iter().enumerate() {
            assert_eq!(spectrum(rgb, f64::from(l)), at_knots(rgb)[k]);
        }
        for s in 0..=470 {
            let l = 360.0 + s as f64;
            let b = basis(l);
            assert!(b.iter().all(|&v| v >= 0.0) && (b.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let v = spectrum(rgb, l);
            assert!((0.06..=0.45).contains(&v), "{l}: {v}");
        }
        assert_eq!(rgb_of_knots(at_knots(rgb)), rgb);
    }
}
