//! The specular lobe of a dielectric Cook–Torrance with its derivatives in the roughness m and
//! the index n — what a fit's Jacobian needs (one pass instead of four finite-difference
//! batches). The same rearranged quantities as the batch kernel; the value is pinned to
//! `CookTorrance::eval`, the derivatives to central differences of it (tests below).

use glam::DVec3;
use std::f64::consts::FRAC_1_PI;

use crate::microfacet::HORIZON_COS;
use crate::models::{CookTorrance, FresnelKind, Normalization};

/// ∂F/∂n of the dielectric Fresnel term at cosine `c` (clamped to [0, 1]) and
/// index `n` ≥ 1 (dimensionless, per unit of n); [`crate::fresnel::fresnel`] is F.
///
/// With g = √(n² + c² − 1), A = (g − c)/(g + c), w = u/v (u = c(g + c) − 1, v = c(g − c) + 1),
/// F = ½ A² (1 + w²), so ∂F/∂g = A·A′·(1 + w²) + A²·w·w′ with A′ = 2c/(g + c)² and
/// w′ = (u′v − uv′)/v² = 2c(1 − c²)/v² (u′ = v′ = c); and ∂g/∂n = n/g.
/// For n < 1 under total internal reflection F = 1 and the derivative is 0.
#[inline]
pub fn fresnel_dn(c: f64, n: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    let g2 = n * n + c * c - 1.0;
    if g2 <= 0.0 {
        return 0.0;
    }
    let g = g2.sqrt();
    let (a, b) = (g - c, g + c);
    let (u, v) = (c * b - 1.0, c * a + 1.0);
    let big_a = a / b;
    let da = 2.0 * c / (b * b);
    let w = u / v;
    let dw = 2.0 * c * (1.0 - c * c) / (v * v);
    (big_a * da * (1.0 + w * w) + big_a * big_a * w * dw) * n / g
}

/// Per pair `[S, ∂S/∂m, ∂S/∂n]` of the specular lobe S = F·D·G·lobe/((n·ωi)(n·ωo)) of `ct`
/// with Ks = 1 (kd and ks of `ct` are ignored; exact dielectric Fresnel, classic or Walter
/// normalization), 1/sr and 1/sr per unit of m and of n:
///
/// - ∂S/∂m = S·(2/m)·(tan²θh/m² − 1), from D = exp(−tan²θh/m²)/(m² cos⁴θh);
/// - ∂S/∂n = (∂F/∂n)·D·G·lobe/((n·ωi)(n·ωo)) ([`fresnel_dn`]).
///
/// Zero at or below the horizon. Schlick's Fresnel is not supported (the fit does not use it):
/// its ∂S/∂n is returned as 0.
pub fn cook_torrance_lobe_jet(ct: &CookTorrance, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    let m = ct.roughness;
    let inv_m2 = 1.0 / (m * m);
    let lobe = match ct.normalization {
        Normalization::Classic => FRAC_1_PI,
        Normalization::Walter => 0.25 * FRAC_1_PI,
    };
    let exact = ct.fresnel == FresnelKind::Exact;
    for ((o, p), q) in out.iter_mut().zip(wi).zip(wo) {
        let (ci, co) = (p.z, q.z);
        if !(ci > HORIZON_COS && co > HORIZON_COS) {
            *o = [0.0; 3];
            continue;
        }
        let (sx, sy, sz) = (p.x + q.x, p.y + q.y, p.z + q.z);
        let t2_num = sx * sx + sy * sy;
        let sz2 = sz * sz;
        let l2 = t2_num + sz2;
        let tan2 = t2_num / sz2;
        let x = -tan2 * inv_m2;
        if x < -700.0 {
            *o = [0.0; 3];
            continue;
        }
        let sec2 = l2 / sz2;
        let d = inv_m2 * sec2 * sec2 * super::exp_nonpositive::<false>(x);
        let k = 4.0 * sz / l2;
        let g = (k * co).min(k * ci).min(1.0);
        let rest = d * g * lobe / (ci * co);
        let c = (0.5 * l2.sqrt()).min(1.0);
        let f = ct.fresnel_at(c);
        let s = f * rest;
        let ds_dn = if exact { fresnel_dn(c, ct.ior) * rest } else { 0.0 };
        *o = [s, s * 2.0 / m * (tan2 * inv_m2 - 1.0), ds_dn];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coords::spherical_to_vec;
    use crate::fresnel::fresnel;
    use crate::models::{Brdf, Diffuse};

    fn lobe(m: f64, n: f64, normalization: Normalization) -> CookTorrance {
        CookTorrance {
            kd: [0.0; 3],
            ks: [1.0; 3],
            roughness: m,
            ior: n,
            normalization,
            diffuse: Diffuse::Lambert,
            fresnel: FresnelKind::Exact,
        }
    }

    fn pairs() -> (Vec<DVec3>, Vec<DVec3>) {
        let mut wi = Vec::new();
        let mut wo = Vec::new();
        for a in 0..9 {
            for b in 0..9 {
                let t = |k: i32| (k as f64 * 10.0 + 2.0).to_radians();
                wi.push(spherical_to_vec(t(a), 0.3));
                wo.push(spherical_to_vec(t(b), 0.3 + 0.4 * b as f64 + 2.5));
            }
        }
        (wi, wo)
    }

    #[test]
    fn fresnel_dn_matches_central_differences() {
        for n in [1.01, 1.3, 1.5, 2.2, 3.0] {
            for k in 0..=20 {
                let c = k as f64 / 20.0;
                let h = 1e-6 * n;
                let fd = (fresnel(c, n + h) - fresnel(c, n - h)) / (2.0 * h);
                let got = fresnel_dn(c, n);
                assert!((got - fd).abs() <= 1e-7 * fd.abs().max(1e-3), "c {c} n {n}: {got} {fd}");
            }
        }
    }

    /// The value is `eval`'s; the derivatives are central differences of `eval` in m and n.
    #[test]
    fn jet_matches_eval_and_its_differences() {
        let (wi, wo) = pairs();
        for normalization in [Normalization::Classic, Normalization::Walter] {
            for (m, n) in [(0.05, 1.4), (0.2, 1.5), (0.6, 2.5)] {
                let ct = lobe(m, n, normalization);
                let mut jet = vec![[0.0; 3]; wi.len()];
                cook_torrance_lobe_jet(&ct, &wi, &wo, &mut jet);
                for (j, (&a, &b)) in jet.iter().zip(wi.iter().zip(&wo)) {
                    let s = ct.eval(a, b)[0];
                    assert!((j[0] - s).abs() <= 1e-12 * s.abs().max(1e-300), "{} {s}", j[0]);
                    let at = |m: f64, n: f64| lobe(m, n, normalization).eval(a, b)[0];
                    let (hm, hn) = (1e-6 * m, 1e-6 * n);
                    let dm = (at(m + hm, n) - at(m - hm, n)) / (2.0 * hm);
                    let dn = (at(m, n + hn) - at(m, n - hn)) / (2.0 * hn);
                    let scale = s.abs() / m + dm.abs();
                    assert!((j[1] - dm).abs() <= 1e-6 * scale.max(1e-300), "{} {dm}", j[1]);
                    let scale = s.abs() + dn.abs();
                    assert!((j[2] - dn).abs() <= 1e-6 * scale.max(1e-300), "{} {dn}", j[2]);
                }
            }
        }
    }
}
