//! The file form of a `Material` (TOML or JSON, DESIGN.md §3): the `model` tag and each
//! model's keys, where `roughness` is one number (isotropic Beckmann m) or two, [m_x, m_y]
//! with an optional `tangent_deg` (anisotropic). Owns the mapping between that form and the
//! model types and its shape errors (a `roughness` of three entries, a tangent without
//! anisotropy); ranges are checked by `material`'s validation.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::aniso::{AnisoConductor, AnisoCookTorrance};
use crate::material::Material;
use crate::models::{Conductor, CookTorrance, Diffuse, FresnelKind, Lambert, Normalization};
use crate::sum::Sum;

/// A material as written in a file.
#[derive(Clone, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case")]
pub(crate) enum Form {
    Lambert(Lambert),
    CookTorrance(CookTorranceForm),
    Conductor(ConductorForm),
    Sum(Sum),
}

/// `model = "cook-torrance"`: [`CookTorrance`], or [`AnisoCookTorrance`] when `roughness` has
/// two entries.
#[derive(Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CookTorranceForm {
    kd: [f64; 3],
    ks: [f64; 3],
    roughness: Roughness,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tangent_deg: Option<f64>,
    ior: f64,
    #[serde(default)]
    normalization: Normalization,
    #[serde(default)]
    diffuse: Diffuse,
    #[serde(default)]
    fresnel: FresnelKind,
}

/// `model = "conductor"`: [`Conductor`], or [`AnisoConductor`] when `roughness` has two
/// entries.
#[derive(Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ConductorForm {
    #[serde(default = "ones")]
    ks: [f64; 3],
    roughness: Roughness,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tangent_deg: Option<f64>,
    eta: [f64; 3],
    k: [f64; 3],
    #[serde(default)]
    normalization: Normalization,
    #[serde(default)]
    fresnel: FresnelKind,
}

fn ones() -> [f64; 3] {
    [1.0; 3]
}

/// `roughness`: a number, or a list of numbers (checked for length on conversion).
#[derive(Clone, Debug, PartialEq)]
enum Roughness {
    One(f64),
    List(Vec<f64>),
}

impl Serialize for Roughness {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Roughness::One(m) => s.serialize_f64(*m),
            Roughness::List(v) => v.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for Roughness {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = Roughness;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number (isotropic Beckmann m) or a list [m_x, m_y]")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Roughness, E> {
                Ok(Roughness::One(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Roughness, E> {
                Ok(Roughness::One(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Roughness, E> {
                Ok(Roughness::One(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Roughness, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = a.next_element::<f64>()? {
                    v.push(x);
                }
                Ok(Roughness::List(v))
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The isotropic m, or the anisotropic [m_x, m_y]; a tangent only with two.
enum Split {
    Isotropic(f64),
    Anisotropic([f64; 2], f64),
}

fn split(r: Roughness, tangent_deg: Option<f64>) -> Result<Split, String> {
    match (r, tangent_deg) {
        (Roughness::One(m), None) => Ok(Split::Isotropic(m)),
        (Roughness::One(_), Some(_)) => Err("field `tangent_deg` needs an anisotropic \
             `roughness = [m_x, m_y]`; an isotropic roughness has no tangent"
            .into()),
        (Roughness::List(v), t) => match v[..] {
            [m_x, m_y] => Ok(Split::Anisotropic([m_x, m_y], t.unwrap_or(0.0))),
            _ => Err(format!(
                "field `roughness` has {} entries; give one number (isotropic Beckmann m) or \
                 two, [m_x, m_y] (along the tangent and the bitangent)",
                v.len()
            )),
        },
    }
}

impl TryFrom<Form> for Material {
    type Error = String;
    fn try_from(f: Form) -> Result<Material, String> {
        Ok(match f {
            Form::Lambert(l) => Material::Lambert(l),
            Form::Sum(s) => Material::Sum(s),
            Form::CookTorrance(c) => match split(c.roughness, c.tangent_deg)? {
                Split::Isotropic(roughness) => Material::CookTorrance(CookTorrance {
                    kd: c.kd,
                    ks: c.ks,
                    roughness,
                    ior: c.ior,
                    normalization: c.normalization,
                    diffuse: c.diffuse,
                    fresnel: c.fresnel,
                }),
                Split::Anisotropic(roughness, tangent_deg) => {
                    Material::CookTorranceAniso(AnisoCookTorrance {
                        kd: c.kd,
                        ks: c.ks,
                        roughness,
                        tangent_deg,
                        ior: c.ior,
                        normalization: c.normalization,
                        diffuse: c.diffuse,
                        fresnel: c.fresnel,
                    })
                }
            },
            Form::Conductor(c) => match split(c.roughness, c.tangent_deg)? {
                Split::Isotropic(roughness) => Material::Conductor(Conductor {
                    ks: c.ks,
                    roughness,
                    eta: c.eta,
                    k: c.k,
                    normalization: c.normalization,
                    fresnel: c.fresnel,
                }),
                Split::Anisotropic(roughness, tangent_deg) => {
                    Material::ConductorAniso(AnisoConductor {
                        ks: c.ks,
                        roughness,
                        tangent_deg,
                        eta: c.eta,
                        k: c.k,
                        normalization: c.normalization,
                        fresnel: c.fresnel,
                    })
                }
            },
        })
    }
}

impl From<Material> for Form {
    fn from(m: Material) -> Form {
        match m {
            Material::Lambert(l) => Form::Lambert(l),
            Material::Sum(s) => Form::Sum(s),
            Material::CookTorrance(c) => Form::CookTorrance(CookTorranceForm {
                kd: c.kd,
                ks: c.ks,
                roughness: Roughness::One(c.roughness),
                tangent_deg: None,
                ior: c.ior,
                normalization: c.normalization,
                diffuse: c.diffuse,
                fresnel: c.fresnel,
            }),
            Material::CookTorranceAniso(c) => Form::CookTorrance(CookTorranceForm {
                kd: c.kd,
                ks: c.ks,
                roughness: Roughness::List(c.roughness.to_vec()),
                tangent_deg: Some(c.tangent_deg),
                ior: c.ior,
                normalization: c.normalization,
                diffuse: c.diffuse,
                fresnel: c.fresnel,
            }),
            Material::Conductor(c) => Form::Conductor(ConductorForm {
                ks: c.ks,
                roughness: Roughness::One(c.roughness),
                tangent_deg: None,
                eta: c.eta,
                k: c.k,
                normalization: c.normalization,
                fresnel: c.fresnel,
            }),
            Material::ConductorAniso(c) => Form::Conductor(ConductorForm {
                ks: c.ks,
                roughness: Roughness::List(c.roughness.to_vec()),
                tangent_deg: Some(c.tangent_deg),
                eta: c.eta,
                k: c.k,
                normalization: c.normalization,
                fresnel: c.fresnel,
            }),
        }
    }
}
