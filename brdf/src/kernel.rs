//! The batch kernel behind `CookTorrance::eval_batch`: the same formulas as `CookTorrance::eval`
//! (lecture `fresnel`, `beckmann`, `geometry`), rearranged so a chunk of pairs evaluates in
//! SIMD lanes — no branches, a vectorizable `exp`, and AVX2 chosen at run time where the CPU
//! has it (with FMA where present), and a split over threads for large batches. Readable
//! per-term code is `models`/`fresnel`/`microfacet`; tests pin this to it.

use glam::DVec3;
use std::f64::consts::{FRAC_1_PI, LOG2_E};

use crate::fresnel::f0_dielectric;
use crate::microfacet::HORIZON_COS;
use crate::models::{CookTorrance, Diffuse, FresnelKind, Normalization};

mod jet;
pub use jet::{cook_torrance_lobe_jet, fresnel_dn};

/// Pairs per chunk: transposed to structure-of-arrays on the stack, then computed lane-wise.
/// 32 measured fastest on Zen 1 (1M pairs: 8 → 19.3 ms, 16 → 18.0, 32 → 16.7, 64 → 21.2,
/// 128 → 21.0; `benches/eval.rs`).
const CHUNK: usize = 32;

/// a·b + c: one fused (singly rounded) multiply-add when the kernel is compiled for FMA, else
/// a multiply and an add (`mul_add` without hardware FMA would be a slow libm call).
#[inline(always)]
fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// e^x for x ≤ 0, without a libm call so that loops over it vectorize: Cody–Waite reduction
/// x = k·ln2 + r (|r| ≤ ln2/2), e^r by its Taylor series to r¹² (truncation < 2e-16 relative),
/// 2^k from the exponent bits. Relative error a few ulp for x ∈ [−708, 0]; callers handle
/// x < −700 themselves (the result is not meaningful there). `FMA` fuses the multiply-adds.
#[inline(always)]
pub(crate) fn exp_nonpositive<const FMA: bool>(x: f64) -> f64 {
    // 1.5·2⁵²: adding it rounds to an integer.
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    // fdlibm's split of ln 2: LN2_HI has 32 trailing zero bits, so k·LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76); // ln 2 − LN2_HI
    let t = madd::<FMA>(x, LOG2_E, MAGIC);
    let k = t - MAGIC;
    let r = madd::<FMA>(-k, LN2_LO, madd::<FMA>(-k, LN2_HI, x));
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
    let m = madd::<FMA>;
    let q0 = m(m(C[3], r, C[2]), r2, m(C[1], r, C[0]));
    let q1 = m(m(C[7], r, C[6]), r2, m(C[5], r, C[4]));
    let q2 = m(m(C[11], r, C[10]), r2, m(C[9], r, C[8]));
    let p = m(m(C[12], r4, q2), r8, m(q1, r4, q0));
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
fn chunk<const SCHLICK: bool, const FW: bool, const FMA: bool>(
    k: &Consts,
    wi: &[DVec3; CHUNK],
    wo: &[DVec3; CHUNK],
    out: &mut [[f64; 3]; CHUNK],
) {
    let z = [0.0f64; CHUNK];
    let (mut t2, mut sz2, mut l2, mut ci, mut co, mut sz) = (z, z, z, z, z, z);
    // Whole chunks only (the caller pads the last): every pass has a fixed trip count, so the
    // interleaved loads and stores of the xyz and RGB triples vectorize too.
    for j in 0..CHUNK {
        let (p, q) = (wi[j], wo[j]);
        let (sx, sy) = (p.x + q.x, p.y + q.y);
        sz[j] = p.z + q.z;
        t2[j] = madd::<FMA>(sx, sx, sy * sy);
        sz2[j] = sz[j] * sz[j];
        l2[j] = t2[j] + sz2[j];
        ci[j] = p.z;
        co[j] = q.z;
    }
    // Fresnel at c = L/2 (clamped to 1 as `fresnel` does): F = f_num / f_den, or Schlick's.
    let (mut f_num, mut f_den, mut f) = (z, z, z);
    let mut tir = [false; CHUNK];
    if SCHLICK {
        for j in 0..CHUNK {
            let y = 1.0 - (0.5 * l2[j].sqrt()).min(1.0);
            let y2 = y * y;
            f[j] = madd::<FMA>(1.0 - k.f0, y2 * y2 * y, k.f0);
            f_den[j] = 1.0;
        }
    } else {
        // `fresnel`'s ½ (g − c)²/(g + c)² · (1 + u²/v²), u = c(g + c) − 1, v = c(g − c) + 1,
        // needs only c² = L²/4 and the product gc = √(g² c²) — one square root, not two:
        // (g + c)² = g² + c² + 2gc, g − c = (n² − 1)/(g + c) (as g² − c² = n² − 1; also
        // free of the cancellation of g − c for n → 1), u = gc + (c² − 1), v = gc − (c² − 1).
        // So F = ½ (n² − 1)² (u² + v²) / ((g + c)⁴ v²).
        let nn = 0.5 * k.n2_minus_1 * k.n2_minus_1;
        for j in 0..CHUNK {
            let c2 = (0.25 * l2[j]).min(1.0);
            let g2 = k.n2_minus_1 + c2;
            let gc = (g2.max(0.0) * c2).sqrt();
            let bp2 = g2 + c2 + 2.0 * gc;
            let (u, v) = (gc + (c2 - 1.0), gc - (c2 - 1.0));
            tir[j] = g2 < 0.0 || k.no_interface;
            f_num[j] =
                select(tir[j], select(k.no_interface, 0.0, 1.0), nn * madd::<FMA>(v, v, u * u));
            f_den[j] = select(tir[j], 1.0, (bp2 * bp2) * (v * v));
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
        let spec = pre[j] * exp_nonpositive::<FMA>(x[j].max(-700.0));
        let diff = select(valid, if FW { (1.0 - f[j]) * FRAC_1_PI } else { FRAC_1_PI }, 0.0);
        t2[j] = spec;
        sz2[j] = diff;
    }
    for j in 0..CHUNK {
        let (spec, diff) = (t2[j], sz2[j]);
        out[j] = [0, 1, 2].map(|ch| madd::<FMA>(k.kd[ch], diff, k.ks[ch] * spec));
    }
}

#[inline(always)]
fn all_chunks<const SCHLICK: bool, const FW: bool, const FMA: bool>(
    k: &Consts,
    wi: &[DVec3],
    wo: &[DVec3],
    out: &mut [[f64; 3]],
) {
    let n = wi.len().min(wo.len()).min(out.len());
    let (wi, wo, out) = (&wi[..n], &wo[..n], &mut out[..n]);
    let mut o = out.chunks_exact_mut(CHUNK);
    let mut a = wi.chunks_exact(CHUNK);
    let mut b = wo.chunks_exact(CHUNK);
    for ((o, a), b) in (&mut o).zip(&mut a).zip(&mut b) {
        if let (Ok(o), Ok(a), Ok(b)) = (o.try_into(), a.try_into(), b.try_into()) {
            chunk::<SCHLICK, FW, FMA>(k, a, b, o);
        }
    }
    // The tail, padded with normal-incidence pairs (computed, then dropped).
    let (o, a, b) = (o.into_remainder(), a.remainder(), b.remainder());
    if !o.is_empty() {
        let (mut pa, mut pb) = ([DVec3::Z; CHUNK], [DVec3::Z; CHUNK]);
        pa[..a.len()].copy_from_slice(a);
        pb[..b.len()].copy_from_slice(b);
        let mut po = [[0.0; 3]; CHUNK];
        chunk::<SCHLICK, FW, FMA>(k, &pa, &pb, &mut po);
        o.copy_from_slice(&po[..o.len()]);
    }
}

#[inline(always)]
fn dispatch<const FMA: bool>(p: &Prepared, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    let k = &p.k;
    match (p.schlick, p.fw) {
        (false, false) => all_chunks::<false, false, FMA>(k, wi, wo, out),
        (false, true) => all_chunks::<false, true, FMA>(k, wi, wo, out),
        (true, false) => all_chunks::<true, false, FMA>(k, wi, wo, out),
        (true, true) => all_chunks::<true, true, FMA>(k, wi, wo, out),
    }
}

/// The kernel compiled for AVX2 (4 f64 lanes), multiplies and adds apart.
///
/// # Safety
/// The CPU must support AVX2 (checked by the caller with `is_x86_feature_detected!`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dispatch_avx2(p: &Prepared, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    dispatch::<false>(p, wi, wo, out)
}

/// The kernel compiled for AVX2 and FMA (`madd` is one `vfmadd` instruction).
///
/// # Safety
/// The CPU must support AVX2 and FMA (checked by the caller with `is_x86_feature_detected!`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dispatch_avx2_fma(p: &Prepared, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    dispatch::<true>(p, wi, wo, out)
}

