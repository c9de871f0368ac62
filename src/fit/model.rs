//! The fitted models and their parameterization: which `Material` each `FitModel` produces (one
//! or two Cook–Torrance lobes), the unbounded coordinates u the optimizer moves (bounds by
//! transformation), the map back to physical values with its derivative (for standard errors),
//! and the starting points.
//! Residuals and the optimizer are `problem`'s.

use gonio_brdf::{CookTorrance, Diffuse, FresnelKind, Lambert, Material, Normalization, Sum};
use serde::{Deserialize, Serialize};

/// Lower end of the fitted Beckmann m (the `Material` range is [1e-3, 1]).
pub const M_MIN: f64 = 1e-3;
/// Upper end of the fitted m.
pub const M_MAX: f64 = 1.0;
/// The fitted index of refraction lies in (IOR_MIN, IOR_MAX): dielectrics from just above 1
/// (no interface, F = 0, which would leave ks and n unidentified) to 3.
pub const IOR_MIN: f64 = 1.0;
pub const IOR_MAX: f64 = 3.0;
/// Upper end of the anisotropic model's index (the `Material` range's end).
pub const IOR_WIDE_MAX: f64 = 10.0;

/// A model the fitter can fit (`gonio fit --model`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitModel {
    /// f = kd/π: kd per channel (3 parameters).
    Lambert,
    /// The lecture's classic Cook–Torrance: kd per channel, one grey ks, m, n (6 parameters).
    CookTorrance,
    /// The same with the Walter normalization. Note f_classic(ks) = f_walter(4 ks): the two
    /// are one family, so they fit equally well and their BIC ties.
    CookTorranceWalter,
    /// The Walter form with the lecture's Fresnel-weighted diffuse (1 − F)·kd/π
    /// (`fit::walter`): kd per channel, one grey ks, m, n (6 parameters).
    CookTorranceWalterFd,
    /// Two classic Cook–Torrance lobes over one diffuse term: kd per channel, (ks, m) and
    /// (ks_2, m_2), one shared n (8 parameters). One n because the lobes are two roughness
    /// scales of one interface (a coat's sharp reflection over a broad sheen): one dielectric,
    /// one Fresnel — and two indices would hardly be determined by the data. The lobes are
    /// reported sharper first (roughness < roughness_2). The fitted material is a `sum`.
    CookTorrance2,
    /// Classic Cook–Torrance with the anisotropic Beckmann D: kd per channel, one grey ks,
    /// (m_x, m_y) along the tangent and the bitangent, the tangent's azimuth τ (degrees, on the
    /// sample) and n (8 parameters; `fit::aniso`).
    CookTorranceAniso,
    /// A conductor (`fit::conductor`): one classic Beckmann lobe with the exact conductor
    /// Fresnel of η + ik per channel, ks held at 1, no diffuse term (7 parameters).
    CookTorranceConductor,
    /// The same with the Walter normalization (a physical metal, as Mitsuba's
    /// `roughconductor`); with ks held at 1 the two are different families.
    CookTorranceConductorWalter,
    /// A brushed metal (`fit::conductor`): the classic conductor with the anisotropic Beckmann
    /// D — η + ik per channel, (m_x, m_y) along the tangent and the bitangent and the tangent's
    /// azimuth τ (9 parameters).
    CookTorranceConductorAniso,
}

/// What a parameter is (its range and transform).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Kd,
    Ks,
    Roughness,
    Ior,
    /// An azimuth (the anisotropic model's tangent): unbounded, u in radians.
    Tangent,
    /// The anisotropic model's index, (IOR_MIN, IOR_WIDE_MAX): wide enough for the flat
    /// Fresnel of a metal (n = 10: F0 = 0.67, within 10 % to 70°).
    IorWide,
}

impl FitModel {
    /// The models `auto` chooses among, simplest first.
    pub const ALL: [FitModel; 9] = [
        FitModel::Lambert,
        FitModel::CookTorrance,
        FitModel::CookTorranceWalter,
        FitModel::CookTorranceWalterFd,
        FitModel::CookTorranceConductor,
        FitModel::CookTorranceConductorWalter,
        FitModel::CookTorrance2,
        FitModel::CookTorranceAniso,
        FitModel::CookTorranceConductorAniso,
    ];

    /// One of the conductor models (`fit::conductor` owns their parameters and values).
    pub fn is_conductor(self) -> bool {
        matches!(
            self,
            FitModel::CookTorranceConductor
                | FitModel::CookTorranceConductorWalter
                | FitModel::CookTorranceConductorAniso
        )
    }

