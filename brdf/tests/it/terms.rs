//! The terms against independent truth: Beckmann normalization by quadrature (the test that
//! catches the lecture's exponent typo), the dielectric Fresnel formula against a derivation
//! from Snell's law and the s/p amplitudes, and the conductor Fresnel against the dielectric
//! limit, the normal-incidence closed form and the real-arithmetic (a, b) formula.

use gonio_brdf::*;
use std::f64::consts::{FRAC_PI_2, PI};

/// ∫ D(h) (n·h) dω_h = 2π ∫₀^{π/2} D(cos θ) cos θ sin θ dθ by Simpson's rule.
fn hemisphere_integral(d: impl Fn(f64) -> f64) -> f64 {
    let n = 200_000;
    let h = FRAC_PI_2 / n as f64;
    let g = |t: f64| d(t.cos()) * t.cos() * t.sin();
    let mut s = g(0.0) + g(FRAC_PI_2);
    for i in 1..n {
        s += if i % 2 == 1 { 4.0 } else { 2.0 } * g(i as f64 * h);
    }
    2.0 * PI * s * h / 3.0
}

#[test]
fn beckmann_normalization_by_quadrature() {
    for m in [0.05, 0.1, 0.3, 0.6, 1.0] {
        let raw = hemisphere_integral(|c| beckmann(c, m));
        let norm = hemisphere_integral(|c| beckmann_normalized(c, m));
        assert!((raw - PI).abs() < 1e-9 * PI, "raw Beckmann m = {m}: ∫ = {raw}, want π");
        assert!((norm - 1.0).abs() < 1e-9, "normalized Beckmann m = {m}: ∫ = {norm}, want 1");
    }
}

#[test]
fn the_lectures_printed_exponent_fails_the_quadrature() {
    // The typo (−1 − c²)/(c² m²) instead of (c² − 1)/(c² m²): the same test would catch it.
    let typo = |c: f64, m: f64| ((-1.0 - c * c) / (c * c * m * m)).exp() / (m * m * c.powi(4));
    let i = hemisphere_integral(|c| if c > 0.0 { typo(c, 0.1) } else { 0.0 });
    assert!(i < 1e-80, "typo form integrates to {i}");
    assert!(typo(1.0, 0.1) < 1e-80 && (beckmann(1.0, 0.1) - 100.0).abs() < 1e-12);
}

#[test]
fn beckmann_edges() {
    assert_eq!(beckmann(0.0, 0.3), 0.0);
    assert_eq!(beckmann(-0.5, 0.3), 0.0);
    assert_eq!(beckmann(1e-300, 1.0), 0.0);
    assert_eq!(beckmann(1.0, 1e-3), 1e6);
    assert!(beckmann(0.999, 1e-3).is_finite());
}

/// Unpolarized reflectance from Snell's law and the Fresnel amplitude coefficients
/// r_s = (n₁cos θi − n₂cos θt)/(n₁cos θi + n₂cos θt), r_p = (n₂cos θi − n₁cos θt)/(n₂cos θi + n₁cos θt),
/// with n₁ = 1, n₂ = n, sin θt = sin θi / n; total internal reflection when sin θt > 1.
fn fresnel_snell(theta_i: f64, n: f64) -> f64 {
    let sin_t = theta_i.sin() / n;
    if sin_t > 1.0 {
        return 1.0;
    }
    let (ci, ct) = (theta_i.cos(), (1.0 - sin_t * sin_t).sqrt());
    let rs = (ci - n * ct) / (ci + n * ct);
    let rp = (n * ci - ct) / (n * ci + ct);
    0.5 * (rs * rs + rp * rp)
}

#[test]
fn fresnel_matches_snell_derivation() {
    for n in [1.0001, 1.33, 1.5, 2.4, 1.0 / 1.5] {
        for i in 0..=9000 {
            let theta = (i as f64 * 0.01).to_radians().min(FRAC_PI_2);
            let (got, want) = (fresnel(theta.cos(), n), fresnel_snell(theta, n));
            if want == 1.0 {
                assert_eq!(got, 1.0, "n = {n}, θ = {}°: TIR must be exactly 1", i as f64 * 0.01);
            } else {
                assert!(
                    (got - want).abs() <= 1e-10 * want + 1e-15,
                    "n = {n}, θ = {}°: {got} vs Snell {want}",
                    i as f64 * 0.01
                );
            }
            assert!((0.0..=1.0).contains(&got));
        }
        assert_eq!(fresnel(0.0, n), 1.0, "grazing limit for n = {n}");
    }
}

#[test]
fn fresnel_at_n_equal_one_is_zero() {
    for i in 0..=90 {
        assert_eq!(fresnel(f64::to_radians(i as f64).cos(), 1.0), 0.0);
        assert!(fresnel_conductor(f64::to_radians(i as f64).cos(), 1.0, 0.0) < 1e-30);
    }
    assert_eq!(fresnel(0.0, 1.0), 0.0);
    // Continuity towards n = 1.
    assert!(fresnel(0.5, 1.0 + 1e-9) < 1e-15 && fresnel(0.5, 1.0 - 1e-9) < 1e-15);
}

