//! `Material` files: TOML and JSON, the fit document form, presets and "PRESET|FILE"
//! resolution, and errors that name the field and its allowed range.

use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::*;
use std::f64::consts::PI;

const DESIGN_EXAMPLE: &str = r#"
model = "cook-torrance"   # or "lambert", later "conductor", "ward"
kd = [0.20, 0.08, 0.05]   # diffuse albedo, RGB
ks = [0.60, 0.60, 0.60]   # specular weight, RGB
roughness = 0.25          # Beckmann m
ior = 1.5                 # real index for the dielectric Fresnel
normalization = "classic" # or "walter"
diffuse = "lambert"       # or "fresnel-weighted"
"#;

fn err_text(r: Result<Material, MaterialError>) -> String {
    r.expect_err("should be an error").to_string()
}

#[test]
fn the_design_example_parses() {
    let m = Material::from_toml_str(DESIGN_EXAMPLE).unwrap();
    let Material::CookTorrance(ct) = &m else { panic!("{m:?}") };
    assert_eq!(ct.kd, [0.20, 0.08, 0.05]);
    assert_eq!(ct.roughness, 0.25);
    assert_eq!(ct.normalization, Normalization::Classic);
    assert_eq!(ct.diffuse, Diffuse::Lambert);
    assert_eq!(ct.fresnel, FresnelKind::Exact);
    // Integers are fine where floats are expected.
    let m = Material::from_toml_str("model = \"lambert\"\nkd = [1, 0, 0.5]").unwrap();
    assert_eq!(m, Material::from(Lambert { kd: [1.0, 0.0, 0.5] }));
}

#[test]
fn presets_round_trip_through_toml_and_json() {
    let names = Material::preset_names();
    for required in ["white-reference", "red-plastic", "glossy-black", "gold"] {
        assert!(names.contains(&required), "{required}");
    }
    for name in names {
        let m = Material::preset(name).unwrap();
        m.validate(name).unwrap();
        let toml = m.to_toml_string().unwrap();
        assert_eq!(Material::from_toml_str(&toml).unwrap(), m, "{name}: {toml}");
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(Material::from_json_str(&json).unwrap(), m, "{name}: {json}");
        assert_eq!(Material::resolve(name).unwrap(), m);
    }
    let w = Material::preset("white-reference").unwrap();
    let z = spherical_to_vec(0.2, 0.0);
    assert_eq!(w.eval(z, z), [0.99 / PI; 3]);
    assert_eq!(w.model_name(), "lambert");
    assert_eq!(Material::preset("gold").unwrap().model_name(), "conductor");
}

#[test]
fn unknown_fields_and_models_are_named() {
    let e =
        err_text(Material::from_toml_str("model = \"lambert\"\nkd = [0.5, 0.5, 0.5]\ngloss = 3"));
    assert!(e.contains("gloss") && e.contains("line 3"), "{e}");
    let e = err_text(Material::from_json_str(
        r#"{"model": "cook-torrance", "kd": [0,0,0], "ks": [1,1,1], "roughness": 0.2, "ior": 1.5, "roughnes": 0.1}"#,
    ));
    assert!(e.contains("roughnes"), "{e}");
    let e = err_text(Material::from_toml_str("model = \"ward\"\nkd = [0.5, 0.5, 0.5]"));
    assert!(e.contains("ward") && e.contains("cook-torrance"), "{e}");
    let e = err_text(Material::from_toml_str("kd = [0.5, 0.5, 0.5]"));
    assert!(e.contains("model"), "{e}");
    let e = err_text(Material::from_toml_str(
        "model = \"cook-torrance\"\nkd = [0.5, 0.5, 0.5]\nks = [1,1,1]\nior = 1.5",
    ));
    assert!(e.contains("roughness"), "missing field named: {e}");
    let e = err_text(Material::from_toml_str(&DESIGN_EXAMPLE.replace("\"classic\"", "\"pbrt\"")));
    assert!(e.contains("pbrt") && e.contains("walter"), "{e}");
}

