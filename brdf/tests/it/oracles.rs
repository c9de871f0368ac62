//! Every value of ../shared/reference/brdf-oracles.md (computed from the closed forms outside
//! this code) against the crate's terms and models.
//!
//! Tolerance: 1e-9 relative, except where the reference prints fewer digits than that — then
//! half a unit of its last printed digit (the reference's own precision; computed from the
//! printed text by `tol`, never typed by hand). The rows printed that coarsely are also checked
//! at 1e-12 relative against 40-digit mpmath evaluations of the same closed forms.

use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::models::specular;
use gonio_brdf::*;
use std::f64::consts::PI;

/// Tolerance for a printed reference value: max(1e-9 relative, ½ unit of the last digit).
fn tol(printed: &str) -> f64 {
    let v: f64 = printed.parse().unwrap();
    let (mantissa, exp) = match printed.split_once('e') {
        Some((m, e)) => (m, e.parse::<i32>().unwrap()),
        None => (printed, 0),
    };
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    (1e-9 * v.abs()).max(0.5 * 10f64.powi(exp - decimals))
}

fn check(what: &str, got: f64, printed: &str) {
    let want: f64 = printed.parse().unwrap();
    let t = tol(printed);
    assert!((got - want).abs() <= t, "{what}: got {got:.15e}, reference {printed} (tol {t:.1e})");
}

fn check_rel(what: &str, got: f64, want: f64, rel: f64) {
    assert!((got - want).abs() <= rel * want.abs(), "{what}: got {got:.17e}, want {want:.17e}");
}

#[test]
fn dielectric_fresnel_n_1_5_table() {
    let rows = [
        (0.0, "0.0400000000"),
        (10.0, "0.0400154850"),
        (30.0, "0.0415226260"),
        (45.0, "0.0502399110"),
        (60.0, "0.0891867128"),
        (70.0, "0.1710425354"),
        (80.0, "0.3877043547"),
        (85.0, "0.6127996453"),
        (89.0, "0.9041849498"),
    ];
    for (deg, want) in rows {
        check(&format!("F({deg}°)"), fresnel(f64::to_radians(deg).cos(), 1.5), want);
    }
    // The Brewster row is labelled atan 1.5 (56.3099° printed is rounded; at 56.3099° exactly
    // F differs by 1.5e-6 relative).
    check("F(Brewster)", fresnel(1.5f64.atan().cos(), 1.5), "0.0739644970");
    // θ = 90°: c = 0 exactly.
    assert_eq!(fresnel(0.0, 1.5), 1.0);
}

#[test]
fn normal_incidence_values() {
    for (n, want) in [
        (1.33, "0.0200593122"),
        (1.6, "0.0532544379"),
        (2.0, "0.1111111111"),
        (2.4, "0.1695501730"),
    ] {
        check(&format!("F(0; n = {n})"), fresnel(1.0, n), want);
        check(&format!("F0({n})"), f0_dielectric(n), want);
    }
}

#[test]
fn schlick_at_80_degrees() {
    let c = 80f64.to_radians().cos();
    check("Schlick(80°, F0 = 0.04)", schlick(c, 0.04), "0.40991");
    check("exact F(80°)", fresnel(c, 1.5), "0.38770");
}

#[test]
fn inside_glass_total_internal_reflection() {
    let n: f64 = 1.0 / 1.5;
    check("critical angle", n.asin().to_degrees(), "41.8103");
    let rows = [
        (20.0, "0.04172852", 0.0417285181906222),
        (40.0, "0.24529120", 0.24529120428691),
        (41.80, "0.89077192", 0.89077192149973),
    ];
    for (deg, printed, mpmath) in rows {
        let got = fresnel(f64::to_radians(deg).cos(), n);
        check(&format!("F({deg}°; n = 1/1.5)"), got, printed);
        check_rel(&format!("F({deg}°; n = 1/1.5) vs mpmath"), got, mpmath, 1e-12);
    }
    for tenth in 419..=900 {
        let deg = tenth as f64 * 0.1;
        if deg >= 41.82 {
            assert_eq!(fresnel(deg.to_radians().cos(), n), 1.0, "TIR at {deg}°");
        }
    }
}

