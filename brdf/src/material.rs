//! `Material`: the one serde type (TOML or JSON, DESIGN.md §3) that the simulator renders, the
//! fitter writes and `gonio eval` evaluates — parsing, range validation with errors naming the
//! field, "PRESET|FILE" resolution and per-term evaluation. The presets' values are in
//! `presets`; the physics is in `models`.

use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::aniso::{AnisoConductor, AnisoCookTorrance};
use crate::form::Form;
use crate::models::{Brdf, Conductor, CookTorrance, Lambert, Term};
use crate::presets;
use crate::sum::Sum;

/// A material: a model name and its parameters.
///
/// As a file (TOML shown; JSON has the same keys), `model` selects the variant:
///
/// ```toml
/// model = "cook-torrance"   # "lambert" | "cook-torrance" | "conductor"
/// kd = [0.20, 0.08, 0.05]   # diffuse albedo, RGB, [0, 1]
/// ks = [0.60, 0.60, 0.60]   # specular weight, RGB, [0, 100]
/// roughness = 0.25          # Beckmann m, [0.001, 1]
/// ior = 1.5                 # real index, (0, 10]
/// normalization = "classic" # or "walter"             (default classic)
/// diffuse = "lambert"       # or "fresnel-weighted"   (default lambert)
/// fresnel = "exact"         # or "schlick"            (default exact)
/// ```
///
/// An anisotropic material (`cook-torrance` or `conductor`) gives two roughnesses and the
/// tangent: `roughness = [0.05, 0.35]` (m_x along the tangent, m_y along the bitangent, each
/// [0.001, 1]) and `tangent_deg = 0.0` (the tangent's azimuth from the sample's x axis,
/// [−360, 360]; default 0); see [`AnisoCookTorrance`]. A scalar `roughness` is isotropic.
///
/// `lambert` takes only `kd`; `conductor` takes `roughness`, `eta` and `k` (RGB complex index
/// n + ik, n in (0, 10], k in [0, 100]), optional `ks` (default [1, 1, 1]), `normalization`
/// and `fresnel`. `sum` takes `lobes`, a list of materials whose values add up (see [`Sum`]).
/// Unknown keys are errors. A file may also be a document with the material
/// under a top-level `material` key (the fitter's `fit.json`: `{"material": {…}, "fit": {…}}`);
/// the document's other keys are ignored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Form", into = "Form")]
pub enum Material {
    Lambert(Lambert),
    CookTorrance(CookTorrance),
    Conductor(Conductor),
    Sum(Sum),
    /// `cook-torrance` with `roughness = [m_x, m_y]`.
    CookTorranceAniso(AnisoCookTorrance),
    /// `conductor` with `roughness = [m_x, m_y]`.
    ConductorAniso(AnisoConductor),
}

/// What can go wrong reading, validating or using a material.
#[derive(Debug, thiserror::Error)]
pub enum MaterialError {
    #[error("cannot read material file {}: {error}", path.display())]
    Io { path: PathBuf, error: std::io::Error },
    #[error("material {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("material {origin}: `{field}` = {value} is out of range; allowed {allowed}")]
    OutOfRange { origin: String, field: String, value: f64, allowed: &'static str },
    #[error("unknown material preset `{name}`; presets are: {}", presets::names().join(", "))]
    UnknownPreset { name: String },
    #[error(
        "`{spec}` is neither a material preset ({}) nor a readable file: {error}",
        presets::names().join(", ")
    )]
    Unresolved { spec: String, error: std::io::Error },
    #[error("a `{model}` material has no {term:?} term (only microfacet models do)")]
    NoTerm { model: &'static str, term: Term },
    #[error(
        "a sum's {term:?} term is defined only where its microfacet lobes agree on it; \
         lobes[{first}] and lobes[{other}] differ (evaluate each lobe as a material of its own)"
    )]
    LobesDiffer { term: Term, first: usize, other: usize },
    #[error("material {origin}: `lobes` is empty; a sum needs at least one lobe")]
    NoLobes { origin: String },
}

