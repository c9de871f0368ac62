//! The anisotropic Beckmann models against independent truth: the closed forms of D along the
//! tangent and the bitangent, ∫ D (n·h) dω_h = π by quadrature, the reduction to the isotropic
//! models at m_x = m_y (to 1e-12), reciprocity, the Walter lobe's albedo ≤ 1, the symmetries of
//! the tangent (rotation, period 180°, the swap m_x ↔ m_y with τ + 90°), no NaN at the edges,
//! the batch kernel against `eval`, and the material files with their errors. (Pairs: θ to
//! 100°, a tenth below the horizon, `batch::pairs`.)

use glam::DVec3;
use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::microfacet::HalfVector;
use gonio_brdf::models::specular_with;
use gonio_brdf::*;
use proptest::prelude::*;

use crate::batch::{dir, pairs};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

fn aniso_ct(m: [f64; 2], tangent_deg: f64) -> AnisoCookTorrance {
    AnisoCookTorrance {
        kd: [0.3, 0.2, 0.1],
        ks: [0.6, 0.5, 0.4],
        roughness: m,
        tangent_deg,
        ior: 1.5,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
}

fn iso_ct(a: &AnisoCookTorrance) -> CookTorrance {
    CookTorrance {
        kd: a.kd,
        ks: a.ks,
        roughness: a.roughness[0],
        ior: a.ior,
        normalization: a.normalization,
        diffuse: a.diffuse,
        fresnel: a.fresnel,
    }
}

fn aluminium(m: [f64; 2], tangent_deg: f64) -> AnisoConductor {
    let Material::ConductorAniso(c) = Material::preset("brushed-aluminium").unwrap() else {
        panic!("brushed-aluminium is an anisotropic conductor")
    };
    AnisoConductor { roughness: m, tangent_deg, ..c }
}

/// The pair whose half vector is `h`: ωi at 25° from h in the plane of h and z (or x), ωo its
/// mirror about h.
fn pair_with_half(h: DVec3) -> (DVec3, DVec3) {
    let side = h.cross(DVec3::Y).try_normalize().unwrap_or(DVec3::X);
    let (s, c) = 0.2f64.sin_cos();
    let wi = (h * c + side * s).normalize();
    (wi, (2.0 * wi.dot(h) * h - wi).normalize())
}

fn rot_z(v: DVec3, a: f64) -> DVec3 {
    let (s, c) = a.sin_cos();
    DVec3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) || a == b
}

#[test]
fn d_has_the_closed_forms_along_the_tangent_and_the_bitangent() {
    let (mx, my, tau) = (0.08, 0.3, 30.0f64);
    let m = Material::from(aniso_ct([mx, my], tau));
    for theta_deg in [0.0, 5.0, 12.0, 25.0, 40.0] {
        let th = f64::to_radians(theta_deg);
        let t2 = th.tan().powi(2);
        let c4 = th.cos().powi(4);
        let cases = [
            (0.0, (-t2 / (mx * mx)).exp() / (mx * my * c4)),
            (90.0, (-t2 / (my * my)).exp() / (mx * my * c4)),
            (180.0, (-t2 / (mx * mx)).exp() / (mx * my * c4)),
            (45.0, (-t2 * 0.5 * (1.0 / (mx * mx) + 1.0 / (my * my))).exp() / (mx * my * c4)),
        ];
        for (phi_from_tangent, want) in cases {
            let h = spherical_to_vec(th, f64::to_radians(tau + phi_from_tangent));
            let (wi, wo) = pair_with_half(h);
            let TermValue::One(d) = m.term(Term::D, wi, wo).unwrap() else { panic!() };
            assert!(
                close(d, want, 1e-12),
                "θh {theta_deg}° φ {phi_from_tangent}°: D {d:e} vs closed form {want:e}"
            );
        }
    }
    // D(1) = 1/(m_x m_y).
    assert!(close(beckmann_aniso(1.0, (0.3, 0.7), mx, my), 1.0 / (mx * my), 1e-15));
}

/// ∫ D (n·h) dω_h over the hemisphere by the midpoint rule in (θ, φ): π for the raw form.
#[test]
fn d_integrates_to_pi() {
    for (m, tau) in [([0.1, 0.3], 30.0f64), ([0.3, 0.1], -70.0), ([0.5, 0.5], 0.0)] {
        let t = Tangent::from_deg(tau);
        let (nt, np) = (3000, 720);
        let mut sum = 0.0;
        for i in 0..nt {
            let th = (i as f64 + 0.5) / nt as f64 * FRAC_PI_2;
            let (st, ct) = th.sin_cos();
            for j in 0..np {
                let h = spherical_to_vec(th, (j as f64 + 0.5) / np as f64 * TAU);
                let (ht, hb) = t.project(h);
                let r2 = ht * ht + hb * hb;
                sum += beckmann_aniso(ct, (ht * ht / r2, hb * hb / r2), m[0], m[1]) * ct * st;
            }
        }
        let integral = sum * (FRAC_PI_2 / nt as f64) * (TAU / np as f64);
        assert!((integral - PI).abs() < 1e-6 * PI, "m {m:?}: ∫ D cos dω = {integral}, want π");
    }
}