    /// Name as on the command line and in fit.json.
    pub fn name(self) -> &'static str {
        match self {
            FitModel::Lambert => "lambert",
            FitModel::CookTorrance => "cook-torrance",
            FitModel::CookTorranceWalter => "cook-torrance-walter",
            FitModel::CookTorranceWalterFd => "cook-torrance-walter-fd",
            FitModel::CookTorrance2 => "cook-torrance-2",
            FitModel::CookTorranceAniso => "cook-torrance-aniso",
            FitModel::CookTorranceConductor => "cook-torrance-conductor",
            FitModel::CookTorranceConductorWalter => "cook-torrance-conductor-walter",
            FitModel::CookTorranceConductorAniso => "cook-torrance-conductor-aniso",
        }
    }

    /// Number of specular lobes.
    pub fn lobes(self) -> usize {
        match self {
            FitModel::Lambert => 0,
            FitModel::CookTorrance | FitModel::CookTorranceWalter => 1,
            FitModel::CookTorranceWalterFd => 1,
            FitModel::CookTorranceAniso => 1,
            FitModel::CookTorranceConductor | FitModel::CookTorranceConductorWalter => 1,
            FitModel::CookTorranceConductorAniso => 1,
            FitModel::CookTorrance2 => 2,
        }
    }

    /// Number of fitted parameters: kd (3), (ks, m) per lobe, and n when there is a lobe; a
    /// conductor's η and k per channel and m.
    pub fn n_params(self) -> usize {
        if self == FitModel::CookTorranceAniso {
            return super::aniso::N_PARAMS;
        }
        if self.is_conductor() {
            return super::conductor::param_names(self).len();
        }
        let l = self.lobes();
        3 + 2 * l + usize::from(l > 0)
    }

    /// Parameter names in the order of the parameter vector: kd_r, kd_g, kd_b; then per lobe
    /// j its ks at 3 + 2j and m at 4 + 2j; then ior at 3 + 2·lobes.
    pub fn param_names(self) -> &'static [&'static str] {
        match self {
            FitModel::Lambert => &["kd_r", "kd_g", "kd_b"],
            FitModel::CookTorranceAniso => &super::aniso::PARAM_NAMES,
            FitModel::CookTorrance2 => {
                &["kd_r", "kd_g", "kd_b", "ks", "roughness", "ks_2", "roughness_2", "ior"]
            }
            FitModel::CookTorranceConductor
            | FitModel::CookTorranceConductorWalter
            | FitModel::CookTorranceConductorAniso => super::conductor::param_names(self),
            _ => &["kd_r", "kd_g", "kd_b", "ks", "roughness", "ior"],
        }
    }

    /// The kind of parameter `i`.
    pub fn kind(self, i: usize) -> Kind {
        if self == FitModel::CookTorranceAniso {
            return super::aniso::kind(i);
        }
        match i {
            0..=2 => Kind::Kd,
            _ if i == 3 + 2 * self.lobes() => Kind::Ior,
            _ if (i - 3) % 2 == 0 => Kind::Ks,
            _ => Kind::Roughness,
        }
    }

    /// Index of the shared ior (models with a lobe).
    pub fn ior_index(self) -> usize {
        if self == FitModel::CookTorranceAniso {
            return super::aniso::IOR_INDEX;
        }
        3 + 2 * self.lobes()
    }
}

impl std::str::FromStr for FitModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        FitModel::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<&str> = FitModel::ALL.iter().map(|m| m.name()).collect();
            format!("unknown model `{s}`; expected one of {}", names.join(", "))
        })
    }
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// Physical parameter values (kd, ks, m, n) of a parameter vector u, and d(value)/du for each:
/// kd = logistic(u) ∈ (0, 1) (the `Material` range); ks = exp(u) > 0;
/// m = M_MIN + (M_MAX − M_MIN)·logistic(u); n = IOR_MIN + (IOR_MAX − IOR_MIN)·logistic(u).
pub fn physical(model: FitModel, u: &[f64]) -> (Vec<f64>, Vec<f64>) {
    if model.is_conductor() {
        return super::conductor::physical(u);
    }
    let mut value = Vec::with_capacity(u.len());
    let mut slope = Vec::with_capacity(u.len());
    for (i, &x) in u.iter().enumerate() {
        let s = logistic(x);
        let (v, d) = match model.kind(i) {
            Kind::Kd => (s, s * (1.0 - s)),
            Kind::Ks => (x.exp(), x.exp()),
            Kind::Roughness => (M_MIN + (M_MAX - M_MIN) * s, (M_MAX - M_MIN) * s * (1.0 - s)),
            Kind::Ior => (IOR_MIN + (IOR_MAX - IOR_MIN) * s, (IOR_MAX - IOR_MIN) * s * (1.0 - s)),
            Kind::Tangent => (x.to_degrees(), 1f64.to_degrees()),
            Kind::IorWide => {
                let w = IOR_WIDE_MAX - IOR_MIN;
                (IOR_MIN + w * s, w * s * (1.0 - s))
            }
        };
        value.push(v);
        slope.push(d);
    }
    debug_assert_eq!(value.len(), model.n_params());
    (value, slope)
}