/// A material's constants and variant, ready to run on any slice of pairs (from any thread).
struct Prepared {
    k: Consts,
    schlick: bool,
    fw: bool,
}

impl Prepared {
    fn new(ct: &CookTorrance) -> Self {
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
        Prepared { k, schlick, fw }
    }

    /// The best kernel this CPU runs. The choice depends on the CPU only (the detection is
    /// cached by std), so every thread of one process computes the same bits.
    fn run(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("fma") {
                // SAFETY: AVX2 and FMA are present (checked on the line above).
                unsafe { dispatch_avx2_fma(self, wi, wo, out) };
                return;
            }
            if has!("avx2") {
                // SAFETY: AVX2 is present (checked on the line above).
                unsafe { dispatch_avx2(self, wi, wo, out) };
                return;
            }
        }
        dispatch::<false>(self, wi, wo, out)
    }
}

/// `out[j] = ct.eval(wi[j], wo[j])` for the shortest of the three lengths, on this thread.
pub(crate) fn cook_torrance_batch(
    ct: &CookTorrance,
    wi: &[DVec3],
    wo: &[DVec3],
    out: &mut [[f64; 3]],
) {
    Prepared::new(ct).run(wi, wo, out)
}

/// As [`cook_torrance_batch`], split into `threads` contiguous slices (whole chunks each) run
/// on scoped threads when there are at least `min_pairs` pairs; this thread takes the first
/// slice. Every lane's arithmetic is independent of its neighbours, so the bits are those of
/// the one-thread path whatever the split.
pub(crate) fn cook_torrance_batch_threads(
    ct: &CookTorrance,
    wi: &[DVec3],
    wo: &[DVec3],
    out: &mut [[f64; 3]],
    threads: usize,
    min_pairs: usize,
) {
    let n = wi.len().min(wo.len()).min(out.len());
    let p = Prepared::new(ct);
    if threads < 2 || n < min_pairs.max(2 * CHUNK) {
        return p.run(wi, wo, out);
    }
    let per = n.div_ceil(threads).next_multiple_of(CHUNK);
    let (wi, wo, out) = (&wi[..n], &wo[..n], &mut out[..n]);
    let mut parts = out.chunks_mut(per).zip(wi.chunks(per).zip(wo.chunks(per)));
    std::thread::scope(|s| {
        let p = &p;
        let first = parts.next();
        for (o, (a, b)) in parts {
            s.spawn(move || p.run(a, b, o));
        }
        if let Some((o, (a, b))) = first {
            p.run(a, b, o);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::exp_nonpositive;

    /// Both builds of the custom exp (separate multiply-adds, and fused ones — `mul_add` is
    /// exact-rounded in software where the test binary has no FMA) against std's libm exp.
    #[test]
    fn exp_matches_std_to_a_few_ulp() {
        for fused in [false, true] {
            let e = if fused { exp_nonpositive::<true> } else { exp_nonpositive::<false> };
            let mut worst: f64 = 0.0;
            for i in 0..=700_000 {
                let x = -(i as f64) * 1e-3 - (i % 7) as f64 * 1.3e-4;
                let (got, want) = (e(x), x.exp());
                worst = worst.max((got - want).abs() / want);
            }
            assert!(worst < 1e-15, "fma {fused}: worst relative error {worst:e}");
            assert_eq!(e(0.0), 1.0);
        }
    }
}
