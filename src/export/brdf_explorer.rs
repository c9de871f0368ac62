//! Disney BRDF Explorer analytic `.brdf` files of a fitted material (the format of the
//! `brdfs/*.brdf` files shipped with BRDF Explorer: `analytic`, a `::begin parameters` block of
//! `float name min max default` lines, and a `::begin shader` block defining GLSL
//! `vec3 BRDF(vec3 L, vec3 V, vec3 N, vec3 X, vec3 Y)`): the lecture's Cook–Torrance — exact
//! dielectric or conductor Fresnel, raw Beckmann D, V-cavity G, classic or Walter normalization
//! — with the fitted values as the defaults. Owns the text only.

use gonio_brdf::{Diffuse, Material, Normalization};

/// One `float name min max default` line.
fn param(name: &str, min: f64, max: f64, default: f64) -> String {
    format!("float {name} {min:?} {max:?} {default:?}\n")
}

const TERMS: &str = "\
const float PI = 3.14159265358979323846;

// Beckmann D, the lecture's raw form: exp(-tan^2/m^2) / (m^2 cos^4)
float beckmannD(float nh, float m) {
    if (nh <= 0.0) return 0.0;
    float c2 = nh * nh;
    return exp((c2 - 1.0) / (c2 * m * m)) / (m * m * c2 * c2);
}

// V-cavity G = min(1, 2(n.h)(n.v)/(v.h), 2(n.h)(n.l)/(v.h))
float vcavityG(float nh, float nl, float nv, float vh) {
    if (vh <= 0.0) return 0.0;
    return max(0.0, min(1.0, min(2.0 * nh * nv / vh, 2.0 * nh * nl / vh)));
}

// Exact unpolarized dielectric Fresnel (the lecture's formula)
float fresnelDielectric(float c, float n) {
    float g2 = n * n + c * c - 1.0;
    if (g2 < 0.0) return 1.0;
    float g = sqrt(g2);
    float a = (g - c) / (g + c);
    float b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    return 0.5 * a * a * (1.0 + b * b);
}

// Exact unpolarized conductor Fresnel for n + ik
float fresnelConductor(float c, float n, float k) {
    float c2 = c * c, s2 = 1.0 - c2, n2 = n * n, k2 = k * k;
    float t0 = n2 - k2 - s2;
    float a2b2 = sqrt(t0 * t0 + 4.0 * n2 * k2);
    float t1 = a2b2 + c2;
    float a = sqrt(max(0.5 * (a2b2 + t0), 0.0));
    float t2 = 2.0 * a * c;
    float rs = (t1 - t2) / (t1 + t2);
    float t3 = c2 * a2b2 + s2 * s2;
    float t4 = t2 * s2;
    float rp = rs * (t3 - t4) / (t3 + t4);
    return 0.5 * (rp + rs);
}
";