/// Which parameters sit on a bound of their transform (within 1e-6 of the range's end, or
/// ks < 1e-8): there the transform's slope vanishes, so the data no longer move them and their
/// standard error is undefined. The fit then reports them as at a bound.
pub fn at_bound(model: FitModel, u: &[f64]) -> Vec<bool> {
    if model.is_conductor() {
        return super::conductor::at_bound(u);
    }
    let (p, _) = physical(model, u);
    p.iter()
        .enumerate()
        .map(|(i, &v)| match model.kind(i) {
            Kind::Kd => !(1e-6..=1.0 - 1e-6).contains(&v),
            Kind::Ks => v < 1e-8,
            Kind::Roughness => !(M_MIN + 1e-6..=M_MAX - 1e-6).contains(&v),
            Kind::Ior => !(IOR_MIN + 1e-6..=IOR_MAX - 1e-6).contains(&v),
            Kind::Tangent => false,
            Kind::IorWide => !(IOR_MIN + 1e-6..=IOR_WIDE_MAX - 1e-6).contains(&v),
        })
        .collect()
}

fn inside(p: f64) -> f64 {
    p.clamp(1e-6, 1.0 - 1e-6)
}

/// The parameter vector u of physical values (clamped strictly inside their ranges); for
/// Lambert only kd is used, for two lobes both get (ks, m) (see [`unbounded_lobes`]); for a
/// conductor η = n and k = 3 in every channel (a metal's order of magnitude), kd and ks unused.
pub fn unbounded(model: FitModel, kd: [f64; 3], ks: f64, m: f64, n: f64) -> Vec<f64> {
    if model == FitModel::CookTorranceAniso {
        return super::aniso::unbounded(kd, ks, [m, m], 0.0, n);
    }
    if model == FitModel::CookTorranceConductorAniso {
        return super::conductor::unbounded_aniso([n; 3], [3.0; 3], [m, m], 0.0);
    }
    if model.is_conductor() {
        return super::conductor::unbounded([n; 3], [3.0; 3], m);
    }
    let lobes = vec![(ks, m); model.lobes()];
    unbounded_lobes(kd, &lobes, n)
}

/// u of kd, one (ks, m) per lobe and a shared n (no n without lobes).
pub fn unbounded_lobes(kd: [f64; 3], lobes: &[(f64, f64)], n: f64) -> Vec<f64> {
    let mut u: Vec<f64> = kd.iter().map(|&k| logit(inside(k))).collect();
    for &(ks, m) in lobes {
        u.push(ks.max(1e-9).ln());
        u.push(logit(inside((m - M_MIN) / (M_MAX - M_MIN))));
    }
    if !lobes.is_empty() {
        u.push(logit(inside((n - IOR_MIN) / (IOR_MAX - IOR_MIN))));
    }
    u
}

/// Puts the lobes of a two-lobe u in order of roughness (sharper first): the model is the same
/// under the swap, the report's names are not. (The anisotropic models' canonical forms:
/// `aniso::canonical`, `conductor::canonical`.)
pub fn order_lobes(model: FitModel, u: &mut [f64]) {
    if model == FitModel::CookTorranceAniso {
        return super::aniso::canonical(u);
    }
    if model == FitModel::CookTorranceConductorAniso {
        return super::conductor::canonical(u);
    }
    if model.lobes() == 2 && u[6] < u[4] {
        u.swap(3, 5);
        u.swap(4, 6);
    }
}

/// The material of a parameter vector.
pub fn material(model: FitModel, u: &[f64]) -> Material {
    if model == FitModel::CookTorranceAniso {
        return super::aniso::material(u);
    }
    if model.is_conductor() {
        return super::conductor::material(model, u);
    }
    if model == FitModel::CookTorranceWalterFd {
        return super::walter::material(u);
    }
    let (p, _) = physical(model, u);
    let kd = [p[0], p[1], p[2]];
    if model == FitModel::Lambert {
        return Lambert { kd }.into();
    }
    let n = p[model.ior_index()];
    let mut lobes: Vec<Material> = (0..model.lobes())
        .map(|j| {
            let kd = if j == 0 { kd } else { [0.0; 3] };
            CookTorrance { kd, ks: [p[3 + 2 * j]; 3], ..lobe(model, p[4 + 2 * j], n) }.into()
        })
        .collect();
    if lobes.len() == 1 {
        lobes.remove(0)
    } else {
        Sum { lobes }.into()
    }
}

/// The specular lobe alone (kd = 0, ks = 1) of a microfacet model at (m, n).
pub fn lobe(model: FitModel, roughness: f64, ior: f64) -> CookTorrance {
    CookTorrance {
        kd: [0.0; 3],
        ks: [1.0; 3],
        roughness,
        ior,
        normalization: if matches!(
            model,
            FitModel::CookTorranceWalter | FitModel::CookTorranceWalterFd
        ) {
            Normalization::Walter
        } else {
            Normalization::Classic
        },
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
}

/// Starting points (roughness, ior) tried for the microfacet models; the best converged one
/// wins. Three roughnesses span narrow to broad lobes, two indices plastics to high-index.
pub const STARTS: [(f64, f64); 6] =
    [(0.05, 1.4), (0.15, 1.4), (0.4, 1.4), (0.05, 2.0), (0.15, 2.0), (0.4, 2.0)];
