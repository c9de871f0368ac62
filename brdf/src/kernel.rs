//! The batch kernel behind `CookTorrance::eval_batch`: the same formulas as `CookTorrance::eval`
//! (lecture `fresnel`, `beckmann`, `geometry`), rearranged so a chunk of pairs evaluates in
//! SIMD lanes — no branches, a vectorizable `exp`, and AVX2 chosen at run time where the CPU
//! has it. Readable per-term code is `models`/`fresnel`/`microfacet`; tests pin this to it.

use glam::DVec3;
use std::f64::consts::{FRAC_1_PI, LOG2_E};

use crate::fresnel::f0_dielectric;
use crate::microfacet::HORIZON_COS;
use crate::models::{CookTorrance, Diffuse, FresnelKind, Normalization};

/// Pairs per chunk: transposed to structure-of-arrays on the stack, then computed lane-wise.
const CHUNK: usize = 64;

/// e^x for x ≤ 0, without a libm call so that loops over it vectorize: Cody–Waite reduction
/// x = k·ln2 + r (|r| ≤ ln2/2), e^r by its Taylor series to r¹² (truncation < 2e-16 relative),
/// 2^k from the exponent bits. Relative error a few ulp for x ∈ [−708, 0]; callers handle
/// x < −700 themselves (the result is not meaningful there).
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵²: adding it rounds to an integer
                                                // fdlibm's split of ln 2: LN2_HI has 32 trailing zero bits, so k·LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76); // ln 2 − LN2_HI
    let t = x * LOG2_E + MAGIC;
    let k = t - MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Σ rⁱ/i! for i = 0…12 by Estrin's scheme (short dependency chains).
    const C: [f64; 13] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
    ];
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = (C[0] + C[1] * r) + (C[2] + C[3] * r) * r2;
    let q1 = (C[4] + C[5] * r) + (C[6] + C[7] * r) * r2;
    let q2 = (C[8] + C[9] * r) + (C[10] + C[11] * r) * r2;
    let p = (q0 + q1 * r4) + (q2 + C[12] * r4) * r8;
    // The low bits of t's mantissa hold k; (k + 1023) << 52 are the bits of 2^k.
    let scale = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    p * scale
}

/// The material's constants, hoisted out of the loop.
struct Consts {
    kd: [f64; 3],
    ks: [f64; 3],
    inv_m2: f64,
    n2_minus_1: f64,
    f0: f64,
    no_interface: bool,
    lobe: f64,
}

#[inline(always)]
fn select(cond: bool, a: f64, b: f64) -> f64 {
    if cond {
        a
    } else {
        b
    }
}

/// One chunk, branch-free per lane, in short passes over structure-of-arrays (so that many
/// lanes are in flight at once). With s = ωi + ωo, L² = |s|²: c = ωo·h = L/2;
/// tan²θh = (s_x² + s_y²)/s_z²; cos²θh = s_z²/L²; D = exp(−tan²θh/m²)/(m² cos⁴θh);
/// G = min(1, k (n·ωo), k (n·ωi)) with k = 2(n·h)/c = 4 s_z/L².
#[inline(always)]
fn chunk<const SCHLICK: bool, const FW: bool>(
    k: &Consts,
    wi: &[DVec3],
    wo: &[DVec3],
    out: &mut [[f64; 3]],
) {
    let n = wi.len().min(wo.len()).min(out.len()).min(CHUNK);
    let z = [0.0f64; CHUNK];
    let (mut t2, mut sz2, mut l2, mut ci, mut co, mut sz) = (z, z, z, z, z, z);
    for j in 0..n {
        let (p, q) = (wi[j], wo[j]);
        let (sx, sy) = (p.x + q.x, p.y + q.y);
        sz[j] = p.z + q.z;
        t2[j] = sx * sx + sy * sy;
        sz2[j] = sz[j] * sz[j];
        l2[j] = t2[j] + sz2[j];
        ci[j] = p.z;
        co[j] = q.z;
    }
    // Fresnel at c = L/2 (clamped to 1 as `fresnel` does): F = f_num / f_den, or Schlick's.
    let (mut cf, mut f_num, mut f_den, mut f) = (z, z, z, z);
    let mut tir = [false; CHUNK];
    for j in 0..CHUNK {
        cf[j] = (0.5 * l2[j].sqrt()).min(1.0);
    }
    if SCHLICK {
        for j in 0..CHUNK {
            let y = 1.0 - cf[j];
            let y2 = y * y;
            f[j] = k.f0 + (1.0 - k.f0) * y2 * y2 * y;
            f_den[j] = 1.0;
        }
    } else {
        for j in 0..CHUNK {
            let c = cf[j];
            let g2 = k.n2_minus_1 + c * c;
            let gg = g2.max(0.0).sqrt();
            let (am, bp) = (gg - c, gg + c);
            let (u, v) = (c * bp - 1.0, c * am + 1.0);
            tir[j] = g2 < 0.0 || k.no_interface;
            f_num[j] =
                select(tir[j], select(k.no_interface, 0.0, 1.0), 0.5 * (am * am) * (v * v + u * u));
            f_den[j] = select(tir[j], 1.0, (bp * bp) * (v * v));
        }
    }
    // One division for the four reciprocals 1/s_z², 1/L², 1/f_den and 1/(cos_i cos_o); then
    // the Beckmann exponent and G.
    let (mut x, mut pre) = (z, z);
    for j in 0..CHUNK {
        let cc = ci[j] * co[j];
        let a = sz2[j] * l2[j];
        let b = f_den[j] * cc;
        let inv = 1.0 / (a * b);
        let inv_sz2 = inv * l2[j] * b;
        let inv_l2 = inv * sz2[j] * b;
        let inv_cc = inv * a * f_den[j];
        if !SCHLICK {
            f[j] = select(tir[j], f_num[j], f_num[j] * (inv * a * cc)); // exactly 1 or 0 there
        }
        x[j] = -(t2[j] * inv_sz2) * k.inv_m2;
        let sec2 = l2[j] * inv_sz2;
        let kk = 4.0 * sz[j] * inv_l2;
        let g = (kk * co[j]).min(kk * ci[j]).min(1.0);
        let valid = ci[j] > HORIZON_COS && co[j] > HORIZON_COS && x[j] > -700.0;
        // Everything of the specular lobe but exp(x): f·(1/(m² cos⁴θh))·G·lobe/(cos_i cos_o).
        pre[j] = select(valid, f[j] * k.inv_m2 * sec2 * sec2 * g * k.lobe * inv_cc, 0.0);
    }
    for j in 0..CHUNK {
        let valid = ci[j] > HORIZON_COS && co[j] > HORIZON_COS;
        let spec = pre[j] * exp_nonpositive(x[j].max(-700.0));
        let diff = select(valid, if FW { (1.0 - f[j]) * FRAC_1_PI } else { FRAC_1_PI }, 0.0);
        t2[j] = spec;
        sz2[j] = diff;
    }
    for j in 0..n {
        let (spec, diff) = (t2[j], sz2[j]);
        out[j] = [0, 1, 2].map(|ch| k.kd[ch] * diff + k.ks[ch] * spec);
    }
}