/// The `.brdf` text of a material (Lambert: kd/π); a sum of lobes is refused (the parameters
/// block holds one lobe's names), naming what to do.
pub fn brdf_text(material: &Material) -> Result<String, String> {
    let mut params = String::new();
    let norm = |n: Normalization| match n {
        Normalization::Classic => "(1.0 / PI)",
        Normalization::Walter => "(0.25 / PI)",
    };
    let body = match material {
        Material::Lambert(l) => {
            for (c, v) in ["kd_r", "kd_g", "kd_b"].iter().zip(l.kd) {
                params += &param(c, 0.0, 1.0, v);
            }
            "    if (dot(N, L) <= 0.0 || dot(N, V) <= 0.0) return vec3(0.0);\n    \
                    return vec3(kd_r, kd_g, kd_b) / PI;\n"
                .to_string()
        }
        Material::CookTorrance(ct) => {
            for (c, v) in ["kd_r", "kd_g", "kd_b"].iter().zip(ct.kd) {
                params += &param(c, 0.0, 1.0, v);
            }
            params += &param("ks", 0.0, ct.ks[0].max(1.0) * 4.0, ct.ks[0]);
            params += &param("m", 0.001, 1.0, ct.roughness);
            params += &param("ior", 1.0, 3.0, ct.ior);
            let diff = match ct.diffuse {
                Diffuse::Lambert => "1.0",
                Diffuse::FresnelWeighted => "(1.0 - F)",
            };
            format!(
                "    float nl = dot(N, L), nv = dot(N, V);\n    if (nl <= 0.0 || nv <= 0.0) return vec3(0.0);\n    \
                 vec3 H = normalize(L + V);\n    float nh = dot(N, H), vh = dot(V, H);\n    \
                 float F = fresnelDielectric(vh, ior);\n    \
                 float spec = {} * F * beckmannD(nh, m) * vcavityG(nh, nl, nv, vh) / (nl * nv);\n    \
                 return vec3(kd_r, kd_g, kd_b) * ({diff} / PI) + vec3(ks * spec);\n",
                norm(ct.normalization)
            )
        }
        Material::CookTorranceAniso(_) | Material::ConductorAniso(_) => {
            return Err("an anisotropic material has no BRDF Explorer form here: the export \
                        writes the isotropic Cook-Torrance shaders only"
                .into())
        }
        Material::Sum(_) => {
            return Err("a sum of lobes has no one-lobe BRDF Explorer form: fit one lobe \
                        (`gonio fit --model cook-torrance`) for this export"
                .into())
        }
        Material::Conductor(cd) => {
            for (c, v) in ["ks_r", "ks_g", "ks_b"].iter().zip(cd.ks) {
                params += &param(c, 0.0, v.max(1.0) * 4.0, v);
            }
            params += &param("m", 0.001, 1.0, cd.roughness);
            for (c, v) in ["eta_r", "eta_g", "eta_b"].iter().zip(cd.eta) {
                params += &param(c, 0.01, 10.0, v);
            }
            for (c, v) in ["k_r", "k_g", "k_b"].iter().zip(cd.k) {
                params += &param(c, 0.0, 10.0, v);
            }
            format!(
                "    float nl = dot(N, L), nv = dot(N, V);\n    if (nl <= 0.0 || nv <= 0.0) return vec3(0.0);\n    \
                 vec3 H = normalize(L + V);\n    float nh = dot(N, H), vh = dot(V, H);\n    \
                 float s = {} * beckmannD(nh, m) * vcavityG(nh, nl, nv, vh) / (nl * nv);\n    \
                 vec3 F = vec3(fresnelConductor(vh, eta_r, k_r), fresnelConductor(vh, eta_g, k_g), \
                 fresnelConductor(vh, eta_b, k_b));\n    return vec3(ks_r, ks_g, ks_b) * F * s;\n",
                norm(cd.normalization)
            )
        }
    };
    Ok(format!(
        "analytic\n\n# gonio {}: fitted {} material (the lecture's model); defaults are the fit.\n\
         # [type] [name] [min val] [max val] [default val]\n::begin parameters\n{params}::end parameters\n\n\
         ::begin shader\n{TERMS}\nvec3 BRDF(vec3 L, vec3 V, vec3 N, vec3 X, vec3 Y)\n{{\n{body}}}\n::end shader\n",
        env!("CARGO_PKG_VERSION"),
        material.model_name()
    ))
}

/// The defaults of a `.brdf` file's parameters block, by name (what a reader of the file sees).
pub fn parse_defaults(text: &str) -> Result<Vec<(String, f64)>, (usize, String)> {
    let mut inside = false;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let t = line.trim();
        if t == "::begin parameters" {
            inside = true;
        } else if t == "::end parameters" {
            return Ok(out);
        } else if inside && !t.is_empty() && !t.starts_with('#') {
            let f: Vec<&str> = t.split_whitespace().collect();
            let default =
                (f.len() == 5 && f[0] == "float").then(|| f[4].parse::<f64>().ok()).flatten();
            match default {
                Some(d) => out.push((f[1].to_string(), d)),
                None => {
                    return Err((k + 1, format!("`{t}`: expected `float name min max default`")))
                }
            }
        }
    }
    Err((text.lines().count(), "no `::end parameters`".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_fitted_values() {
        let m = Material::preset("red-plastic").unwrap();
        let d = parse_defaults(&brdf_text(&m).unwrap()).unwrap();
        let get = |n: &str| d.iter().find(|(k, _)| k == n).map(|(_, v)| *v).unwrap();
        assert_eq!((get("kd_r"), get("ks"), get("m"), get("ior")), (0.5, 0.5, 0.2, 1.5));
        let g = Material::preset("gold").unwrap();
        let t = brdf_text(&g).unwrap();
        assert!(t.contains("vec3 BRDF(vec3 L, vec3 V, vec3 N, vec3 X, vec3 Y)"));
        assert_eq!(parse_defaults(&t).unwrap().iter().find(|(k, _)| k == "k_r").unwrap().1, 3.697);
        let two = Material::preset("two-lobe-plastic").unwrap();
        assert!(brdf_text(&two).unwrap_err().contains("one lobe"));
    }
}
