//! Sums of lobes (`model = "sum"`): the value is the sum of the lobes' values, reciprocity,
//! the batch path, files (TOML arrays of tables, JSON lists) and their errors naming the lobe
//! and field, and the lecture terms where the lobes agree on them.

use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::*;

fn dirs() -> Vec<(glam::DVec3, glam::DVec3)> {
    let mut v = Vec::new();
    for ti in [0.0f64, 20.0, 45.0, 70.0, 84.0] {
        for to in [0.0f64, 10.0, 40.0, 65.0, 85.0] {
            for po in [0.0f64, 60.0, 150.0, 180.0] {
                let wi = spherical_to_vec(ti.to_radians(), 0.0);
                v.push((wi, spherical_to_vec(to.to_radians(), po.to_radians())));
            }
        }
    }
    v
}

fn two_lobes() -> (Material, Vec<Material>) {
    let m = Material::preset("two-lobe-plastic").unwrap();
    let Material::Sum(s) = &m else { panic!("{m:?}") };
    let lobes = s.lobes.clone();
    (m, lobes)
}

#[test]
fn a_sum_is_the_sum_of_its_lobes() {
    let (m, lobes) = two_lobes();
    assert_eq!(m.model_name(), "sum");
    let (wi, wo): (Vec<_>, Vec<_>) = dirs().into_iter().unzip();
    let mut batch = vec![[0.0; 3]; wi.len()];
    m.eval_batch(&wi, &wo, &mut batch);
    let mut lobe_batch = vec![vec![[0.0; 3]; wi.len()]; lobes.len()];
    for (l, out) in lobes.iter().zip(&mut lobe_batch) {
        l.eval_batch(&wi, &wo, out);
    }
    for (j, (&a, &b)) in wi.iter().zip(&wo).enumerate() {
        let f = m.eval(a, b);
        let parts: Vec<[f64; 3]> = lobes.iter().map(|l| l.eval(a, b)).collect();
        for c in 0..3 {
            let want = parts[0][c] + parts[1][c];
            assert!((f[c] - want).abs() <= 1e-15 * want.abs(), "{f:?} vs {parts:?}");
            let want_batch = lobe_batch[0][j][c] + lobe_batch[1][j][c];
            assert!((batch[j][c] - want_batch).abs() <= 1e-15 * want_batch.abs());
            // The batch kernel against the one-pair path (kernel contract, ~1e-13).
            assert!((batch[j][c] - f[c]).abs() <= 1e-12 * f[c].abs(), "{j}: {batch:?}");
        }
    }
}

#[test]
fn a_sum_is_reciprocal_finite_and_zero_below_the_horizon() {
    let (m, _) = two_lobes();
    for (wi, wo) in dirs() {
        let (a, b) = (m.eval(wi, wo), m.eval(wo, wi));
        for c in 0..3 {
            assert!(a[c].is_finite() && a[c] >= 0.0);
            assert!((a[c] - b[c]).abs() <= 1e-12 * a[c].abs(), "{wi} {wo}: {a:?} vs {b:?}");
        }
        let below = glam::DVec3::new(wo.x, wo.y, -wo.z.max(0.1)).normalize();
        assert_eq!(m.eval(wi, below), [0.0; 3]);
    }
}

const TOML_SUM: &str = r#"
model = "sum"

[[lobes]]
model = "cook-torrance"
kd = [0.3, 0.15, 0.08]
ks = [0.25, 0.25, 0.25]
roughness = 0.08
ior = 1.5

[[lobes]]
model = "cook-torrance"
kd = [0, 0, 0]
ks = [0.5, 0.5, 0.5]
roughness = 0.35
ior = 1.5
"#;

#[test]
fn sum_files_read_as_toml_arrays_of_tables_and_json_lists() {
    let (preset, _) = two_lobes();
    assert_eq!(Material::from_toml_str(TOML_SUM).unwrap(), preset);
    let inline = "model = \"sum\"\nlobes = [\n  { model = \"lambert\", kd = [0.5, 0.5, 0.5] },\n  \
                  { model = \"cook-torrance\", kd = [0, 0, 0], ks = [1, 1, 1], roughness = 0.2, \
                  ior = 1.5 },\n]\n";
    let m = Material::from_toml_str(inline).unwrap();
    let json = serde_json::to_string_pretty(&m).unwrap();
    assert!(json.contains("\"lobes\": ["), "{json}");
    assert_eq!(Material::from_json_str(&json).unwrap(), m);
}

#[test]
fn bad_sum_files_name_the_lobe_and_field() {
    let e = Material::from_toml_str(&TOML_SUM.replace("roughness = 0.35", "roughness = 2"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("lobes[1].roughness") && e.contains("[0.001, 1]"), "{e}");
    assert!(e.contains("line 15"), "the second lobe's roughness line: {e}");
    let e = Material::from_toml_str(&TOML_SUM.replacen("kd = [0.3,", "kd = [1.3,", 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("lobes[0].kd[0]") && e.contains("line 6"), "{e}");
    let e = Material::from_json_str(
        r#"{"model": "sum", "lobes": [{"model": "lambert", "kd": [0.5, 0.5, 0.5]},
            {"model": "lambert", "kd": [0.5, -1, 0.5]}]}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("lobes[1].kd[1]") && e.contains("line 2"), "{e}");
    let e = Material::from_toml_str("model = \"sum\"\nlobes = []\n").unwrap_err().to_string();
    assert!(e.contains("lobes") && e.contains("at least one"), "{e}");
    let e = Material::from_toml_str(&TOML_SUM.replace("ior = 1.5\n\n", "ior = 1.5\ngloss = 1\n\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("gloss"), "{e}");
    let e = Material::from_toml_str("model = \"sum\"\n").unwrap_err().to_string();
    assert!(e.contains("lobes"), "missing lobes named: {e}");
}

#[test]
fn terms_of_a_sum_where_its_lobes_agree() {
    let (m, lobes) = two_lobes();
    let (wi, wo) = (spherical_to_vec(0.5, 0.0), spherical_to_vec(0.4, 3.0));
    // G depends on the directions only, F on the shared n: both defined.
    for t in [Term::G, Term::F] {
        assert_eq!(m.term(t, wi, wo).unwrap(), lobes[0].term(t, wi, wo).unwrap(), "{t:?}");
        let want: &[&str] = if t == Term::F { &["F"] } else { &["G"] };
        assert_eq!(m.term_columns(t).unwrap(), want);
    }
    // D differs by roughness.
    let e = m.term(Term::D, wi, wo).unwrap_err().to_string();
    assert!(e.contains("lobes[0]") && e.contains("lobes[1]"), "{e}");
    // Lambert lobes have no terms and are skipped; a sum of Lambert lobes has none.
    let l = Material::from_toml_str(
        "model = \"sum\"\n[[lobes]]\nmodel = \"lambert\"\nkd = [0.1, 0.1, 0.1]\n",
    )
    .unwrap();
    assert!(l.term(Term::G, wi, wo).is_err() && l.term_columns(Term::G).is_err());
}