#[test]
fn equal_roughnesses_reduce_to_the_isotropic_models() {
    let (wi, wo) = pairs(3000, 7);
    for m in [1e-3, 0.01, 0.05, 0.2, 0.6, 1.0] {
        for tau in [0.0, 37.0, -120.0] {
            for normalization in [Normalization::Classic, Normalization::Walter] {
                let a = AnisoCookTorrance {
                    normalization,
                    diffuse: Diffuse::FresnelWeighted,
                    ..aniso_ct([m, m], tau)
                };
                let i = iso_ct(&a);
                let ac = aluminium([m, m], tau);
                let ic = Conductor {
                    ks: ac.ks,
                    roughness: m,
                    eta: ac.eta,
                    k: ac.k,
                    normalization,
                    fresnel: ac.fresnel,
                };
                let ac = AnisoConductor { normalization, ..ac };
                let (mut ab, mut ib) = (vec![[0.0; 3]; wi.len()], vec![[0.0; 3]; wi.len()]);
                a.eval_batch(&wi, &wo, &mut ab);
                i.eval_batch(&wi, &wo, &mut ib);
                for j in 0..wi.len() {
                    let (x, y) = (a.eval(wi[j], wo[j]), i.eval(wi[j], wo[j]));
                    let (p, q) = (ac.eval(wi[j], wo[j]), ic.eval(wi[j], wo[j]));
                    for ch in 0..3 {
                        assert!(close(x[ch], y[ch], 1e-12), "m {m} τ {tau}: {x:?} vs {y:?}");
                        assert!(close(p[ch], q[ch], 1e-12), "m {m} τ {tau}: {p:?} vs {q:?}");
                        assert!(close(ab[j][ch], ib[j][ch], 1e-12), "batch m {m} τ {tau}");
                    }
                    for term in [Term::D, Term::G, Term::F] {
                        let (u, v) = (a.term(term, wi[j], wo[j]), i.term(term, wi[j], wo[j]));
                        assert_eq!(u.is_some(), v.is_some());
                        if let (Some(u), Some(v)) = (u, v) {
                            assert!(close(u, v, 1e-12), "{term:?}: {u:e} vs {v:e}");
                            if term == Term::G {
                                assert_eq!(u, v, "G is today's G exactly");
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn the_tangent_turns_with_the_sample_and_has_period_180_degrees() {
    let (wi, wo) = pairs(500, 11);
    let base = Material::preset("brushed-aluminium").unwrap();
    let Material::ConductorAniso(c) = &base else { panic!() };
    for delta in [17.0f64, 90.0, -145.0] {
        let turned = AnisoConductor { tangent_deg: c.tangent_deg + delta, ..c.clone() };
        let d = delta.to_radians();
        for j in 0..wi.len() {
            // The same surface turned by δ about the normal, seen from directions turned by δ.
            let (x, y) = (c.eval(wi[j], wo[j]), turned.eval(rot_z(wi[j], d), rot_z(wo[j], d)));
            for ch in 0..3 {
                assert!(close(x[ch], y[ch], 1e-9), "δ {delta}: {x:?} vs {y:?}");
            }
        }
    }
    let (a, b) = (aniso_ct([0.1, 0.3], 20.0), aniso_ct([0.1, 0.3], 200.0));
    let swapped = aniso_ct([0.3, 0.1], 110.0);
    for j in 0..wi.len() {
        let (x, y, z) = (a.eval(wi[j], wo[j]), b.eval(wi[j], wo[j]), swapped.eval(wi[j], wo[j]));
        for ch in 0..3 {
            assert!(close(x[ch], y[ch], 1e-9), "τ and τ + 180°: {x:?} vs {y:?}");
            assert!(close(x[ch], z[ch], 1e-9), "(m_x, m_y, τ) vs (m_y, m_x, τ + 90°)");
        }
    }
    // And it is anisotropic: the streak across the brushing is much wider than along it.
    let h_across = spherical_to_vec(0.3, FRAC_PI_2);
    let h_along = spherical_to_vec(0.3, 0.0);
    let (p, q) = (pair_with_half(h_across), pair_with_half(h_along));
    assert!(base.eval(p.0, p.1)[0] > 1e3 * base.eval(q.0, q.1)[0]);
}

#[test]
fn reciprocal_finite_and_zero_below_the_horizon_at_the_edges() {
    let (wi, wo) = pairs(2000, 3);
    let grazing = [spherical_to_vec(89.999f64.to_radians(), 0.3), spherical_to_vec(0.0, 0.0)];
    for m in [[1e-3, 1.0], [1.0, 1e-3], [1e-3, 1e-3], [1.0, 1.0], [0.05, 0.35]] {
        for tau in [0.0, 45.0, -360.0, 360.0] {
            let ms: [Material; 2] = [aniso_ct(m, tau).into(), aluminium(m, tau).into()];
            for mat in &ms {
                let mut out = vec![[0.0; 3]; wi.len()];
                mat.eval_batch(&wi, &wo, &mut out);
                for j in 0..wi.len() {
                    let (f, r) = (mat.eval(wi[j], wo[j]), mat.eval(wo[j], wi[j]));
                    assert_eq!(f, r, "reciprocity at {:?} {:?}", wi[j], wo[j]);
                    let mut b = [[0.0; 3]; 1];
                    mat.eval_batch(&[wo[j]], &[wi[j]], &mut b);
                    assert_eq!(b[0], out[j], "batch reciprocity");
                    let below = wi[j].z <= HORIZON_COS || wo[j].z <= HORIZON_COS;
                    for v in f {
                        assert!(v.is_finite() && v >= 0.0, "{v} for {mat:?}");
                        if below {
                            assert_eq!(v, 0.0);
                        }
                    }
                }
                for &a in &grazing {
                    for &b in &grazing {
                        assert!(mat.eval(a, b).iter().all(|v| v.is_finite() && *v >= 0.0));
                    }
                    assert_eq!(mat.eval(a, -a), [0.0; 3], "ωi = −ωo");
                }
            }
        }
    }
}

/// With F ≡ 1 the Walter lobe's directional albedo ∫ f_s cos θi dωi is at most 1 (single
/// scattering loses energy) — and well above 0.5 for moderate roughness.
#[test]
fn walter_lobe_albedo_is_at_most_one() {
    for (m, tau) in [([0.1, 0.4], 0.0f64), ([0.4, 0.1], 30.0), ([0.2, 0.2], 0.0)] {
        let t = Tangent::from_deg(tau);
        for (theta_o, phi_o) in [(0.0f64, 0.0f64), (30.0, 0.0), (60.0, 90.0), (60.0, 45.0)] {
            let wo = spherical_to_vec(theta_o.to_radians(), phi_o.to_radians());
            let (nt, np) = (600, 360);
            let mut sum = 0.0;
            for i in 0..nt {
                let th = (i as f64 + 0.5) / nt as f64 * FRAC_PI_2;
                for j in 0..np {
                    let wi = spherical_to_vec(th, (j as f64 + 0.5) / np as f64 * TAU);
                    let Some(hv) = HalfVector::new(wi, wo) else { continue };
                    let d = beckmann_aniso(hv.cos_h, t.phi_h(wi, wo), m[0], m[1]);
                    sum += specular_with(&hv, d, Normalization::Walter) * wi.z * th.sin();
                }
            }
            let albedo = sum * (FRAC_PI_2 / nt as f64) * (TAU / np as f64);
            assert!(albedo <= 1.0 + 1e-3 && albedo > 0.5, "m {m:?} θo {theta_o}: {albedo}");
        }
    }
}

fn roughness() -> impl Strategy<Value = f64> {
    prop_oneof![Just(1e-3), Just(1.0), (-3.0..=0.0f64).prop_map(|e| 10f64.powf(e))]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// The batch kernel (the exponent from s = ωi + ωo, no cancellation) against `eval` (the
    /// scalar form (cos² − 1)/cos²·w, whose absolute rounding is ~ε/m²): 1e-12 relative plus
    /// 4ε/min(m)², as the isotropic kernel's test allows; Fresnel near TIR is not exercised
    /// (n = 1.5 and a conductor).
    #[test]
    fn batch_equals_scalar(
        mx in roughness(), my in roughness(), tau in -360.0..=360.0f64, walter: bool,
        pairs in prop::collection::vec((dir(), dir()), 1..100),
    ) {
        let (wi, wo): (Vec<DVec3>, Vec<DVec3>) = pairs.into_iter().unzip();
        let normalization = if walter { Normalization::Walter } else { Normalization::Classic };
        let ms: [Material; 2] = [
            AnisoCookTorrance { normalization, ..aniso_ct([mx, my], tau) }.into(),
            AnisoConductor { normalization, ..aluminium([mx, my], tau) }.into(),
        ];
        let m_min = mx.min(my);
        for m in &ms {
            let mut out = vec![[f64::NAN; 3]; wi.len()];
            m.eval_batch(&wi, &wo, &mut out);
            for j in 0..wi.len() {
                let want = m.eval(wi[j], wo[j]);
                for ch in 0..3 {
                    let (g, w) = (out[j][ch], want[ch]);
                    let tol = (1e-12 + 4.0 * f64::EPSILON / (m_min * m_min)) * w.abs();
                    prop_assert!((g - w).abs() <= tol || (g == 0.0 && w == 0.0),
                        "pair {j} ch {ch}: batch {g:e} vs eval {w:e} for {m:?}");
                }
            }
        }
    }
}

#[test]
fn anisotropic_material_files_read_and_round_trip() {
    let text = "model = \"conductor\"\nroughness = [0.05, 0.35]\ntangent_deg = 30.0\n\
                eta = [1.47, 0.96, 0.62]\nk = [7.79, 6.69, 5.47]\n";
    let m = Material::from_toml_str(text).unwrap();
    let Material::ConductorAniso(c) = &m else { panic!("{m:?}") };
    assert_eq!((c.roughness, c.tangent_deg, c.ks), ([0.05, 0.35], 30.0, [1.0; 3]));
    assert_eq!(m.model_name(), "conductor");
    // No tangent: 0°.
    let m2 = Material::from_toml_str(&text.replace("tangent_deg = 30.0\n", "")).unwrap();
    let Material::ConductorAniso(c2) = &m2 else { panic!() };
    assert_eq!(c2.tangent_deg, 0.0);
    // JSON too, and a scalar roughness stays isotropic.
    let json = r#"{"model": "cook-torrance", "kd": [0.3, 0.2, 0.1], "ks": [0.5, 0.5, 0.5],
                   "roughness": [0.1, 0.3], "tangent_deg": -15, "ior": 1.5}"#;
    let Material::CookTorranceAniso(a) = Material::from_json_str(json).unwrap() else { panic!() };
    assert_eq!((a.roughness, a.tangent_deg), ([0.1, 0.3], -15.0));
    let iso = Material::from_json_str(&json.replace("[0.1, 0.3], \"tangent_deg\": -15", "0.2"));
    assert!(matches!(iso, Ok(Material::CookTorrance(_))), "{iso:?}");
    for name in ["brushed-aluminium", "satin-plastic"] {
        let m = Material::preset(name).unwrap();
        let toml = m.to_toml_string().unwrap();
        assert!(toml.contains("roughness = [") && toml.contains("tangent_deg"), "{toml}");
        assert_eq!(Material::from_toml_str(&toml).unwrap(), m, "{toml}");
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(Material::from_json_str(&json).unwrap(), m, "{json}");
    }
    // An isotropic material's file has no tangent key, as before.
    let red = Material::preset("red-plastic").unwrap().to_toml_string().unwrap();
    assert!(red.contains("roughness = 0.2") && !red.contains("tangent"), "{red}");
}

#[test]
fn bad_anisotropic_input_is_a_clear_error() {
    let base = "model = \"cook-torrance\"\nkd = [0.3, 0.2, 0.1]\nks = [0.5, 0.5, 0.5]\n\
                ior = 1.5\nROUGH\n";
    let err = |rough: &str| {
        Material::from_toml_str(&base.replace("ROUGH", rough)).expect_err(rough).to_string()
    };
    let e = err("roughness = [0.1, 0.2, 0.3]");
    assert!(e.contains("`roughness` has 3 entries") && e.contains("line 5"), "{e}");
    let e = err("roughness = []");
    assert!(e.contains("has 0 entries"), "{e}");
    let e = err("roughness = [0.1, 0.0]");
    assert!(e.contains("`roughness[1]` = 0") && e.contains("[0.001, 1]"), "{e}");
    let e = err("roughness = [-0.1, 0.2]");
    assert!(e.contains("`roughness[0]` = -0.1") && e.contains("line 5"), "{e}");
    for bad in ["nan", "inf", "-inf", "1e9"] {
        let e = err(&format!("roughness = [0.1, 0.2]\ntangent_deg = {bad}"));
        assert!(e.contains("`tangent_deg`") && e.contains("finite") && e.contains("line 6"), "{e}");
    }
    let e = err("roughness = 0.2\ntangent_deg = 10.0");
    assert!(e.contains("`tangent_deg` needs an anisotropic"), "{e}");
    let e = err("roughness = \"rough\"");
    assert!(e.contains("[m_x, m_y]"), "{e}");
}
