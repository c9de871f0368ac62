//! `eval_batch` (the SIMD kernel for Cook–Torrance) equals `eval` (the per-term code that reads
//! like the lecture) for every variant and over the documented parameter range.

use glam::DVec3;
use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::*;
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, TAU};

fn dir() -> impl Strategy<Value = DVec3> {
    prop_oneof![
        8 => (0.0..=FRAC_PI_2, 0.0..TAU).prop_map(|(t, p)| spherical_to_vec(t, p)),
        1 => (FRAC_PI_2..=3.2f64, 0.0..TAU).prop_map(|(t, p)| spherical_to_vec(t, p)),
        1 => Just(spherical_to_vec(0.0, 0.0)),
    ]
}

fn ct() -> impl Strategy<Value = CookTorrance> {
    (
        [0.0..=1.0f64, 0.0..=1.0, 0.0..=1.0],
        [0.0..=100.0f64, 0.0..=100.0, 0.0..=100.0],
        prop_oneof![Just(1e-3), Just(1.0), (-3.0..=0.0f64).prop_map(|e| 10f64.powf(e))],
        prop_oneof![
            Just(1.0),
            Just(1.0 / 1.5),
            Just(10.0),
            (-4.0..=1.0f64).prop_map(|e| 10f64.powf(e))
        ],
        any::<(bool, bool, bool)>(),
    )
        .prop_map(|(kd, ks, roughness, ior, (walter, fw, schlick))| CookTorrance {
            kd,
            ks,
            roughness,
            ior,
            normalization: if walter { Normalization::Walter } else { Normalization::Classic },
            diffuse: if fw { Diffuse::FresnelWeighted } else { Diffuse::Lambert },
            fresnel: if schlick { FresnelKind::Schlick } else { FresnelKind::Exact },
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn batch_equals_scalar(m in ct(), pairs in prop::collection::vec((dir(), dir()), 1..150)) {
        let (wi, wo): (Vec<DVec3>, Vec<DVec3>) = pairs.into_iter().unzip();
        let mut out = vec![[f64::NAN; 3]; wi.len()];
        m.eval_batch(&wi, &wo, &mut out);
        for j in 0..wi.len() {
            let want = m.eval(wi[j], wo[j]);
            for ch in 0..3 {
                let (g, w) = (out[j][ch], want[ch]);
                // The scalar Beckmann exponent (cos² − 1)/(cos² m²) carries an absolute
                // rounding error of ~ε/m² (cos² − 1 cancels); the kernel's −tan²θh/m² does
                // not. So they agree to 1e-12 relative plus 4ε/m² (4e-10 at m = 1e-3). The
                // Fresnel factors (g ± c) with g = √(n² + c² − 1) → n at normal incidence lose
                // ~ε/n to cancellation for tiny n (seen: 1.6e-12 at n = 2e-4), hence 8ε/n.
                let n_term = 8.0 * f64::EPSILON / m.ior.min(1.0);
                let tol = (1e-12 + 4.0 * f64::EPSILON / (m.roughness * m.roughness) + n_term) * w.abs();
                prop_assert!((g - w).abs() <= tol || (g == 0.0 && w == 0.0),
                    "pair {j} ch {ch}: batch {g:e} vs eval {w:e} for {m:?} at {:?} {:?}", wi[j], wo[j]);
            }
        }
    }
}

#[test]
fn material_batch_dispatches_for_every_model() {
    let pairs: Vec<(DVec3, DVec3)> = (0..500)
        .map(|j| {
            let t = j as f64 * 0.0031;
            (spherical_to_vec(t, j as f64 * 0.7), spherical_to_vec(1.5 - t, j as f64 * 1.9))
        })
        .collect();
    let (wi, wo): (Vec<_>, Vec<_>) = pairs.into_iter().unzip();
    for name in Material::preset_names() {
        let m = Material::preset(name).unwrap();
        let mut out = vec![[0.0; 3]; wi.len()];
        m.eval_batch(&wi, &wo, &mut out);
        for j in 0..wi.len() {
            let want = m.eval(wi[j], wo[j]);
            for ch in 0..3 {
                assert!((out[j][ch] - want[ch]).abs() <= 1e-12 * want[ch].abs(), "{name} pair {j}");
            }
        }
    }
}