/// The value of one term at one direction pair ([`Material::term`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TermValue {
    /// One value (dielectric F, and D and G of every microfacet model).
    One(f64),
    /// One value per channel (a conductor's F).
    Rgb([f64; 3]),
}

impl TermValue {
    /// The values as a slice (length 1 or 3).
    pub fn as_slice(&self) -> &[f64] {
        match self {
            TermValue::One(v) => std::slice::from_ref(v),
            TermValue::Rgb(v) => v,
        }
    }
}

/// Top-level document holding a material under `material` (other keys ignored).
#[derive(Deserialize)]
struct Document {
    material: Material,
}

type Range = (f64, f64, bool, &'static str); // (lo, hi, lo inclusive, text)
const UNIT: Range = (0.0, 1.0, true, "[0, 1]");
const WEIGHT: Range = (0.0, 100.0, true, "[0, 100]");
const ROUGHNESS: Range = (1e-3, 1.0, true, "[0.001, 1]");
const INDEX: Range = (0.0, 10.0, false, "(0, 10]");
const EXTINCTION: Range = (0.0, 100.0, true, "[0, 100]");
const TANGENT: Range = (-360.0, 360.0, true, "a finite angle in [-360, 360] degrees");

impl Material {
    /// Parses TOML (bare material or a document with a `material` key) and validates it.
    pub fn from_toml_str(s: &str) -> Result<Self, MaterialError> {
        Self::from_toml_with_origin(s, "(TOML text)")
    }

    /// Parses JSON (bare material or a document with a `material` key) and validates it.
    pub fn from_json_str(s: &str) -> Result<Self, MaterialError> {
        Self::from_json_with_origin(s, "(JSON text)")
    }

    /// Reads a material file: JSON if the name ends in `.json` (or, with another extension,
    /// the text starts with `{`), else TOML. Errors name the file.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, MaterialError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|error| MaterialError::Io { path: path.to_path_buf(), error })?;
        let origin = path.display().to_string();
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        let json = match ext.as_deref() {
            Some("json") => true,
            Some("toml") => false,
            _ => text.trim_start().starts_with('{'),
        };
        if json {
            Self::from_json_with_origin(&text, &origin)
        } else {
            Self::from_toml_with_origin(&text, &origin)
        }
    }

    /// A named preset (see [`Material::preset_names`] and the `presets` module docs).
    pub fn preset(name: &str) -> Result<Self, MaterialError> {
        presets::get(name).ok_or_else(|| MaterialError::UnknownPreset { name: name.to_string() })
    }

    /// Names of the presets, in documentation order.
    pub fn preset_names() -> Vec<&'static str> {
        presets::names()
    }

    /// "PRESET|FILE": a preset if `spec` names one, else the material file at that path.
    pub fn resolve(spec: &str) -> Result<Self, MaterialError> {
        if let Some(m) = presets::get(spec) {
            return Ok(m);
        }
        let path = Path::new(spec);
        match std::fs::metadata(path) {
            Ok(_) => Self::from_path(path),
            Err(error) => Err(MaterialError::Unresolved { spec: spec.to_string(), error }),
        }
    }

    /// The `model` key's value.
    pub fn model_name(&self) -> &'static str {
        match self {
            Material::Lambert(_) => "lambert",
            Material::CookTorrance(_) => "cook-torrance",
            Material::Conductor(_) | Material::ConductorAniso(_) => "conductor",
            Material::Sum(_) => "sum",
            Material::CookTorranceAniso(_) => "cook-torrance",
        }
    }

    /// Checks every parameter against its documented range; the error names the first field
    /// out of range (`origin` says where the material came from).
    pub fn validate(&self, origin: &str) -> Result<(), MaterialError> {
        self.validate_in(origin, None)
    }

    /// As [`Material::validate`]; with the source text, the origin also gets the field's line.
    fn validate_in(&self, origin: &str, text: Option<&str>) -> Result<(), MaterialError> {
        self.validate_path(origin, text, "")
    }

    /// Validation of this material as the part `path` (`""`, or `lobes[1].` inside a sum) of
    /// the document.
    fn validate_path(
        &self,
        origin: &str,
        text: Option<&str>,
        path: &str,
    ) -> Result<(), MaterialError> {
        let origin_of = |field: &str| {
            let key = field.rsplit('.').next().unwrap_or(field);
            let key = key.split('[').next().unwrap_or(key);
            match text.and_then(|t| line_of_field(t, field, key)) {
                Some(line) => format!("{origin}, line {line}"),
                None => origin.to_string(),
            }
        };
        let check = |field: &str, value: f64, (lo, hi, lo_incl, text): Range| {
            let above = if lo_incl { value >= lo } else { value > lo };
            if above && value <= hi {
                Ok(())
            } else {
                let field = format!("{path}{field}");
                Err(MaterialError::OutOfRange {
                    origin: origin_of(&field),
                    field,
                    value,
                    allowed: text,
                })
            }
        };
        let rgb = |field: &str, v: &[f64; 3], r: Range| {
            v.iter().enumerate().try_for_each(|(i, &x)| check(&format!("{field}[{i}]"), x, r))
        };
        match self {
            Material::Lambert(l) => rgb("kd", &l.kd, UNIT),
            Material::CookTorrance(c) => {
                rgb("kd", &c.kd, UNIT)?;
                rgb("ks", &c.ks, WEIGHT)?;
                check("roughness", c.roughness, ROUGHNESS)?;
                check("ior", c.ior, INDEX)
            }
            Material::Conductor(c) => {
                rgb("ks", &c.ks, WEIGHT)?;
                check("roughness", c.roughness, ROUGHNESS)?;
                rgb("eta", &c.eta, INDEX)?;
                rgb("k", &c.k, EXTINCTION)
            }
            Material::CookTorranceAniso(c) => {
                rgb("kd", &c.kd, UNIT)?;
                rgb("ks", &c.ks, WEIGHT)?;
                check("roughness[0]", c.roughness[0], ROUGHNESS)?;
                check("roughness[1]", c.roughness[1], ROUGHNESS)?;
                check("tangent_deg", c.tangent_deg, TANGENT)?;
                check("ior", c.ior, INDEX)
            }
            Material::ConductorAniso(c) => {
                rgb("ks", &c.ks, WEIGHT)?;
                check("roughness[0]", c.roughness[0], ROUGHNESS)?;
                check("roughness[1]", c.roughness[1], ROUGHNESS)?;
                check("tangent_deg", c.tangent_deg, TANGENT)?;
                rgb("eta", &c.eta, INDEX)?;
                rgb("k", &c.k, EXTINCTION)
            }
            Material::Sum(s) => {
                if s.lobes.is_empty() {
                    let field = format!("{path}lobes");
                    return Err(MaterialError::NoLobes { origin: origin_of(&field) });
                }
                s.lobes.iter().enumerate().try_for_each(|(i, lobe)| {
                    lobe.validate_path(origin, text, &format!("{path}lobes[{i}]."))
                })
            }
        }
    }

    /// One lecture term at a direction pair (see [`Term`]: D is the raw Beckmann form whatever
    /// the normalization). Pairs at or below the horizon give 0. Lambert has no terms.
    pub fn term(&self, term: Term, wi: DVec3, wo: DVec3) -> Result<TermValue, MaterialError> {
        match self {
            Material::Lambert(_) => Err(MaterialError::NoTerm { model: "lambert", term }),
            Material::CookTorrance(c) => Ok(TermValue::One(c.term(term, wi, wo).unwrap_or(0.0))),
            Material::Conductor(c) => Ok(match term {
                Term::F => TermValue::Rgb(c.term(term, wi, wo).unwrap_or([0.0; 3])),
                _ => TermValue::One(c.term(term, wi, wo).map_or(0.0, |v| v[0])),
            }),
            Material::CookTorranceAniso(c) => {
                Ok(TermValue::One(c.term(term, wi, wo).unwrap_or(0.0)))
            }
            Material::ConductorAniso(c) => Ok(match term {
                Term::F => TermValue::Rgb(c.term(term, wi, wo).unwrap_or([0.0; 3])),
                _ => TermValue::One(c.term(term, wi, wo).map_or(0.0, |v| v[0])),
            }),
            Material::Sum(s) => {
                let mut agreed: Option<(usize, TermValue)> = None;
                for (i, lobe) in s.lobes.iter().enumerate() {
                    let v = match lobe.term(term, wi, wo) {
                        Ok(v) => v,
                        Err(MaterialError::NoTerm { .. }) => continue,
                        Err(e) => return Err(e),
                    };
                    match agreed {
                        None => agreed = Some((i, v)),
                        Some((first, a)) if a != v => {
                            return Err(MaterialError::LobesDiffer { term, first, other: i })
                        }
                        Some(_) => {}
                    }
                }
                agreed.map(|(_, v)| v).ok_or(MaterialError::NoTerm { model: "sum", term })
            }
        }
    }

    /// Column names of [`Material::term`]'s values: `F`, `D` or `G`, or `F_r, F_g, F_b` for a
    /// conductor's F.
    pub fn term_columns(&self, term: Term) -> Result<&'static [&'static str], MaterialError> {
        match (self, term) {
            (Material::Lambert(_), _) => Err(MaterialError::NoTerm { model: "lambert", term }),
            (Material::Sum(s), _) => {
                let mut columns = s
                    .lobes
                    .iter()
                    .enumerate()
                    .filter_map(|(i, l)| l.term_columns(term).ok().map(|c| (i, c)));
                let (first, c) =
                    columns.next().ok_or(MaterialError::NoTerm { model: "sum", term })?;
                match columns.find(|(_, other)| other != &c) {
                    Some((other, _)) => Err(MaterialError::LobesDiffer { term, first, other }),
                    None => Ok(c),
                }
            }
            (Material::Conductor(_) | Material::ConductorAniso(_), Term::F) => {
                Ok(&["F_r", "F_g", "F_b"])
            }
            (_, Term::F) => Ok(&["F"]),
            (_, Term::D) => Ok(&["D"]),
            (_, Term::G) => Ok(&["G"]),
        }
    }

    /// The material as TOML text (what `from_toml_str` reads back).
    pub fn to_toml_string(&self) -> Result<String, MaterialError> {
        toml::to_string(self).map_err(|e| MaterialError::Parse {
            origin: "(serializing)".into(),
            message: e.to_string(),
        })
    }

    fn from_toml_with_origin(s: &str, origin: &str) -> Result<Self, MaterialError> {
        let perr = |e: toml::de::Error| parse_error(s, origin, e.to_string());
        let table: toml::Table = toml::from_str(s).map_err(perr)?;
        let m = if table.contains_key("material") && !table.contains_key("model") {
            toml::from_str::<Document>(s).map_err(perr)?.material
        } else {
            toml::from_str::<Material>(s).map_err(perr)?
        };
        m.validate_in(origin, Some(s))?;
        Ok(m)
    }

    fn from_json_with_origin(s: &str, origin: &str) -> Result<Self, MaterialError> {
        let perr = |e: serde_json::Error| parse_error(s, origin, e.to_string());
        let value: serde_json::Value = serde_json::from_str(s).map_err(perr)?;
        let is_doc = value.get("material").is_some() && value.get("model").is_none();
        let m = if is_doc {
            serde_json::from_str::<Document>(s).map_err(perr)?.material
        } else {
            serde_json::from_str::<Material>(s).map_err(perr)?
        };
        m.validate_in(origin, Some(s))?;
        Ok(m)
    }
}

