//! The anisotropic microfacet models (DESIGN.md §3, "Anisotropy"): the anisotropic Beckmann
//! distribution [`beckmann_aniso`] with RMS slopes (m_x, m_y) along the sample's tangent and
//! bitangent, the [`Tangent`] frame (the tangent at `tangent_deg` from the sample's x axis), and
//! the dielectric [`AnisoCookTorrance`] and conductor [`AnisoConductor`] built on them. The
//! V-cavity G and the Fresnel terms are the isotropic ones, unchanged (see [`AnisoCookTorrance`]);
//! the batch kernel is `aniso::kernel`; the file form and validation are `material`'s.

mod kernel;

use glam::DVec3;

use crate::microfacet::{geometry, HalfVector};
use crate::models::{specular_with, Diffuse, FresnelKind, Normalization, Term};

/// The tangent frame of an anisotropic sample, in the sample frame (z = normal): tangent
/// t = (cos τ, sin τ, 0), bitangent b = z × t = (−sin τ, cos τ, 0), τ = `tangent_deg` from the
/// sample's x axis towards y (right-handed about the normal). A sample turned by a stage angle
/// s (about +z, counter-clockwise seen from above) carries its tangent to τ + s in the rig.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tangent {
    cos: f64,
    sin: f64,
}

impl Tangent {
    /// The frame of a tangent at `tangent_deg` degrees from x.
    pub fn from_deg(tangent_deg: f64) -> Self {
        let (sin, cos) = tangent_deg.to_radians().sin_cos();
        Tangent { cos, sin }
    }

    /// (v·t, v·b): the components of `v` along the tangent and the bitangent.
    #[inline]
    pub fn project(&self, v: DVec3) -> (f64, f64) {
        (v.x * self.cos + v.y * self.sin, v.y * self.cos - v.x * self.sin)
    }

    /// (cos²φ_h, sin²φ_h) of a pair: φ_h the azimuth of h = normalize(ωi + ωo) from the
    /// tangent, cos²φ_h = (s·t)²/((s·t)² + (s·b)²) and sin²φ_h = (s·b)²/(…) with s = ωi + ωo
    /// (each from its own component: 1 − cos² would cancel); (1, 0) when h is the normal
    /// (there tan θh = 0 and the azimuth does not matter).
    #[inline]
    pub fn phi_h(&self, wi: DVec3, wo: DVec3) -> (f64, f64) {
        let (st, sb) = self.project(wi + wo);
        let r2 = st * st + sb * sb;
        if r2 > 0.0 {
            (st * st / r2, sb * sb / r2)
        } else {
            (1.0, 0.0)
        }
    }
}

/// Anisotropic Beckmann distribution, raw form (the lecture's normalization, π × Walter's;
/// Walter et al. 2007 eq. 33 / Heitz 2014 eq. 83 with the slopes' RMS widths m_x, m_y):
///
/// D(h) = exp(−tan²θh · (cos²φh/m_x² + sin²φh/m_y²)) / (m_x m_y cos⁴θh)
///
/// - `cos_h`: n·h (dimensionless); n·h ≤ 0 gives 0.
/// - `phi`: (cos²φh, sin²φh), φh the azimuth of h from the tangent ([`Tangent::phi_h`]).
/// - `m_x`, `m_y`: RMS slopes along the tangent and the bitangent (dimensionless, [1e-3, 1]).
///
/// Units 1/sr·π: ∫ D (n·h) dω_h = π, as [`crate::beckmann`]; D(1) = 1/(m_x m_y). At
/// m_x = m_y = m it is `beckmann(cos_h, m)` (the exponent is computed in the same form,
/// (cos² − 1)/cos² · w, so the two agree to a few ulp of the exponent).
#[inline]
pub fn beckmann_aniso(cos_h: f64, phi: (f64, f64), m_x: f64, m_y: f64) -> f64 {
    if cos_h.is_nan() || cos_h <= 0.0 {
        return 0.0;
    }
    let c2 = cos_h * cos_h;
    let w = phi.0 / (m_x * m_x) + phi.1 / (m_y * m_y);
    let exponent = (c2 - 1.0) / c2 * w;
    // As `beckmann`: below e^-700 the value underflows anyway (and c2² may).
    if exponent.is_nan() || exponent <= -700.0 {
        return 0.0;
    }
    exponent.exp() / (m_x * m_y * c2 * c2)
}

/// The anisotropic lobe's shared geometry at one pair: the isotropic [`HalfVector`] and D.
#[inline]
fn lobe_geometry(
    wi: DVec3,
    wo: DVec3,
    tangent: &Tangent,
    m: [f64; 2],
) -> Option<(HalfVector, f64)> {
    let hv = HalfVector::new(wi, wo)?;
    let d = beckmann_aniso(hv.cos_h, tangent.phi_h(wi, wo), m[0], m[1]);
    Some((hv, d))
}

