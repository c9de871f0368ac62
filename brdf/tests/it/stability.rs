//! The stability contract of DESIGN.md §3 as properties over every model and its whole
//! documented parameter range: finite and ≥ 0 above the horizon, 0 below it, 0 for ωi = −ωo,
//! reciprocity to 1e-12 relative; with θ = 90° exactly, m = 1e-3 and n → 1 among the draws.

use glam::DVec3;
use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::*;
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (0.0..=1.0f64).prop_map(move |u| (lo.ln() + u * (hi.ln() - lo.ln())).exp())
}

/// Beckmann m over [1e-3, 1], with the ends drawn often.
fn roughness() -> impl Strategy<Value = f64> {
    prop_oneof![1 => Just(1e-3), 1 => Just(1.0), 4 => log_uniform(1e-3, 1.0)]
}

/// Index over (0, 10], with n → 1 (both sides), n = 1, n < 1 (TIR) and the top end.
fn index() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(1.0),
        1 => Just(1.0 + 1e-12),
        1 => Just(1.0 - 1e-12),
        1 => Just(10.0),
        6 => log_uniform(1e-4, 10.0),
    ]
}

fn rgb(lo: f64, hi: f64) -> impl Strategy<Value = [f64; 3]> {
    [lo..=hi, lo..=hi, lo..=hi]
}

fn normalization() -> impl Strategy<Value = Normalization> {
    prop_oneof![Just(Normalization::Classic), Just(Normalization::Walter)]
}

fn fresnel_kind() -> impl Strategy<Value = FresnelKind> {
    prop_oneof![Just(FresnelKind::Exact), Just(FresnelKind::Schlick)]
}

fn material() -> impl Strategy<Value = Material> {
    let lambert = rgb(0.0, 1.0).prop_map(|kd| Material::from(Lambert { kd }));
    let ct = (
        rgb(0.0, 1.0),
        rgb(0.0, 100.0),
        roughness(),
        index(),
        normalization(),
        fresnel_kind(),
        prop_oneof![Just(Diffuse::Lambert), Just(Diffuse::FresnelWeighted)],
    )
        .prop_map(|(kd, ks, roughness, ior, normalization, fresnel, diffuse)| {
            Material::from(CookTorrance { kd, ks, roughness, ior, normalization, diffuse, fresnel })
        });
    let conductor = (
        rgb(0.0, 100.0),
        roughness(),
        [index(), index(), index()],
        rgb(0.0, 100.0),
        normalization(),
        fresnel_kind(),
    )
        .prop_map(|(ks, roughness, eta, k, normalization, fresnel)| {
            Material::from(Conductor { ks, roughness, eta, k, normalization, fresnel })
        });
    prop_oneof![1 => lambert, 3 => ct, 2 => conductor]
}

/// Polar angle over the upper hemisphere including exactly 0, exactly 90° and just below it.
fn theta_up() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(0.0),
        1 => Just(FRAC_PI_2),
        1 => Just(FRAC_PI_2 - 1e-9),
        1 => Just(FRAC_PI_2 - 1e-6),
        8 => 0.0..=FRAC_PI_2,
    ]
}

fn dir_up() -> impl Strategy<Value = DVec3> {
    (theta_up(), 0.0..TAU).prop_map(|(t, p)| spherical_to_vec(t, p))
}

fn dir_down() -> impl Strategy<Value = DVec3> {
    (FRAC_PI_2 + 1e-9..=PI, 0.0..TAU).prop_map(|(t, p)| spherical_to_vec(t, p))
}

/// A specular-ish pair: ωo near the mirror direction of ωi, where narrow lobes are tallest.
fn pair_near_specular() -> impl Strategy<Value = (DVec3, DVec3)> {
    (theta_up(), 0.0..TAU, -0.01..0.01f64, -0.01..0.01f64).prop_map(|(t, p, dt, dp)| {
        let to = (t + dt).clamp(0.0, FRAC_PI_2);
        (spherical_to_vec(t, p), spherical_to_vec(to, p + PI + dp))
    })
}

fn assert_finite_nonneg(f: [f64; 3], m: &Material, wi: DVec3, wo: DVec3) {
    for v in f {
        assert!(v.is_finite() && v >= 0.0, "f = {f:?} for {m:?} at ωi {wi:?}, ωo {wo:?}");
    }
}

fn assert_reciprocal(m: &Material, wi: DVec3, wo: DVec3) {
    let (a, b) = (m.eval(wi, wo), m.eval(wo, wi));
    for ch in 0..3 {
        assert!((a[ch] - b[ch]).abs() <= 1e-12 * a[ch].abs(), "{a:?} vs {b:?} for {m:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn finite_nonnegative_and_reciprocal_above_horizon(m in material(), wi in dir_up(), wo in dir_up()) {
        prop_assert!(m.validate("test").is_ok(), "drawn outside the documented range: {m:?}");
        assert_finite_nonneg(m.eval(wi, wo), &m, wi, wo);
        assert_reciprocal(&m, wi, wo);
    }

    #[test]
    fn finite_nonnegative_and_reciprocal_near_specular(m in material(), (wi, wo) in pair_near_specular()) {
        assert_finite_nonneg(m.eval(wi, wo), &m, wi, wo);
        assert_reciprocal(&m, wi, wo);
    }

    #[test]
    fn zero_below_horizon(m in material(), up in dir_up(), down in dir_down(), down2 in dir_down()) {
        prop_assert_eq!(m.eval(up, down), [0.0; 3]);
        prop_assert_eq!(m.eval(down, up), [0.0; 3]);
        prop_assert_eq!(m.eval(down, down2), [0.0; 3]);
    }

    #[test]
    fn zero_for_opposite_directions(m in material(), w in dir_up()) {
        prop_assert_eq!(m.eval(w, -w), [0.0; 3]);
        prop_assert_eq!(m.eval(-w, w), [0.0; 3]);
    }
}

#[test]
fn theta_90_exactly_is_the_horizon() {
    for name in Material::preset_names() {
        let m = Material::preset(name).unwrap();
        let grazing = spherical_to_vec(FRAC_PI_2, 0.0);
        let flat = DVec3::X;
        for other in [spherical_to_vec(0.3, 2.0), spherical_to_vec(FRAC_PI_2, PI), DVec3::Z] {
            assert_eq!(m.eval(grazing, other), [0.0; 3], "{name}");
            assert_eq!(m.eval(other, flat), [0.0; 3], "{name}");
        }
    }
}

#[test]
fn classic_grows_like_one_over_cos_near_grazing_but_stays_finite() {
    // In the specular plane the classic lobe is (1/π)·F·D·G/cos²: documented, not clamped.
    let ct = CookTorrance {
        kd: [0.0; 3],
        ks: [1.0; 3],
        roughness: 1e-3,
        ior: 1.5,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    };
    let mut last = 0.0;
    for t in [1e-2, 1e-4, 1e-6, 1e-9, 2e-12] {
        let theta = FRAC_PI_2 - t;
        let f = ct.eval(spherical_to_vec(theta, 0.0), spherical_to_vec(theta, PI))[0];
        assert!(f.is_finite() && f > last, "f = {f} at {t} rad from grazing");
        last = f;
    }
    assert!(last > 1e20, "the grazing peak is large: {last}");
}
