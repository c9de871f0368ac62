//! The patch forward model (`gonio_brdf::patch`) against a brute-force sum over a fine grid of
//! patch pixels written out here from the geometry itself (light a point source, irradiance
//! cos θ/r², camera pinhole, white-reference normalization), for the mean estimator: sharp
//! (m 0.05) and matte (m 0.45) lobes at normal and grazing poses, to the tolerance the order
//! was chosen for; the cheap order on flat poses; a Lambertian white at its own pose exactly.

use glam::DVec3;
use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::patch::{Order, PatchGeometry, PatchWeight};
use gonio_brdf::*;

const EDGE_MM: f64 = 20.0;
const LIGHT_MM: f64 = 500.0;
const CAMERA_MM: f64 = 400.0;

/// Σ_p f(ωi_p, ωo_p)·(cos θi_p / r_p²) / (cos θi / d²) / n² over an n × n grid of pixel
/// centres, divided by the same of f ≡ 1 at the white pose `white` (the calibration).
fn brute_mean(f: &dyn Brdf, wi: DVec3, wo: DVec3, white: DVec3, n: usize) -> [f64; 3] {
    let (a, dl, dc) = (EDGE_MM * 1e-3, LIGHT_MM * 1e-3, CAMERA_MM * 1e-3);
    let sum = |wi: DVec3, wo: DVec3, flat: bool| {
        let mut s = [0.0; 3];
        for row in 0..n {
            for col in 0..n {
                let p = DVec3::new(
                    ((col as f64 + 0.5) / n as f64 - 0.5) * a,
                    ((row as f64 + 0.5) / n as f64 - 0.5) * a,
                    0.0,
                );
                let (l, c) = (wi * dl - p, wo * dc - p);
                let e = (l.z / l.length()) / l.length_squared() / (wi.z / (dl * dl));
                let v = if flat { [1.0; 3] } else { f.eval(l.normalize(), c.normalize()) };
                for k in 0..3 {
                    s[k] += v[k] * e / (n * n) as f64;
                }
            }
        }
        s
    };
    let w = sum(white, white, true)[0];
    sum(wi, wo, false).map(|v| v / w)
}

fn lobe(m: f64) -> Material {
    CookTorrance {
        kd: [0.1, 0.2, 0.3],
        ks: [0.5; 3],
        roughness: m,
        ior: 1.5,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
    .into()
}

fn pose(ti: f64, to: f64, po: f64) -> (DVec3, DVec3) {
    (spherical_to_vec(ti.to_radians(), 0.0), spherical_to_vec(to.to_radians(), po.to_radians()))
}

#[test]
fn the_chosen_order_matches_the_brute_force_sum_to_its_tolerance() {
    let white = spherical_to_vec(0.0, 0.0);
    let geometry = PatchGeometry::new(EDGE_MM, LIGHT_MM, CAMERA_MM, PatchWeight::Mean)
        .unwrap()
        .with_white(white);
    let mut lines = Vec::new();
    for m in [0.05, 0.45] {
        let material = lobe(m);
        for (ti, to, po) in [(10.0, 10.0, 180.0), (45.0, 45.0, 180.0), (80.0, 80.0, 180.0)] {
            let (wi, wo) = pose(ti, to, po);
            let point = material.eval(wi, wo);
            let tol = point.map(|f| 1e-4 * f);
            let choice = geometry.choose(&material, wi, wo, tol);
            let truth = brute_mean(&material, wi, wo, white, 400);
            for c in 0..3 {
                let err = (choice.value[c] - truth[c]).abs();
                lines.push(format!(
                    "m {m} θ {ti}/{to}: {} value {:.6} truth {:.6} point {:.6}, error {:.1e} \
                     (tolerance {:.1e})",
                    choice.order.name(),
                    choice.value[c],
                    truth[c],
                    point[c],
                    err / truth[c],
                    tol[c] / truth[c]
                ));
                // The midpoint sum itself is off by O(1/n²) of the patch effect.
                let grid = 1e-4 * (truth[c] - point[c]).abs();
                assert!(err <= 3.0 * tol[c] + grid, "{}", lines.last().unwrap());
            }
        }
    }
    eprintln!("{}", lines.join("\n"));
}

#[test]
fn flat_poses_take_the_point_order_and_sharp_ones_more() {
    let geometry = PatchGeometry::new(EDGE_MM, LIGHT_MM, CAMERA_MM, PatchWeight::Centre).unwrap();
    let matte = lobe(0.45);
    let (wi, wo) = pose(30.0, 0.0, 0.0);
    let tol = matte.eval(wi, wo).map(|f| 1e-3 * f);
    assert_eq!(geometry.choose(&matte, wi, wo, tol).order, Order::Point);
    let lambert = Material::preset("grey-card").unwrap();
    let (wi, wo) = pose(80.0, 75.0, 180.0);
    let c = geometry.choose(&lambert, wi, wo, [1e-9; 3]);
    assert_eq!(c.order, Order::Point, "a Lambertian is flat everywhere");
    let sharp = lobe(0.05);
    let (wi, wo) = pose(80.0, 80.0, 180.0);
    let tol = sharp.eval(wi, wo).map(|f| 1e-3 * f);
    let c = geometry.choose(&sharp, wi, wo, tol);
    assert!(matches!(c.order, Order::Gauss(_)), "{c:?}");
    assert!((c.value[0] / c.point[0] - 1.0).abs() > 0.01, "a large patch effect: {c:?}");
    let reference = geometry.measured(&sharp, wi, wo, Order::Gauss(32));
    for k in 0..3 {
        assert!((c.value[k] - reference[k]).abs() <= 3.0 * tol[k], "{c:?} vs {reference:?}");
    }
}

#[test]
fn a_white_reference_measures_its_albedo_at_its_own_pose() {
    let white_pose = spherical_to_vec(0.3, 0.0);
    let w = Material::preset("white-reference").unwrap();
    for weight in [PatchWeight::Centre, PatchWeight::Mean] {
        let g = PatchGeometry::new(EDGE_MM, LIGHT_MM, CAMERA_MM, weight)
            .unwrap()
            .with_white(white_pose);
        let wo = spherical_to_vec(0.5, 2.0);
        for order in [Order::Point, Order::Curvature, Order::Gauss(5)] {
            let v = g.measured(&w, white_pose, wo, order);
            assert!((v[0] * std::f64::consts::PI / 0.99 - 1.0).abs() < 1e-6, "{weight:?} {v:?}");
        }
        // At grazing light the mean sees a different irradiance profile than the white did.
        let grazing = spherical_to_vec(1.4, 0.0);
        let v = g.measured(&w, grazing, wo, Order::Point)[0] * std::f64::consts::PI / 0.99;
        match weight {
            PatchWeight::Mean => assert!((v - 1.0).abs() > 1e-5, "{v}"),
            PatchWeight::Centre => assert!((v - 1.0).abs() < 1e-5, "{v}"),
        }
    }
}

#[test]
fn bad_geometry_is_an_error_naming_the_length() {
    let e = PatchGeometry::new(0.0, 500.0, 400.0, PatchWeight::Centre).unwrap_err();
    assert!(e.to_string().contains("patch edge"), "{e}");
    let e = PatchGeometry::new(20.0, f64::NAN, 400.0, PatchWeight::Centre).unwrap_err();
    assert!(e.to_string().contains("light distance"), "{e}");
    let e = PatchGeometry::new(800.0, 500.0, 400.0, PatchWeight::Centre).unwrap_err();
    assert!(e.to_string().contains("reaches the light"), "{e}");
}