/// The lecture's Cook–Torrance for a dielectric with the anisotropic Beckmann D:
/// f = Kd·f_d + Ks·F·(1/π)·D·G/((n·ωi)(n·ωo)) (classic; Walter: ¼ of the lobe), as
/// [`crate::CookTorrance`] with `beckmann` replaced by [`beckmann_aniso`].
///
/// G is the V-cavity term [`geometry`], G = min(1, 2(n·h)(n·ωo)/(ωo·h), 2(n·h)(n·ωi)/(ωo·h)),
/// unchanged. Source: Heitz 2014, "Understanding the Masking-Shadowing Function in
/// Microfacet-Based BRDFs" (JCGT 3(2)), the V-cavity masking function G1(ωo, ωm) =
/// χ⁺(ωo·ωm) min(1, 2 (ωg·ωm)(ωg·ωo)/(ωo·ωm)) with G2 = min(G1(ωo), G1(ωi)): it is exact for
/// a microsurface of symmetric V-grooves, each pairing the facet normal ωm = h with its mirror
/// (−h_x, −h_y, h_z), for any distribution of normals symmetric under that mirror — which the
/// anisotropic Beckmann D is (it depends on (h·t)² and (h·b)² only). It does not depend on
/// (m_x, m_y), so at m_x = m_y it is today's G exactly (the same function).
///
/// Parameters as [`crate::CookTorrance`], with `roughness` = [m_x, m_y] and `tangent_deg`
/// (degrees, finite, [−360, 360]; the model has period 180° in it).
#[derive(Clone, Debug, PartialEq)]
pub struct AnisoCookTorrance {
    /// Diffuse albedo per channel, [0, 1].
    pub kd: [f64; 3],
    /// Specular weight per channel, [0, 100].
    pub ks: [f64; 3],
    /// [m_x, m_y]: Beckmann RMS slopes along the tangent and the bitangent, each [1e-3, 1].
    pub roughness: [f64; 2],
    /// The tangent's azimuth from the sample's x axis, degrees ([`Tangent`]).
    pub tangent_deg: f64,
    /// Real index of refraction, (0, 10].
    pub ior: f64,
    pub normalization: Normalization,
    pub diffuse: Diffuse,
    pub fresnel: FresnelKind,
}

/// Cook–Torrance for a metal with the anisotropic Beckmann D: f = Ks·F·f_s per channel with
/// the conductor Fresnel of a complex index n + ik per channel, no diffuse term — as
/// [`crate::Conductor`] with [`beckmann_aniso`]; G as in [`AnisoCookTorrance`].
#[derive(Clone, Debug, PartialEq)]
pub struct AnisoConductor {
    /// Specular weight per channel, [0, 100].
    pub ks: [f64; 3],
    /// [m_x, m_y] along the tangent and the bitangent, each [1e-3, 1].
    pub roughness: [f64; 2],
    /// The tangent's azimuth from the sample's x axis, degrees.
    pub tangent_deg: f64,
    /// Real part n of the complex index per channel, (0, 10].
    pub eta: [f64; 3],
    /// Imaginary part k per channel, [0, 100].
    pub k: [f64; 3],
    pub normalization: Normalization,
    pub fresnel: FresnelKind,
}

impl AnisoCookTorrance {
    /// The tangent frame.
    pub fn tangent(&self) -> Tangent {
        Tangent::from_deg(self.tangent_deg)
    }

    /// One term at a direction pair (D is [`beckmann_aniso`]); `None` at or below the horizon.
    pub fn term(&self, term: Term, wi: DVec3, wo: DVec3) -> Option<f64> {
        let (hv, d) = lobe_geometry(wi, wo, &self.tangent(), self.roughness)?;
        Some(match term {
            Term::F => self.fresnel.dielectric(hv.c, self.ior),
            Term::D => d,
            Term::G => geometry(hv.cos_h, hv.cos_i, hv.cos_o, hv.c),
        })
    }
}

impl crate::Brdf for AnisoCookTorrance {
    #[inline]
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let Some((hv, d)) = lobe_geometry(wi, wo, &self.tangent(), self.roughness) else {
            return [0.0; 3];
        };
        let f = self.fresnel.dielectric(hv.c, self.ior);
        let spec = f * specular_with(&hv, d, self.normalization);
        let diff = self.diffuse.factor(f);
        [0, 1, 2].map(|ch| self.kd[ch] * diff + self.ks[ch] * spec)
    }

    /// The same values as [`crate::Brdf::eval`] to ~1e-13 relative (`aniso::kernel`).
    fn eval_batch(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        kernel::batch(&kernel::Lobe::dielectric(self), wi, wo, out)
    }
}

impl AnisoConductor {
    /// The tangent frame.
    pub fn tangent(&self) -> Tangent {
        Tangent::from_deg(self.tangent_deg)
    }

    /// One term at a direction pair (F per channel; D and G repeated); `None` at or below the
    /// horizon.
    pub fn term(&self, term: Term, wi: DVec3, wo: DVec3) -> Option<[f64; 3]> {
        let (hv, d) = lobe_geometry(wi, wo, &self.tangent(), self.roughness)?;
        Some(match term {
            Term::F => [0, 1, 2].map(|ch| self.fresnel.conductor(hv.c, self.eta[ch], self.k[ch])),
            Term::D => [d; 3],
            Term::G => [geometry(hv.cos_h, hv.cos_i, hv.cos_o, hv.c); 3],
        })
    }
}

impl crate::Brdf for AnisoConductor {
    #[inline]
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let Some((hv, d)) = lobe_geometry(wi, wo, &self.tangent(), self.roughness) else {
            return [0.0; 3];
        };
        let s = specular_with(&hv, d, self.normalization);
        [0, 1, 2].map(|ch| self.ks[ch] * self.fresnel.conductor(hv.c, self.eta[ch], self.k[ch]) * s)
    }

    /// The same values as [`crate::Brdf::eval`] to ~1e-13 relative (`aniso::kernel`).
    fn eval_batch(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        kernel::batch(&kernel::Lobe::conductor(self), wi, wo, out)
    }
}
