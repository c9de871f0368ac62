//! The microfacet distribution an RGL file is parameterized by (Dupuy & Jakob 2018, "An
//! Adaptive Parameterization for Efficient Material Acquisition and Rendering", §4: the NDF
//! from retro-reflection by power iteration, and the projected area σ). Isotropic: functions of
//! θ on a fine grid. Owns the physics of D and σ; grids and warps are `grid`'s.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use crate::coords::spherical_to_vec;
use crate::models::Brdf;
use glam::DVec3;

/// Points of the fine θ grid on [0, π/2] that D and σ are computed on.
pub const FINE: usize = 512;

/// Power iterations (the paper's converge in a handful; 12 leaves < 1e-6 change).
const ITERATIONS: usize = 12;

/// D is kept at least this fraction of its maximum, so that f·cosθo·4σ/D stays finite
/// where a narrow lobe's D underflows (there f underflows too and the stored value is ~0).
pub const FLOOR: f64 = 1e-7;

/// Relative luminance of linear sRGB (ITU-R BT.709): Y = 0.2126 R + 0.7152 G + 0.0722 B.
pub fn luminance(rgb: [f64; 3]) -> f64 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

/// θ of fine-grid point `j`: θ_j = j/(FINE − 1) · π/2 (radians).
pub fn fine_theta(j: usize) -> f64 {
    j as f64 / (FINE - 1) as f64 * FRAC_PI_2
}

/// ∫₀^{2π} max(0, a + b cos φ) dφ for b ≥ 0 (dimensionless): 2πa when a ≥ b, 0 when a ≤ −b,
/// else 2(a·acos(−a/b) + √(b² − a²)).
pub fn clamped_cosine_azimuth(a: f64, b: f64) -> f64 {
    if a >= b {
        TAU * a
    } else if a <= -b {
        0.0
    } else {
        2.0 * (a * (-a / b).acos() + (b * b - a * a).sqrt())
    }
}

/// Linear interpolation of a fine-grid function at θ (radians, clamped to [0, π/2]).
pub fn at_theta(d: &[f64], theta: f64) -> f64 {
    let x = (theta.clamp(0.0, FRAC_PI_2) / FRAC_PI_2) * (d.len() - 1) as f64;
    let i = (x.floor() as usize).min(d.len() - 2);
    let t = x - i as f64;
    d[i] * (1.0 - t) + d[i + 1] * t
}

/// Projected area of the microsurface seen from θ (Heitz 2014 eq. 2; the paper's σ):
/// σ(ω) = ∫ D(m) max(0, ω·m) dω_m, for isotropic D given on the fine grid (1/sr · sr = 1;
/// σ(0) = 1 for a normalized D). The azimuthal integral is [`clamped_cosine_azimuth`], the
/// polar one a trapezoid sum over the grid.
pub fn projected_area(d: &[f64], theta: f64) -> f64 {
    let (st, ct) = theta.sin_cos();
    let h = FRAC_PI_2 / (d.len() - 1) as f64;
    let mut sum = 0.0;
    for (j, &dj) in d.iter().enumerate() {
        let (sm, cm) = fine_theta_n(j, d.len()).sin_cos();
        let w = if j == 0 || j == d.len() - 1 { 0.5 } else { 1.0 };
        sum += w * dj * sm * clamped_cosine_azimuth(ct * cm, st * sm);
    }
    sum * h
}

fn fine_theta_n(j: usize, n: usize) -> f64 {
    j as f64 / (n - 1) as f64 * FRAC_PI_2
}

/// Scales `d` so that ∫ D(m) cos θm dω_m = 2π ∫ D cos θ sin θ dθ = 1.
fn normalize(d: &mut [f64]) {
    let h = FRAC_PI_2 / (d.len() - 1) as f64;
    let mut sum = 0.0;
    for (j, &dj) in d.iter().enumerate() {
        let w = if j == 0 || j == d.len() - 1 { 0.5 } else { 1.0 };
        let t = fine_theta_n(j, d.len());
        sum += w * dj * t.cos() * t.sin();
    }
    let norm = TAU * sum * h;
    if norm > 0.0 && norm.is_finite() {
        d.iter_mut().for_each(|v| *v /= norm);
    }
}