#[test]
fn normalized_beckmann_m_0_1() {
    let rows = [
        (0.0, "31.83098862", 31.8309886183791),
        (0.1, "11.86709068", 11.8670906843902),
        (0.2, "0.56656897", 0.566568970627471),
        (0.3, "0.00266998", 0.00266997916916363),
    ];
    for (rad, printed, mpmath) in rows {
        let c = f64::cos(rad);
        check(&format!("D_n({rad} rad)"), beckmann_normalized(c, 0.1), printed);
        check_rel(&format!("D_n({rad} rad) vs mpmath"), beckmann_normalized(c, 0.1), mpmath, 1e-12);
        check_rel(&format!("D_raw({rad}) = π·D_n"), beckmann(c, 0.1), PI * mpmath, 1e-12);
    }
    assert_eq!(beckmann(1.0, 0.1), 1.0 / (0.1 * 0.1)); // raw D(0) = 1/m² = 100
    check("raw D(0)", beckmann(1.0, 0.1), "100");
}

/// One row of the lecture Cook–Torrance table.
struct Row {
    ti: f64,
    to: f64,
    po: f64,
    m: f64,
    n: f64,
    nh: &'static str,
    oh: &'static str,
    f: &'static str,
    d: &'static str,
    g: &'static str,
    brdf: &'static str,
}

#[test]
fn lecture_cook_torrance_per_term() {
    let rows = [
        Row {
            ti: 30.0,
            to: 30.0,
            po: 180.0,
            m: 0.2,
            n: 1.5,
            nh: "1",
            oh: "0.866025404",
            f: "4.152262598e-2",
            d: "25",
            g: "1",
            brdf: "4.405687449e-1",
        },
        Row {
            ti: 10.0,
            to: 60.0,
            po: 180.0,
            m: 0.3,
            n: 1.5,
            nh: "0.906307787",
            oh: "0.819152044",
            f: "4.305794476e-2",
            d: "1.470230779",
            g: "1",
            brdf: "4.092300065e-2",
        },
        Row {
            ti: 60.0,
            to: 60.0,
            po: 90.0,
            m: 0.5,
            n: 1.5,
            nh: "0.632455532",
            oh: "0.790569415",
            f: "4.435761287e-2",
            d: "6.196880442e-2",
            g: "0.8",
            brdf: "2.799892706e-3",
        },
        Row {
            ti: 75.0,
            to: 75.0,
            po: 180.0,
            m: 0.3,
            n: 1.5,
            nh: "1",
            oh: "0.258819045",
            f: "2.530605630e-1",
            d: "11.11111111",
            g: "1",
            brdf: "13.36102039",
        },
        Row {
            ti: 30.0,
            to: 30.0,
            po: 180.0,
            m: 0.2,
            n: 2.0,
            nh: "1",
            oh: "0.866025404",
            f: "1.129538084e-1",
            d: "25",
            g: "1",
            brdf: "1.198477130",
        },
    ];
    for r in rows {
        let wi = spherical_to_vec(r.ti.to_radians(), 0.0);
        let wo = spherical_to_vec(r.to.to_radians(), r.po.to_radians());
        let tag = format!("θi {} θo {} φo {} m {} n {}", r.ti, r.to, r.po, r.m, r.n);
        let hv = HalfVector::new(wi, wo).unwrap();
        check(&format!("{tag}: n·h"), hv.cos_h, r.nh);
        check(&format!("{tag}: ωo·h"), hv.c, r.oh);
        let h = (wi + wo).normalize();
        check(&format!("{tag}: ωo·h (direct)"), wo.dot(h), r.oh);
        let ct = CookTorrance {
            kd: [0.0; 3],
            ks: [1.0; 3],
            roughness: r.m,
            ior: r.n,
            normalization: Normalization::Classic,
            diffuse: Diffuse::Lambert,
            fresnel: FresnelKind::Exact,
        };
        check(&format!("{tag}: F"), ct.term(Term::F, wi, wo).unwrap(), r.f);
        check(&format!("{tag}: D"), ct.term(Term::D, wi, wo).unwrap(), r.d);
        check(&format!("{tag}: G"), ct.term(Term::G, wi, wo).unwrap(), r.g);
        for (ch, v) in ct.eval(wi, wo).iter().enumerate() {
            check(&format!("{tag}: f[{ch}]"), *v, r.brdf);
        }
        // Walter is exactly a quarter of classic.
        let walter = CookTorrance { normalization: Normalization::Walter, ..ct.clone() };
        check_rel(
            &format!("{tag}: Walter = classic/4"),
            walter.eval(wi, wo)[0] * 4.0,
            ct.eval(wi, wo)[0],
            1e-15,
        );
    }
}

