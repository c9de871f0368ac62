//! `eval_batch` (the SIMD kernel for Cook–Torrance) equals `eval` (the per-term code that reads
//! like the lecture) for every variant and over the documented parameter range.

use glam::DVec3;
use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::*;
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, TAU};

pub(crate) fn dir() -> impl Strategy<Value = DVec3> {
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
                // Near total internal reflection (n < 1, exact Fresnel) F and 1 − F (the
                // Fresnel-weighted diffuse) vary like g = √(n² + c² − 1) → 0, so the rounding
                // of c² and n² (c = ωo·h, computed differently by the two paths) moves them by
                // up to ~ε(c² + n²)/g² relative — the problem's conditioning, not either code's
                // error. Measured for 1 − F: 0.50 × that for g² from 1e-13 to 5e-5 at n = 2/3;
                // seen failing at g² = 4.6e-5 (diffuse, n = 2/3) and 4.6e-6 (specular,
                // n = 0.017). Bound 4×.
                let tir_term = if m.fresnel == FresnelKind::Exact {
                    let h = (wi[j] + wo[j]).normalize_or_zero();
                    let c = wo[j].dot(h).clamp(-1.0, 1.0);
                    let g2 = m.ior * m.ior + c * c - 1.0;
                    if g2 > 0.0 { 4.0 * f64::EPSILON * (c * c + m.ior * m.ior) / g2 } else { 0.0 }
                } else {
                    0.0
                };
                let tol = (1e-12 + 4.0 * f64::EPSILON / (m.roughness * m.roughness) + n_term + tir_term) * w.abs();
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

/// splitmix64 → uniform in [0, 1): the parallel tests' pairs, reproducible.
pub(crate) fn uniform(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// `n` pairs, θ in [0°, 100°] (a tenth below the horizon, so the zero lanes are covered).
pub(crate) fn pairs(n: usize, seed: u64) -> (Vec<DVec3>, Vec<DVec3>) {
    let mut s = seed;
    let mut dir = || {
        let t = uniform(&mut s) * 100f64.to_radians();
        spherical_to_vec(t, uniform(&mut s) * TAU)
    };
    (0..n).map(|_| (dir(), dir())).unzip()
}

fn bits(v: &[[f64; 3]]) -> Vec<[u64; 3]> {
    v.iter().map(|x| x.map(f64::to_bits)).collect()
}

/// The split over threads changes no bit: `eval_batch_threads` (2, 3 and 7 threads, so slices
/// of unequal length and empty ones) and `eval_batch_parallel` equal the one-thread
/// `eval_batch` at the chunk edges (63/64/65), around the parallel threshold and at 1M, for
/// every kernel variant; the entries past the shortest slice are left untouched.
#[test]
fn parallel_batch_is_bit_identical_to_serial() {
    let t = CookTorrance::PARALLEL_MIN_PAIRS;
    let red = match Material::preset("red-plastic").unwrap() {
        Material::CookTorrance(m) => m,
        other => panic!("red-plastic is {other:?}"),
    };
    let variants = [
        red.clone(),
        CookTorrance {
            fresnel: FresnelKind::Schlick,
            diffuse: Diffuse::FresnelWeighted,
            normalization: Normalization::Walter,
            ior: 0.7,
            ..red.clone()
        },
        CookTorrance { diffuse: Diffuse::FresnelWeighted, roughness: 1e-3, ..red.clone() },
        CookTorrance { fresnel: FresnelKind::Schlick, roughness: 1.0, ..red.clone() },
    ];
    let (wi_all, wo_all) = pairs(1_000_000, 7);
    for (v, m) in variants.iter().enumerate() {
        let sizes: &[usize] = if v == 0 {
            &[0, 1, 63, 64, 65, t - 1, t, t + 1, 3 * t + 65, 1_000_000]
        } else {
            &[0, 1, 65, t - 1, t + 1, 2 * t + 63]
        };
        for &n in sizes {
            // wo one longer than wi: the batch is the shortest length.
            let (wi, wo) = (&wi_all[..n], &wo_all[..(n + 1).min(wo_all.len())]);
            let mut serial = vec![[f64::NAN; 3]; n + 1];
            m.eval_batch(wi, wo, &mut serial);
            assert!(serial[n][0].is_nan(), "n = {n}: wrote past the batch");
            for threads in [2, 3, 7] {
                let mut par = vec![[f64::NAN; 3]; n + 1];
                m.eval_batch_threads(wi, wo, &mut par, threads);
                assert!(
                    bits(&par) == bits(&serial),
                    "variant {v}, n = {n}, {threads} threads differ from serial"
                );
            }
            let mut par = vec![[f64::NAN; 3]; n + 1];
            m.eval_batch_parallel(wi, wo, &mut par);
            assert!(bits(&par) == bits(&serial), "variant {v}, n = {n}: eval_batch_parallel");
        }
    }
    // And the values are right, not just the same: a sample of the 1M against `eval`.
    let mut out = vec![[0.0; 3]; 1_000_000];
    red.eval_batch_parallel(&wi_all, &wo_all, &mut out);
    for j in (0..out.len()).step_by(997) {
        let want = red.eval(wi_all[j], wo_all[j]);
        for ch in 0..3 {
            assert!((out[j][ch] - want[ch]).abs() <= 1e-12 * want[ch].abs(), "pair {j} ch {ch}");
        }
    }
}