#[test]
fn schlick_exact_at_the_ends() {
    assert_eq!(schlick(1.0, 0.04), 0.04);
    assert_eq!(schlick(0.0, 0.04), 1.0);
}

/// Both forms cancel near n = 1 (relative rounding ~ ε/(n − 1) = 2e-12 at n = 1.0001), so they
/// agree to 1e-10 relative, as the Snell comparison above.
#[test]
fn conductor_with_k_zero_is_the_dielectric() {
    for n in [1.0001, 1.33, 1.5, 2.4, 1.0 / 1.5, 0.2] {
        for i in 0..=900 {
            let c = (i as f64 * 0.1).to_radians().cos();
            let (got, want) = (fresnel_conductor(c, n, 0.0), fresnel(c, n));
            assert!(
                (got - want).abs() <= 1e-10 * want + 1e-15,
                "n {n}, θ {}°: {got} vs {want}",
                i as f64 * 0.1
            );
        }
    }
}

/// The classical real-arithmetic conductor reflectance (e.g. Born & Wolf; Cook & Torrance 1982
/// appendix): with s = sin θ, c = cos θ, t = tan θ,
/// a² + b² = √((n² − k² − s²)² + 4n²k²), a² = ½(a² + b² + n² − k² − s²),
/// R_s = (a² + b² − 2ac + c²)/(a² + b² + 2ac + c²),
/// R_p = R_s (a² + b² − 2as·t + s²t²)/(a² + b² + 2as·t + s²t²).
fn conductor_real_formula(theta: f64, n: f64, k: f64) -> f64 {
    let (s, c, t) = (theta.sin(), theta.cos(), theta.tan());
    let x = n * n - k * k - s * s;
    let a2b2 = (x * x + 4.0 * n * n * k * k).sqrt();
    let a = (0.5 * (a2b2 + x)).sqrt();
    let rs = (a2b2 - 2.0 * a * c + c * c) / (a2b2 + 2.0 * a * c + c * c);
    let rp =
        rs * (a2b2 - 2.0 * a * s * t + s * s * t * t) / (a2b2 + 2.0 * a * s * t + s * s * t * t);
    0.5 * (rs + rp)
}

#[test]
fn conductor_matches_real_formula_and_normal_incidence() {
    let gold = [(0.14, 3.697), (0.43, 2.455), (1.38, 1.914)];
    for &(n, k) in gold.iter().chain(&[(1.5, 0.1), (0.05, 7.0), (2.9, 3.0)]) {
        for i in 0..=890 {
            let theta = (i as f64 * 0.1).to_radians();
            let (got, want) =
                (fresnel_conductor(theta.cos(), n, k), conductor_real_formula(theta, n, k));
            assert!(
                (got - want).abs() <= 1e-12,
                "n {n} k {k} θ {}°: {got} vs {want}",
                i as f64 * 0.1
            );
        }
        let f0 = ((n - 1.0) * (n - 1.0) + k * k) / ((n + 1.0) * (n + 1.0) + k * k);
        assert!((fresnel_conductor(1.0, n, k) - f0).abs() < 1e-15);
        assert!((f0_conductor(n, k) - f0).abs() < 1e-15);
        assert_eq!(fresnel_conductor(0.0, n, k), 1.0);
    }
    // Gold's red channel (Johnson & Christy, 659 nm): R(0) = ((0.86)² + 3.697²)/((1.14)² + 3.697²).
    let r0 = (0.86f64.powi(2) + 3.697f64.powi(2)) / (1.14f64.powi(2) + 3.697f64.powi(2));
    assert!((fresnel_conductor(1.0, 0.14, 3.697) - r0).abs() < 1e-15);
    assert!((r0 - 0.9626).abs() < 1e-4, "gold is ~96 % reflective in the red: {r0}");
}

#[test]
fn geometry_term() {
    // G = min(1, 2(n·h)(n·ωo)/(ωo·h), 2(n·h)(n·ωi)/(ωo·h)) by hand.
    assert_eq!(geometry(1.0, 0.5, 0.5, 0.5), 1.0);
    assert!((geometry(0.9, 0.1, 0.8, 0.6) - 2.0 * 0.9 * 0.1 / 0.6).abs() < 1e-15);
    assert!((geometry(0.9, 0.8, 0.1, 0.6) - 2.0 * 0.9 * 0.1 / 0.6).abs() < 1e-15);
    assert_eq!(geometry(0.9, 0.8, 0.8, 0.0), 0.0);
    assert!(geometry(f64::NAN, 0.5, 0.5, 0.5).is_nan(), "NaN must not become 1");
    assert!(geometry(0.9, f64::NAN, 0.5, 0.5).is_nan());
}
