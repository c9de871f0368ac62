//! The fitted models and their parameterization: which `Material` each `FitModel` produces, the
//! unbounded coordinates u the optimizer moves (bounds by transformation), the map back to
//! physical values with its derivative (for standard errors), and the starting points.
//! Residuals and the optimizer are `problem`'s.

use gonio_brdf::{CookTorrance, Diffuse, FresnelKind, Lambert, Material, Normalization};
use serde::{Deserialize, Serialize};

/// Lower end of the fitted Beckmann m (the `Material` range is [1e-3, 1]).
pub const M_MIN: f64 = 1e-3;
/// Upper end of the fitted m.
pub const M_MAX: f64 = 1.0;
/// The fitted index of refraction lies in (IOR_MIN, IOR_MAX): dielectrics from just above 1
/// (no interface, F = 0, which would leave ks and n unidentified) to 3.
pub const IOR_MIN: f64 = 1.0;
pub const IOR_MAX: f64 = 3.0;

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
}

impl FitModel {
    /// The three models `auto` chooses among, simplest first.
    pub const ALL: [FitModel; 3] =
        [FitModel::Lambert, FitModel::CookTorrance, FitModel::CookTorranceWalter];

    /// Name as on the command line and in fit.json.
    pub fn name(self) -> &'static str {
        match self {
            FitModel::Lambert => "lambert",
            FitModel::CookTorrance => "cook-torrance",
            FitModel::CookTorranceWalter => "cook-torrance-walter",
        }
    }

    /// Number of fitted parameters.
    pub fn n_params(self) -> usize {
        match self {
            FitModel::Lambert => 3,
            _ => 6,
        }
    }

    /// Parameter names in the order of the parameter vector.
    pub fn param_names(self) -> &'static [&'static str] {
        match self {
            FitModel::Lambert => &["kd_r", "kd_g", "kd_b"],
            _ => &["kd_r", "kd_g", "kd_b", "ks", "roughness", "ior"],
        }
    }
}

impl std::str::FromStr for FitModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        FitModel::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            format!("unknown model `{s}`; expected lambert, cook-torrance or cook-torrance-walter")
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
    let mut value = Vec::with_capacity(u.len());
    let mut slope = Vec::with_capacity(u.len());
    for (i, &x) in u.iter().enumerate() {
        let s = logistic(x);
        let (v, d) = match i {
            0..=2 => (s, s * (1.0 - s)),
            3 => (x.exp(), x.exp()),
            4 => (M_MIN + (M_MAX - M_MIN) * s, (M_MAX - M_MIN) * s * (1.0 - s)),
            _ => (IOR_MIN + (IOR_MAX - IOR_MIN) * s, (IOR_MAX - IOR_MIN) * s * (1.0 - s)),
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
    let (p, _) = physical(model, u);
    p.iter()
        .enumerate()
        .map(|(i, &v)| match i {
            0..=2 => !(1e-6..=1.0 - 1e-6).contains(&v),
            3 => v < 1e-8,
            4 => !(M_MIN + 1e-6..=M_MAX - 1e-6).contains(&v),
            _ => !(IOR_MIN + 1e-6..=IOR_MAX - 1e-6).contains(&v),
        })
        .collect()
}

/// The parameter vector u of physical values (clamped strictly inside their ranges).
pub fn unbounded(model: FitModel, kd: [f64; 3], ks: f64, m: f64, n: f64) -> Vec<f64> {
    let inside = |p: f64| p.clamp(1e-6, 1.0 - 1e-6);
    let mut u: Vec<f64> = kd.iter().map(|&k| logit(inside(k))).collect();
    if model != FitModel::Lambert {
        u.push(ks.max(1e-9).ln());
        u.push(logit(inside((m - M_MIN) / (M_MAX - M_MIN))));
        u.push(logit(inside((n - IOR_MIN) / (IOR_MAX - IOR_MIN))));
    }
    u
}

/// The material of a parameter vector.
pub fn material(model: FitModel, u: &[f64]) -> Material {
    let (p, _) = physical(model, u);
    let kd = [p[0], p[1], p[2]];
    match model {
        FitModel::Lambert => Lambert { kd }.into(),
        FitModel::CookTorrance | FitModel::CookTorranceWalter => CookTorrance {
            kd,
            ks: [p[3]; 3],
            roughness: p[4],
            ior: p[5],
            normalization: if model == FitModel::CookTorrance {
                Normalization::Classic
            } else {
                Normalization::Walter
            },
            diffuse: Diffuse::Lambert,
            fresnel: FresnelKind::Exact,
        }
        .into(),
    }
}

/// The specular lobe alone (kd = 0, ks = 1) of a microfacet model at (m, n).
pub fn lobe(model: FitModel, roughness: f64, ior: f64) -> CookTorrance {
    CookTorrance {
        kd: [0.0; 3],
        ks: [1.0; 3],
        roughness,
        ior,
        normalization: if model == FitModel::CookTorranceWalter {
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