/// The NDF of a BRDF from its retro-reflection (the paper's §4.1 power iteration): for a
/// microfacet BRDF f(ω, ω) = F·D(ω)/(4 cos θ σ(ω)), so D is the fixed point of
/// D ← Y(f(ω, ω)) · cos θ · σ_D(ω), normalized as [`normalize`] says. Y is [`luminance`].
/// A diffuse part gives D a broad floor (as the paper's measured NDFs have), which keeps
/// the stored value f·cosθo·4σ/D smooth. Values below [`FLOOR`] × max are raised to it; a
/// BRDF with no retro-reflection at all gets the uniform D = 1/π.
pub fn retro_ndf(brdf: &dyn Brdf) -> Vec<f64> {
    let retro: Vec<f64> = (0..FINE)
        .map(|j| {
            let w: DVec3 = spherical_to_vec(fine_theta(j), 0.0);
            luminance(brdf.eval(w, w)).max(0.0)
        })
        .collect();
    let mut d: Vec<f64> = (0..FINE).map(|j| retro[j] * fine_theta(j).cos().powi(2)).collect();
    if !d.iter().any(|&v| v > 0.0 && v.is_finite()) {
        return vec![1.0 / PI; FINE];
    }
    floor(&mut d);
    normalize(&mut d);
    for _ in 0..ITERATIONS {
        let sigma: Vec<f64> = (0..FINE).map(|j| projected_area(&d, fine_theta(j))).collect();
        d = (0..FINE).map(|j| retro[j] * fine_theta(j).cos() * sigma[j]).collect();
        floor(&mut d);
        normalize(&mut d);
    }
    d
}

fn floor(d: &mut [f64]) {
    let max = d.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
    for v in d.iter_mut() {
        if !v.is_finite() || *v < FLOOR * max {
            *v = FLOOR * max;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{beckmann_normalized, Material};

    #[test]
    fn projected_area_of_beckmann_matches_smith() {
        // For a normalized D, σ(ω) = cos θ (1 + Λ(θ)); Beckmann's Λ(a) = (erf(a)... ) is
        // checked at normal incidence (σ = 1) and through symmetry of the clamped cosine.
        let m = 0.3;
        let d: Vec<f64> = (0..FINE).map(|j| beckmann_normalized(fine_theta(j).cos(), m)).collect();
        assert!((projected_area(&d, 0.0) - 1.0).abs() < 2e-3, "{}", projected_area(&d, 0.0));
        // Smith/Beckmann: Λ(θ) ≈ for a = 1/(m tan θ) ≥ 1.6: 0; σ(60°) with a = 1.92 ≈ cos 60°.
        let s = projected_area(&d, 60f64.to_radians());
        assert!((s - 0.5).abs() < 5e-3, "{s}");
    }

    #[test]
    fn clamped_cosine_limits() {
        assert!((clamped_cosine_azimuth(0.0, 1.0) - 2.0).abs() < 1e-12);
        assert_eq!(clamped_cosine_azimuth(-2.0, 1.0), 0.0);
        assert!((clamped_cosine_azimuth(1.0, 0.0) - TAU).abs() < 1e-12);
    }

    #[test]
    fn retro_ndf_of_a_conductor_is_its_beckmann_lobe() {
        let gold = Material::preset("gold").unwrap();
        let d = retro_ndf(&gold);
        // The fixed point is F·D_beckmann up to the slowly varying F(1)/F and G terms: the
        // half-width where D falls to 1/e is at tan θ = m (0.2) within a few percent.
        let target = d[0] / std::f64::consts::E;
        let j = d.iter().position(|&v| v < target).unwrap();
        let t = fine_theta(j).tan();
        assert!((t - 0.2).abs() < 0.01, "{t}");
    }
}