/// A parse error; an error naming a field (unknown, misplaced, or of the wrong shape: "field
/// `roughness` has 3 entries") also gets the line where it stands (the model-tagged form loses
/// serde's positions).
fn parse_error(text: &str, origin: &str, message: String) -> MaterialError {
    let located = message
        .split_once("field `")
        .and_then(|(_, rest)| rest.split_once('`'))
        .and_then(|(key, _)| line_of_key(text, key));
    let origin = match located {
        Some(line) if !message.contains("line") => format!("{origin}, line {line}"),
        _ => origin.to_string(),
    };
    MaterialError::Parse { origin, message: message.trim_end().to_string() }
}

/// 1-based line of `field` (`roughness`, `kd[1]`, or `lobes[1].roughness` in a sum) whose
/// last key is `key`: for a lobe, the first `key` from that lobe's `model` key on (the i-th
/// `model` key after `lobes`), else the line of that `model` key.
fn line_of_field(text: &str, field: &str, key: &str) -> Option<usize> {
    let Some(rest) = field.strip_prefix("lobes[") else {
        return line_of_key(text, key);
    };
    let lobe: usize = rest.split(']').next()?.parse().ok()?;
    let after = text.find("lobes")? + "lobes".len();
    let starts = key_offsets(&text[after..], "model");
    let start = after + *starts.get(lobe)?;
    let end = starts.get(lobe + 1).map_or(text.len(), |&e| after + e);
    let at = key_offsets(&text[start..end], key).first().map_or(start, |&k| start + k);
    Some(text[..at].matches('\n').count() + 1)
}

