//! The batch kernel behind the anisotropic models' `eval_batch`: the formulas of `aniso`
//! (`beckmann_aniso`, the V-cavity `geometry`, the Fresnel terms) rearranged as the isotropic
//! kernel (`crate::kernel`) does — chunks in structure-of-arrays, the Beckmann exponent
//! −((s·t)²/m_x² + (s·b)²/m_y²)/s_z² from s = ωi + ωo without the cancellation of 1 − cos²,
//! and the branch-free `exp` — with the Fresnel terms per lane. Tests pin it to `eval`.

use glam::DVec3;
use std::f64::consts::FRAC_1_PI;

use super::{AnisoConductor, AnisoCookTorrance, Tangent};
use crate::kernel::exp_nonpositive;
use crate::microfacet::HORIZON_COS;
use crate::models::{Diffuse, FresnelKind, Normalization};

/// Pairs per chunk (as the isotropic kernel).
const CHUNK: usize = 32;

/// What the lobe is over: a dielectric's diffuse term and real index, or a conductor's
/// complex index per channel.
enum Base {
    Dielectric { kd: [f64; 3], ior: f64, diffuse: Diffuse },
    Conductor { eta: [f64; 3], k: [f64; 3] },
}

/// A material's constants, hoisted out of the loop.
pub(super) struct Lobe {
    tangent: Tangent,
    inv_mx2: f64,
    inv_my2: f64,
    /// 1/(m_x m_y) times the normalization's factor (1/π classic, 1/(4π) Walter).
    scale: f64,
    ks: [f64; 3],
    fresnel: FresnelKind,
    base: Base,
}

fn lobe_factor(n: Normalization) -> f64 {
    match n {
        Normalization::Classic => FRAC_1_PI,
        Normalization::Walter => 0.25 * FRAC_1_PI,
    }
}

impl Lobe {
    fn new(m: [f64; 2], tangent_deg: f64, n: Normalization, ks: [f64; 3], base: Base) -> Self {
        Lobe {
            tangent: Tangent::from_deg(tangent_deg),
            inv_mx2: 1.0 / (m[0] * m[0]),
            inv_my2: 1.0 / (m[1] * m[1]),
            scale: lobe_factor(n) / (m[0] * m[1]),
            ks,
            fresnel: FresnelKind::Exact,
            base,
        }
    }

    pub(super) fn dielectric(ct: &AnisoCookTorrance) -> Self {
        let base = Base::Dielectric { kd: ct.kd, ior: ct.ior, diffuse: ct.diffuse };
        let l = Self::new(ct.roughness, ct.tangent_deg, ct.normalization, ct.ks, base);
        Lobe { fresnel: ct.fresnel, ..l }
    }

    pub(super) fn conductor(c: &AnisoConductor) -> Self {
        let base = Base::Conductor { eta: c.eta, k: c.k };
        let l = Self::new(c.roughness, c.tangent_deg, c.normalization, c.ks, base);
        Lobe { fresnel: c.fresnel, ..l }
    }
}

/// One chunk. With s = ωi + ωo, L² = |s|²: c = ωo·h = L/2; the exponent
/// x = −((s·t)²/m_x² + (s·b)²/m_y²)/s_z²; 1/cos⁴θh = (L²/s_z²)²; G = min(1, k (n·ωo), k (n·ωi))
/// with k = 2(n·h)/c = 4 s_z/L²; spec = (1/(m_x m_y))·e^x·sec⁴θh·G·lobe/((n·ωi)(n·ωo)).
fn chunk(k: &Lobe, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    let n = wi.len().min(wo.len()).min(out.len()).min(CHUNK);
    let z = [0.0f64; CHUNK];
    let (mut x, mut pre, mut c, mut ok) = (z, z, z, [false; CHUNK]);
    for j in 0..n {
        let (p, q) = (wi[j], wo[j]);
        let s = p + q;
        let (st, sb) = k.tangent.project(s);
        let sz2 = s.z * s.z;
        let l2 = st * st + sb * sb + sz2;
        let (ci, co) = (p.z, q.z);
        let valid = ci > HORIZON_COS && co > HORIZON_COS;
        let inv_sz2 = 1.0 / sz2;
        x[j] = -(st * st * k.inv_mx2 + sb * sb * k.inv_my2) * inv_sz2;
        let sec2 = l2 * inv_sz2;
        let kk = 4.0 * s.z / l2;
        let g = (kk * co).min(kk * ci).min(1.0);
        ok[j] = valid;
        pre[j] = if valid && x[j] > -700.0 { k.scale * sec2 * sec2 * g / (ci * co) } else { 0.0 };
        c[j] = (0.5 * l2.sqrt()).min(1.0);
    }
    let mut spec = z;
    for j in 0..CHUNK {
        spec[j] = pre[j] * exp_nonpositive::<false>(x[j].max(-700.0));
    }
    for j in 0..n {
        out[j] = if !ok[j] {
            [0.0; 3]
        } else {
            match &k.base {
                Base::Dielectric { kd, ior, diffuse } => {
                    let f = k.fresnel.dielectric(c[j], *ior);
                    let (diff, s) = (diffuse.factor(f), f * spec[j]);
                    [0, 1, 2].map(|ch| kd[ch] * diff + k.ks[ch] * s)
                }
                Base::Conductor { eta, k: ext } => [0, 1, 2]
                    .map(|ch| k.ks[ch] * k.fresnel.conductor(c[j], eta[ch], ext[ch]) * spec[j]),
            }
        };
    }
}

/// `out[j] = eval(wi[j], wo[j])` for the shortest of the three lengths.
pub(super) fn batch(k: &Lobe, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    let n = wi.len().min(wo.len()).min(out.len());
    let mut start = 0;
    while start < n {
        let end = (start + CHUNK).min(n);
        chunk(k, &wi[start..end], &wo[start..end], &mut out[start..end]);
        start = end;
    }
}
