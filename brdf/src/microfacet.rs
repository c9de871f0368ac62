//! Microfacet terms of Cook–Torrance: the Beckmann distribution `beckmann` (raw, as in the
//! lecture with its exponent corrected, and `beckmann_normalized`), the V-cavity `geometry`
//! term, and `HalfVector`, the per-pair geometry every microfacet model shares. No model lives
//! here (see `models`).

use glam::DVec3;

/// Cosine below which a direction counts as lying on (or under) the horizon.
///
/// Every model returns f = 0 when n·ωi ≤ `HORIZON_COS` or n·ωo ≤ `HORIZON_COS`. So θ = 90°
/// (whose f64 cosine is 6.1e-17, not 0) is the horizon, and the classic Cook–Torrance value,
/// which grows like 1/cos near grazing, stays finite (below ~1e30 for m ≥ 1e-3).
pub const HORIZON_COS: f64 = 1e-12;

/// Beckmann microfacet distribution, raw form as in the lecture (exponent sign corrected):
///
/// D(n·h) = exp(((n·h)² − 1) / ((n·h)² m²)) / (m² (n·h)⁴) = exp(−tan²α / m²) / (m² cos⁴α)
///
/// - `cos_h`: n·h, cosine of the angle α between the half vector and the normal
///   (dimensionless); n·h ≤ 0 gives 0.
/// - `m`: RMS slope of the microfacets (dimensionless; documented range [1e-3, 1]).
///
/// Units: 1/sr·π — this raw form integrates to ∫ D (n·h) dω_h = π over the hemisphere; divide
/// by π ([`beckmann_normalized`]) for a distribution of facet normals. D(1) = 1/m². The lecture
/// prints the exponent as (−1 − (n·h)²)/…, which makes D vanish (1e-85 at m = 0.1).
#[inline]
pub fn beckmann(cos_h: f64, m: f64) -> f64 {
    if cos_h.is_nan() || cos_h <= 0.0 {
        return 0.0;
    }
    let c2 = cos_h * cos_h;
    let m2 = m * m;
    let exponent = (c2 - 1.0) / (c2 * m2);
    // Below e^-700 the value underflows anyway; stopping here also keeps 0/0 away when c2 is
    // so small that c2² underflows.
    if exponent.is_nan() || exponent <= -700.0 {
        return 0.0;
    }
    exponent.exp() / (m2 * c2 * c2)
}

/// Normalized Beckmann distribution (Walter et al. 2007, pbrt, Mitsuba):
///
/// D_n(n·h) = D(n·h)/π = exp(−tan²α / m²) / (π m² cos⁴α)
///
/// Units: 1/sr; ∫ D_n (n·h) dω_h = 1 over the hemisphere. Arguments as [`beckmann`].
#[inline]
pub fn beckmann_normalized(cos_h: f64, m: f64) -> f64 {
    beckmann(cos_h, m) * std::f64::consts::FRAC_1_PI
}

/// V-cavity shadowing/masking term of Cook & Torrance:
///
/// G = min(1, 2(n·h)(n·ωo)/(ωo·h), 2(n·h)(n·ωi)/(ωo·h))
///
/// - `cos_h` = n·h, `cos_i` = n·ωi, `cos_o` = n·ωo, `c` = ωo·h (= ωi·h) — all dimensionless
///   cosines. The lecture's denominator "ω·h" is ωo·h, which equals ωi·h.
///
/// Returns G in [0, 1] (dimensionless): 0 when c ≤ 0 or when a cosine is negative. A NaN
/// input gives NaN (never hidden: in Rust `1.0_f64.min(NAN)` is 1.0, so the minimum is taken
/// with explicit comparisons).
#[inline]
pub fn geometry(cos_h: f64, cos_i: f64, cos_o: f64, c: f64) -> f64 {
    if cos_h.is_nan() || cos_i.is_nan() || cos_o.is_nan() || c.is_nan() {
        return f64::NAN;
    }
    if c <= 0.0 {
        return 0.0;
    }
    let k = 2.0 * cos_h / c;
    let g = min_nan(min_nan(1.0, k * cos_o), k * cos_i);
    if g > 0.0 {
        g
    } else {
        0.0
    }
}

/// Minimum that propagates NaN (unlike `f64::min`).
#[inline]
fn min_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if a < b {
        a
    } else {
        b
    }
}

/// The geometry of one direction pair that every microfacet term needs, computed symmetrically
/// in ωi and ωo so that every model is reciprocal to the last bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfVector {
    /// n·ωi.
    pub cos_i: f64,
    /// n·ωo.
    pub cos_o: f64,
    /// n·h, h = normalize(ωi + ωo).
    pub cos_h: f64,
    /// c = ωo·h = ωi·h = |ωi + ωo| / 2 for unit vectors.
    pub c: f64,
}

impl HalfVector {
    /// The pair's geometry, or `None` when either direction is at or below the horizon
    /// (cosine ≤ [`HORIZON_COS`]); then every model's f is 0. `wi`, `wo` must be unit vectors
    /// in the sample frame (z = normal). ωi = −ωo never gets here: one of them is below.
    #[inline]
    pub fn new(wi: DVec3, wo: DVec3) -> Option<Self> {
        let cos_i = wi.z;
        let cos_o = wo.z;
        if !(cos_i > HORIZON_COS && cos_o > HORIZON_COS) {
            return None;
        }
        let s = wi + wo;
        let len = s.length();
        // len ≥ s.z = cos_i + cos_o > 0 here.
        Some(Self { cos_i, cos_o, cos_h: s.z / len, c: 0.5 * len })
    }
}
