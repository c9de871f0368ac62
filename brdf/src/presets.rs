//! The named material presets (`Material::preset`, "PRESET|FILE" on the command line and in
//! `[sim] material`). Only their values live here; the type is `material`'s.
//!
//! | name | model | parameters |
//! |---|---|---|
//! | `white-reference` | lambert | kd = 0.99 (Spectralon-like white standard) |
//! | `grey-card` | lambert | kd = 0.18 (18 % grey card) |
//! | `red-plastic` | cook-torrance, classic | kd = (0.50, 0.05, 0.04), ks = 0.5, m = 0.2, n = 1.5 |
//! | `glossy-black` | cook-torrance, classic | kd = 0.02, ks = 1.0, m = 0.08, n = 1.5 |
//! | `blue-satin` | cook-torrance, walter, fresnel-weighted diffuse | kd = (0.05, 0.10, 0.45), ks = 0.9, m = 0.3, n = 1.45 |
//! | `gold` | conductor, classic | ks = 1, m = 0.2, n + ik = (0.14 + 3.697i, 0.43 + 2.455i, 1.38 + 1.914i) |
//! | `brushed-aluminium` | conductor, classic, anisotropic | ks = 1, m = (0.05, 0.35) along (tangent, bitangent), tangent 0°, n + ik = (1.558 + 7.712i, 1.015 + 6.627i, 0.633 + 5.454i) |
//! | `satin-plastic` | cook-torrance, classic, anisotropic | kd = (0.30, 0.22, 0.12), ks = 0.5, m = (0.10, 0.30), tangent 0°, n = 1.5 |
//! | `two-lobe-plastic` | sum of two cook-torrance, classic | kd = (0.30, 0.15, 0.08); lobes ks = 0.25, m = 0.08 and ks = 0.5, m = 0.35; n = 1.5 |
//!
//! `two-lobe-plastic` is a truth outside the one-lobe family (a sharp coat reflection over a
//! broad sheen, one interface so one n); its diffuse term is in the first lobe.
//!
//! `brushed-aluminium` is polished aluminium brushed along the tangent (the sample's x axis on
//! the stage at 0°): the scratches run along x, so the slopes across them (along y) are wide —
//! m_y = 0.35 — and those along them narrow, m_x = 0.05; the highlight is a streak across the
//! brushing. Its index is aluminium's: A. D. Rakić, "Algorithm for the determination of
//! intrinsic optical constants of metal films: application to aluminum", Appl. Opt. 34,
//! 4755–4767 (1995), as tabulated by refractiveindex.info (`main/Al/Rakic`), linearly
//! interpolated at 650, 550 and 450 nm for R, G, B (between its 619.9/652.3, 516.6/563.6 and
//! 442.8/476.9 nm entries); normal-incidence reflectances 0.906, 0.915, 0.922. The
//! `satin-plastic` is a dielectric with a milder anisotropy (a satin-finished moulding).
//!
//! Gold's complex index is Johnson & Christy (1972) at 659, 549 and 451 nm (R, G, B), giving
//! normal-incidence reflectances of about 0.963, 0.787 and 0.408.

use crate::aniso::{AnisoConductor, AnisoCookTorrance};
use crate::material::Material;
use crate::models::{Conductor, CookTorrance, Diffuse, FresnelKind, Lambert, Normalization};
use crate::sum::Sum;

const NAMES: [&str; 9] = [
    "white-reference",
    "grey-card",
    "red-plastic",
    "glossy-black",
    "blue-satin",
    "gold",
    "two-lobe-plastic",
    "brushed-aluminium",
    "satin-plastic",
];

/// Preset names in documentation order.
pub fn names() -> Vec<&'static str> {
    NAMES.to_vec()
}

/// The preset called `name`, if there is one.
pub fn get(name: &str) -> Option<Material> {
    let dielectric = |kd, ks, roughness, ior| CookTorrance {
        kd,
        ks,
        roughness,
        ior,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    };
    Some(match name {
        "white-reference" => Lambert { kd: [0.99; 3] }.into(),
        "grey-card" => Lambert { kd: [0.18; 3] }.into(),
        "red-plastic" => dielectric([0.50, 0.05, 0.04], [0.5; 3], 0.2, 1.5).into(),
        "glossy-black" => dielectric([0.02; 3], [1.0; 3], 0.08, 1.5).into(),
        "blue-satin" => CookTorrance {
            normalization: Normalization::Walter,
            diffuse: Diffuse::FresnelWeighted,
            ..dielectric([0.05, 0.10, 0.45], [0.9; 3], 0.3, 1.45)
        }
        .into(),
        "gold" => Conductor {
            ks: [1.0; 3],
            roughness: 0.2,
            eta: [0.14, 0.43, 1.38],
            k: [3.697, 2.455, 1.914],
            normalization: Normalization::Classic,
            fresnel: FresnelKind::Exact,
        }
        .into(),
        "two-lobe-plastic" => Sum {
            lobes: vec![
                dielectric([0.30, 0.15, 0.08], [0.25; 3], 0.08, 1.5).into(),
                dielectric([0.0; 3], [0.5; 3], 0.35, 1.5).into(),
            ],
        }
        .into(),
        "brushed-aluminium" => AnisoConductor {
            ks: [1.0; 3],
            roughness: [0.05, 0.35],
            tangent_deg: 0.0,
            eta: [1.558, 1.015, 0.633],
            k: [7.712, 6.627, 5.454],
            normalization: Normalization::Classic,
            fresnel: FresnelKind::Exact,
        }
        .into(),
        "satin-plastic" => AnisoCookTorrance {
            kd: [0.30, 0.22, 0.12],
            ks: [0.5; 3],
            roughness: [0.10, 0.30],
            tangent_deg: 0.0,
            ior: 1.5,
            normalization: Normalization::Classic,
            diffuse: Diffuse::Lambert,
            fresnel: FresnelKind::Exact,
        }
        .into(),
        _ => return None,
    })
}