#[inline(always)]
fn all_chunks<const SCHLICK: bool, const FW: bool>(
    k: &Consts,
    wi: &[DVec3],
    wo: &[DVec3],
    out: &mut [[f64; 3]],
) {
    let n = wi.len().min(wo.len()).min(out.len());
    let mut start = 0;
    while start < n {
        let end = (start + CHUNK).min(n);
        chunk::<SCHLICK, FW>(k, &wi[start..end], &wo[start..end], &mut out[start..end]);
        start = end;
    }
}

#[inline(always)]
fn dispatch(k: &Consts, schlick: bool, fw: bool, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    match (schlick, fw) {
        (false, false) => all_chunks::<false, false>(k, wi, wo, out),
        (false, true) => all_chunks::<false, true>(k, wi, wo, out),
        (true, false) => all_chunks::<true, false>(k, wi, wo, out),
        (true, true) => all_chunks::<true, true>(k, wi, wo, out),
    }
}

/// The kernel compiled for AVX2 (4 f64 lanes).
///
/// # Safety
/// The CPU must support AVX2 (checked by the caller with `is_x86_feature_detected!`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dispatch_avx2(
    k: &Consts,
    schlick: bool,
    fw: bool,
    wi: &[DVec3],
    wo: &[DVec3],
    out: &mut [[f64; 3]],
) {
    dispatch(k, schlick, fw, wi, wo, out)
}

/// `out[j] = ct.eval(wi[j], wo[j])` for the shortest of the three lengths.
pub(crate) fn cook_torrance_batch(
    ct: &CookTorrance,
    wi: &[DVec3],
    wo: &[DVec3],
    out: &mut [[f64; 3]],
) {
    let m2 = ct.roughness * ct.roughness;
    let k = Consts {
        kd: ct.kd,
        ks: ct.ks,
        inv_m2: 1.0 / m2,
        n2_minus_1: ct.ior * ct.ior - 1.0,
        f0: f0_dielectric(ct.ior),
        no_interface: ct.ior == 1.0 && ct.fresnel == FresnelKind::Exact,
        lobe: match ct.normalization {
            Normalization::Classic => FRAC_1_PI,
            Normalization::Walter => 0.25 * FRAC_1_PI,
        },
    };
    let schlick = ct.fresnel == FresnelKind::Schlick;
    let fw = ct.diffuse == Diffuse::FresnelWeighted;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present (checked on the line above).
        unsafe { dispatch_avx2(&k, schlick, fw, wi, wo, out) };
        return;
    }
    dispatch(&k, schlick, fw, wi, wo, out)
}

#[cfg(test)]
mod tests {
    use super::exp_nonpositive;

    #[test]
    fn exp_matches_std_to_a_few_ulp() {
        let mut worst: f64 = 0.0;
        for i in 0..=700_000 {
            let x = -(i as f64) * 1e-3 - (i % 7) as f64 * 1.3e-4;
            let (got, want) = (exp_nonpositive(x), x.exp());
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
    }
}
