//! The BRDF models behind the one [`Brdf`] trait: [`Lambert`], the lecture's dielectric
//! [`CookTorrance`] (classic or Walter normalization, Lambert or Fresnel-weighted diffuse) and
//! the [`Conductor`] Cook–Torrance for metals, plus per-term evaluation (`Term`). Parsing,
//! validation and presets are `material`'s; the terms themselves are `fresnel`/`microfacet`'s.

use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_1_PI;

use crate::fresnel::{f0_conductor, f0_dielectric, fresnel, fresnel_conductor, schlick};
use crate::microfacet::{beckmann, geometry, HalfVector, HORIZON_COS};

/// A reflectance model: f(ωi, ωo) per RGB channel in 1/sr.
///
/// `wi` points from the sample to the light, `wo` to the camera, both unit vectors in the sample
/// frame (z = normal, DESIGN.md §2). Every implementation keeps the stability contract of
/// DESIGN.md §3 over its documented parameter range: finite and ≥ 0 above the horizon, 0 at or
/// below it (see [`HORIZON_COS`]), 0 for ωi = −ωo, and f(ωi, ωo) = f(ωo, ωi).
pub trait Brdf {
    /// f(ωi, ωo), RGB, 1/sr.
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3];

    /// f for many pairs at once: `out[j] = eval(wi[j], wo[j])`. Evaluates the shortest of the
    /// three slices' lengths.
    fn eval_batch(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        for ((o, &a), &b) in out.iter_mut().zip(wi).zip(wo) {
            *o = self.eval(a, b);
        }
    }
}

impl<T: Brdf + ?Sized> Brdf for &T {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        (**self).eval(wi, wo)
    }
}

/// How the specular lobe is normalized. Never mixed silently: a material names one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Normalization {
    /// The lecture's f_s = (1/π)·F·D·G / ((n·ωi)(n·ωo)) with raw Beckmann D. Exactly 4× the
    /// Walter form; with Ks = 1 and F ≡ 1 its directional albedo is ≈ 4, so Ks is a weight,
    /// not an energy fraction. Grows like 1/cos near grazing (finite, not clamped).
    #[default]
    Classic,
    /// Walter et al. 2007 / pbrt / Mitsuba: f_s = F·(D/π)·G / (4 (n·ωi)(n·ωo)); with Ks = 1
    /// and F ≡ 1 its directional albedo is ≤ 1 (single scattering loses some energy).
    Walter,
}

/// The diffuse term of a dielectric Cook–Torrance.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Diffuse {
    /// Kd/π.
    #[default]
    Lambert,
    /// The lecture's K = F·S + (1 − F)·D: the diffuse part is (1 − F(ωo·h))·Kd/π (the specular
    /// part already carries F). Reciprocal because ωo·h = ωi·h.
    FresnelWeighted,
}

impl Diffuse {
    /// The diffuse term per unit Kd at a pair whose Fresnel reflectance is `f`: 1/π, or
    /// (1 − F)/π (1/sr).
    #[inline]
    pub fn factor(self, f: f64) -> f64 {
        match self {
            Diffuse::Lambert => FRAC_1_PI,
            Diffuse::FresnelWeighted => (1.0 - f) * FRAC_1_PI,
        }
    }
}

/// Which Fresnel term a microfacet model uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FresnelKind {
    /// The exact formula ([`fresnel`] or [`fresnel_conductor`]).
    #[default]
    Exact,
    /// Schlick's approximation with F0 from the index ([`schlick`]).
    Schlick,
}

impl FresnelKind {
    /// F of a dielectric of real index `n` at c = ωo·h: [`fresnel`], or [`schlick`] with
    /// F0 = [`f0_dielectric`]`(n)` (dimensionless).
    #[inline]
    pub fn dielectric(self, c: f64, n: f64) -> f64 {
        match self {
            FresnelKind::Exact => fresnel(c, n),
            FresnelKind::Schlick => schlick(c, f0_dielectric(n)),
        }
    }

    /// F of a conductor of complex index n + ik at c = ωo·h: [`fresnel_conductor`], or
    /// [`schlick`] with F0 = [`f0_conductor`]`(n, k)` (dimensionless).
    #[inline]
    pub fn conductor(self, c: f64, n: f64, k: f64) -> f64 {
        match self {
            FresnelKind::Exact => fresnel_conductor(c, n, k),
            FresnelKind::Schlick => schlick(c, f0_conductor(n, k)),
        }
    }
}