#[test]
fn normal_incidence_cook_torrance_is_one_over_pi() {
    let ct = CookTorrance {
        kd: [0.0; 3],
        ks: [1.0; 3],
        roughness: 0.2,
        ior: 1.5,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    };
    let z = spherical_to_vec(0.0, 0.0);
    check_rel("f(0, 0)", ct.eval(z, z)[0], 1.0 / PI, 1e-12);
}

/// Directional albedo ∫ f cos θi dωi at θo with F ≡ 1, by quadrature over the half vector
/// (dωi = 4 (ωo·h) dωh): Simpson's rule in θh (error O(Δθ⁴), so narrow lobes are resolved),
/// the midpoint rule in φh (spectrally accurate for a smooth periodic integrand).
fn albedo_f1(m: f64, normalization: Normalization, theta_o: f64) -> f64 {
    let wo = spherical_to_vec(theta_o, 0.0);
    let (nt, np) = (4000, 256);
    let (dt, dp) = (0.5 * PI / nt as f64, 2.0 * PI / np as f64);
    let mut sum = 0.0;
    for it in 0..=nt {
        let th = it as f64 * dt;
        let weight = if it == 0 || it == nt {
            1.0
        } else if it % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let mut ring = 0.0;
        for ip in 0..np {
            let h = spherical_to_vec(th, (ip as f64 + 0.5) * dp);
            let c = wo.dot(h);
            let wi = 2.0 * c * h - wo;
            if let Some(hv) = HalfVector::new(wi, wo) {
                ring += specular(&hv, m, normalization) * hv.cos_i * 4.0 * c;
            }
        }
        sum += weight * ring * th.sin();
    }
    sum * dt / 3.0 * dp
}

#[test]
fn energy_of_the_two_normalizations() {
    check("lecture albedo m = 0.2", albedo_f1(0.2, Normalization::Classic, 0.0), "4.0");
    check("Walter albedo m = 0.2", albedo_f1(0.2, Normalization::Walter, 0.0), "1.0");
    check("lecture albedo m = 0.5", albedo_f1(0.5, Normalization::Classic, 0.0), "3.57");
    check("Walter albedo m = 0.5", albedo_f1(0.5, Normalization::Walter, 0.0), "0.892");
}

#[test]
fn walter_directional_albedo_at_most_one() {
    for m in [0.05, 0.2, 0.5, 1.0] {
        for theta_o_deg in [0.0, 45.0, 75.0, 89.0] {
            let a = albedo_f1(m, Normalization::Walter, f64::to_radians(theta_o_deg));
            // 1e-9 is the quadrature's own error (Simpson at m = 0.05 overshoots by ~3e-10).
            assert!(a <= 1.0 + 1e-9 && a > 0.0, "Walter albedo {a} at m {m}, θo {theta_o_deg}°");
        }
    }
}