#[test]
fn out_of_range_values_name_field_and_range() {
    let cases = [
        ("roughness = 0.25", "roughness = 5", "roughness", "[0.001, 1]"),
        ("roughness = 0.25", "roughness = 0.0001", "roughness", "[0.001, 1]"),
        ("ior = 1.5", "ior = 0", "ior", "(0, 10]"),
        ("ior = 1.5", "ior = 11", "ior", "(0, 10]"),
        ("kd = [0.20, 0.08, 0.05]", "kd = [0.2, 1.5, 0.05]", "kd[1]", "[0, 1]"),
        ("ks = [0.60, 0.60, 0.60]", "ks = [0.6, 0.6, -1]", "ks[2]", "[0, 100]"),
    ];
    for (from, to, field, range) in cases {
        let text = DESIGN_EXAMPLE.replace(from, to);
        let e = err_text(Material::from_toml_str(&text));
        assert!(e.contains(&format!("`{field}`")) && e.contains(range), "{to}: {e}");
    }
    let e = err_text(Material::from_json_str(
        r#"{"model": "conductor", "roughness": 0.2, "eta": [0.2, 0.4, 1.4], "k": [3, 2, -0.5]}"#,
    ));
    assert!(e.contains("`k[2]`") && e.contains("[0, 100]"), "{e}");
    let e = err_text(Material::from_json_str(r#"{"model": "lambert", "kd": [0.5, NaN, 0.5]}"#));
    assert!(!e.is_empty());
}

#[test]
fn fit_documents_and_files() {
    let dir = std::env::temp_dir().join(format!("gonio-brdf-material-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fit = r#"{"material": {"model": "lambert", "kd": [0.9, 0.9, 0.9]},
                  "fit": {"model": "lambert", "chi2_reduced": 1.02, "anything": [1, 2]}}"#;
    let want = Material::from(Lambert { kd: [0.9; 3] });
    assert_eq!(Material::from_json_str(fit).unwrap(), want);
    let p = dir.join("fit.json");
    std::fs::write(&p, fit).unwrap();
    assert_eq!(Material::from_path(&p).unwrap(), want);
    assert_eq!(Material::resolve(p.to_str().unwrap()).unwrap(), want);
    let t = dir.join("m.toml");
    std::fs::write(&t, "[material]\nmodel = \"lambert\"\nkd = [0.9, 0.9, 0.9]\n[fit]\nx = 1\n")
        .unwrap();
    assert_eq!(Material::from_path(&t).unwrap(), want);
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "model = \"lambert\"\nkd = [0.9, 0.9, 2.0]\n").unwrap();
    let e = Material::from_path(&bad).unwrap_err().to_string();
    assert!(e.contains("bad.toml, line 2") && e.contains("kd[2]") && e.contains("[0, 1]"), "{e}");
    let e = Material::resolve("no-such-preset-or-file").unwrap_err().to_string();
    assert!(e.contains("no-such-preset-or-file") && e.contains("red-plastic"), "{e}");
    let e = Material::preset("plastic").unwrap_err().to_string();
    assert!(e.contains("white-reference"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn terms_of_a_material() {
    let wi = spherical_to_vec(30f64.to_radians(), 0.0);
    let wo = spherical_to_vec(30f64.to_radians(), PI);
    let rp = Material::preset("red-plastic").unwrap(); // m = 0.2, n = 1.5
    assert_eq!(rp.term_columns(Term::D).unwrap(), &["D"]);
    let d = rp.term(Term::D, wi, wo).unwrap();
    assert!((d.as_slice()[0] - 25.0).abs() < 1e-9);
    let f = rp.term(Term::F, wi, wo).unwrap();
    assert!((f.as_slice()[0] - 4.152262598e-2).abs() < 1e-11);
    let gold = Material::preset("gold").unwrap();
    assert_eq!(gold.term_columns(Term::F).unwrap(), &["F_r", "F_g", "F_b"]);
    assert_eq!(gold.term(Term::F, wi, wo).unwrap().as_slice().len(), 3);
    assert_eq!(gold.term(Term::G, wi, wo).unwrap(), TermValue::One(1.0));
    let w = Material::preset("white-reference").unwrap();
    assert!(w.term(Term::F, wi, wo).unwrap_err().to_string().contains("lambert"));
    // Below the horizon every term is 0.
    assert_eq!(rp.term(Term::G, wi, -wo).unwrap(), TermValue::One(0.0));
}