/// One of the lecture's terms, for `gonio eval --term`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Term {
    /// Fresnel reflectance F(ωo·h) (dimensionless).
    F,
    /// Raw Beckmann D(n·h) as in the lecture (D(1) = 1/m²; the Walter form uses D/π).
    D,
    /// V-cavity geometry G (dimensionless).
    G,
}

impl std::str::FromStr for Term {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "F" | "f" => Ok(Term::F),
            "D" | "d" => Ok(Term::D),
            "G" | "g" => Ok(Term::G),
            _ => Err(format!("unknown term `{s}`; expected F, D or G")),
        }
    }
}

/// Lambertian reflector: f = Kd/π.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lambert {
    /// Diffuse albedo per channel, [0, 1] (dimensionless).
    pub kd: [f64; 3],
}

impl Brdf for Lambert {
    #[inline]
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        if !(wi.z > HORIZON_COS && wo.z > HORIZON_COS) {
            return [0.0; 3];
        }
        self.kd.map(|k| k * FRAC_1_PI)
    }
}

/// The lecture's Cook–Torrance for a dielectric:
/// f = Kd·f_d + Ks·f_s, f_s as [`Normalization`] says, with the dielectric [`fresnel`], raw
/// [`beckmann`] D and V-cavity [`geometry`] G.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CookTorrance {
    /// Diffuse albedo per channel, [0, 1].
    pub kd: [f64; 3],
    /// Specular weight per channel, [0, 100] (dimensionless; see [`Normalization::Classic`]).
    pub ks: [f64; 3],
    /// Beckmann m (RMS slope), [1e-3, 1].
    pub roughness: f64,
    /// Real index of refraction, (0, 10]; n < 1 is light inside the denser medium (TIR).
    pub ior: f64,
    #[serde(default)]
    pub normalization: Normalization,
    #[serde(default)]
    pub diffuse: Diffuse,
    #[serde(default)]
    pub fresnel: FresnelKind,
}

/// The specular lobe without F and Ks, per the normalization: (1/π)·D·G/((n·ωi)(n·ωo)) for
/// classic, (D/π)·G/(4 (n·ωi)(n·ωo)) for Walter, with raw [`beckmann`] D and [`geometry`] G.
/// Units 1/sr. With F ≡ 1 this is a perfect-mirror microfacet surface (energy tests use it).
#[inline]
pub fn specular(hv: &HalfVector, m: f64, normalization: Normalization) -> f64 {
    specular_with(hv, beckmann(hv.cos_h, m), normalization)
}

/// [`specular`] for a given raw distribution value `d` (1/sr·π, the lecture's D at this pair;
/// the anisotropic models give theirs): (1/π)·D·G/((n·ωi)(n·ωo)) for classic,
/// (D/π)·G/(4 (n·ωi)(n·ωo)) for Walter, with the V-cavity [`geometry`] G. Units 1/sr.
#[inline]
pub fn specular_with(hv: &HalfVector, d: f64, normalization: Normalization) -> f64 {
    let g = geometry(hv.cos_h, hv.cos_i, hv.cos_o, hv.c);
    let base = FRAC_1_PI * d * g / (hv.cos_i * hv.cos_o);
    match normalization {
        Normalization::Classic => base,
        Normalization::Walter => 0.25 * base,
    }
}

impl CookTorrance {
    /// F at c = ωo·h with this material's Fresnel choice.
    #[inline]
    pub fn fresnel_at(&self, c: f64) -> f64 {
        self.fresnel.dielectric(c, self.ior)
    }

    /// One term at a direction pair; `None` when either direction is at or below the horizon.
    pub fn term(&self, term: Term, wi: DVec3, wo: DVec3) -> Option<f64> {
        let hv = HalfVector::new(wi, wo)?;
        Some(match term {
            Term::F => self.fresnel_at(hv.c),
            Term::D => beckmann(hv.cos_h, self.roughness),
            Term::G => geometry(hv.cos_h, hv.cos_i, hv.cos_o, hv.c),
        })
    }