/// Byte offsets of `key` used as a key in `text`: not inside a longer word, followed (after an
/// optional closing quote and spaces) by `=` or `:`.
fn key_offsets(text: &str, key: &str) -> Vec<usize> {
    let word = |c: char| c.is_alphanumeric() || c == '_' || c == '-';
    text.match_indices(key)
        .filter(|&(at, _)| {
            let before = text[..at].chars().next_back().is_none_or(|c| !word(c));
            let rest = text[at + key.len()..].trim_start_matches('"').trim_start();
            before && (rest.starts_with('=') || rest.starts_with(':'))
        })
        .map(|(at, _)| at)
        .collect()
}

/// 1-based line of the first `key = …` (TOML) or `"key":` (JSON) in `text`.
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    let quoted = format!("\"{key}\"");
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            let rest = l.strip_prefix(key).or_else(|| l.strip_prefix(quoted.as_str()));
            rest.is_some_and(|r| matches!(r.trim_start().chars().next(), Some('=') | Some(':')))
        })
        .map(|i| i + 1)
}

impl Brdf for Material {
    #[inline]
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        match self {
            Material::Lambert(m) => m.eval(wi, wo),
            Material::CookTorrance(m) => m.eval(wi, wo),
            Material::Conductor(m) => m.eval(wi, wo),
            Material::Sum(m) => m.eval(wi, wo),
            Material::CookTorranceAniso(m) => m.eval(wi, wo),
            Material::ConductorAniso(m) => m.eval(wi, wo),
        }
    }

    fn eval_batch(&self, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
        match self {
            Material::Lambert(m) => m.eval_batch(wi, wo, out),
            Material::CookTorrance(m) => m.eval_batch(wi, wo, out),
            Material::Conductor(m) => m.eval_batch(wi, wo, out),
            Material::Sum(m) => m.eval_batch(wi, wo, out),
            Material::CookTorranceAniso(m) => m.eval_batch(wi, wo, out),
            Material::ConductorAniso(m) => m.eval_batch(wi, wo, out),
        }
    }
}

impl From<Lambert> for Material {
    fn from(m: Lambert) -> Self {
        Material::Lambert(m)
    }
}

impl From<CookTorrance> for Material {
    fn from(m: CookTorrance) -> Self {
        Material::CookTorrance(m)
    }
}

impl From<Sum> for Material {
    fn from(m: Sum) -> Self {
        Material::Sum(m)
    }
}

impl From<Conductor> for Material {
    fn from(m: Conductor) -> Self {
        Material::Conductor(m)
    }
}

impl From<AnisoCookTorrance> for Material {
    fn from(m: AnisoCookTorrance) -> Self {
        Material::CookTorranceAniso(m)
    }
}

impl From<AnisoConductor> for Material {
    fn from(m: AnisoConductor) -> Self {
        Material::ConductorAniso(m)
    }
}