    /// Batches shorter than this stay on one thread in [`CookTorrance::eval_batch_parallel`]
    /// (below it, spawning threads costs more than it saves).
    pub const PARALLEL_MIN_PAIRS: usize = 1 << 16;

    /// [`Brdf::eval_batch`] split over `std::thread::available_parallelism()` scoped threads
    /// for batches of at least [`Self::PARALLEL_MIN_PAIRS`] pairs: bit for bit the same values.
    /// `eval_batch` itself stays on the caller's thread (callers may already run one batch per
    /// core); use this one when the batch is the only work.
    pub fn eval_batch_parallel(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        self.eval_batch_threads(wi, wo, out, threads)
    }

    /// [`Brdf::eval_batch`] on `threads` threads (contiguous slices; the caller's thread takes
    /// one), bit for bit the same values; one thread for fewer than
    /// [`Self::PARALLEL_MIN_PAIRS`] pairs or `threads` ≤ 1.
    pub fn eval_batch_threads(
        &self,
        wi: &[DVec3],
        wo: &[DVec3],
        out: &mut [[f64; 3]],
        threads: usize,
    ) {
        crate::kernel::cook_torrance_batch_threads(
            self,
            wi,
            wo,
            out,
            threads,
            Self::PARALLEL_MIN_PAIRS,
        )
    }
}

impl Brdf for CookTorrance {
    #[inline]
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let Some(hv) = HalfVector::new(wi, wo) else {
            return [0.0; 3];
        };
        let f = self.fresnel_at(hv.c);
        let spec = f * specular(&hv, self.roughness, self.normalization);
        let diff = self.diffuse.factor(f);
        [
            self.kd[0] * diff + self.ks[0] * spec,
            self.kd[1] * diff + self.ks[1] * spec,
            self.kd[2] * diff + self.ks[2] * spec,
        ]
    }

    /// The same values as [`Brdf::eval`] (to ~1e-13 relative; the kernel's tan²θh is
    /// computed without the cancellation of 1 − cos²), several times faster: see `kernel`.
    fn eval_batch(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        crate::kernel::cook_torrance_batch(self, wi, wo, out)
    }
}

/// Cook–Torrance for a metal: f = Ks·f_s per channel with the exact conductor Fresnel of a
/// complex index n + ik per channel (or Schlick from it); no diffuse term.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Conductor {
    /// Specular weight per channel, [0, 100]; default 1.
    #[serde(default = "ones")]
    pub ks: [f64; 3],
    /// Beckmann m, [1e-3, 1].
    pub roughness: f64,
    /// Real part n of the complex index per channel, (0, 10].
    pub eta: [f64; 3],
    /// Imaginary part k (extinction) per channel, [0, 100].
    pub k: [f64; 3],
    #[serde(default)]
    pub normalization: Normalization,
    #[serde(default)]
    pub fresnel: FresnelKind,
}

fn ones() -> [f64; 3] {
    [1.0; 3]
}

impl Conductor {
    /// F of channel `ch` (0 = R, 1 = G, 2 = B) at c = ωo·h.
    #[inline]
    pub fn fresnel_at(&self, ch: usize, c: f64) -> f64 {
        self.fresnel.conductor(c, self.eta[ch], self.k[ch])
    }

    /// One term at a direction pair (F per channel; D and G repeated); `None` at or below the
    /// horizon.
    pub fn term(&self, term: Term, wi: DVec3, wo: DVec3) -> Option<[f64; 3]> {
        let hv = HalfVector::new(wi, wo)?;
        Some(match term {
            Term::F => [0, 1, 2].map(|ch| self.fresnel_at(ch, hv.c)),
            Term::D => [beckmann(hv.cos_h, self.roughness); 3],
            Term::G => [geometry(hv.cos_h, hv.cos_i, hv.cos_o, hv.c); 3],
        })
    }
}

impl Brdf for Conductor {
    #[inline]
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let Some(hv) = HalfVector::new(wi, wo) else {
            return [0.0; 3];
        };
        let s = specular(&hv, self.roughness, self.normalization);
        [0, 1, 2].map(|ch| self.ks[ch] * self.fresnel_at(ch, hv.c) * s)
    }
}
