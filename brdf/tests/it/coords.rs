//! Coordinates against independent characterizations: θh is the polar angle of h and θd the
//! angle between ωi and h (by definition), hand-worked in-plane cases, reciprocity φd → φd + π,
//! and round trips of the half/difference and isotropic transforms.

use glam::DVec3;
use gonio_brdf::coords::*;
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// Angular distance between two azimuths.
fn dphi(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

#[test]
fn spherical_round_trip_and_conventions() {
    assert!((spherical_to_vec(FRAC_PI_2, 0.0) - DVec3::X).length() < 1e-15);
    assert!((spherical_to_vec(FRAC_PI_2, FRAC_PI_2) - DVec3::Y).length() < 1e-15);
    let (t, p) = vec_to_spherical(DVec3::new(0.0, -1.0, 0.0));
    assert!(close(t, FRAC_PI_2, 1e-15) && close(p, 1.5 * PI, 1e-15));
}

#[test]
fn in_plane_cases_by_hand() {
    // Mirror pair: h = z, θh = 0, d = ωi, θd = θi.
    let hd = to_half_diff(spherical_to_vec(0.5, 0.0), spherical_to_vec(0.5, PI)).unwrap();
    assert!(close(hd.theta_h, 0.0, 1e-7) && close(hd.theta_d, 0.5, 1e-12));
    // θi = 60° at φ = 0, θo = 20° at φ = 180°: h tilts 20° towards +x, d is 40° from h in the
    // x–z plane on ωi's side (φd = 0).
    let hd = to_half_diff(
        spherical_to_vec(60f64.to_radians(), 0.0),
        spherical_to_vec(20f64.to_radians(), PI),
    )
    .unwrap();
    assert!(close(hd.theta_h, 20f64.to_radians(), 1e-12), "{hd:?}");
    assert!(close(hd.phi_h, 0.0, 1e-12) && close(hd.theta_d, 40f64.to_radians(), 1e-12));
    assert!(dphi(hd.phi_d, 0.0) < 1e-12, "{hd:?}");
    // Retro-reflection: ωi = ωo, θd = 0 and h = ωi.
    let w = spherical_to_vec(0.7, 1.1);
    let hd = to_half_diff(w, w).unwrap();
    assert!(close(hd.theta_h, 0.7, 1e-12) && close(hd.phi_h, 1.1, 1e-12) && hd.theta_d < 1e-7);
    assert!(to_half_diff(w, -w).is_none());
}

fn up() -> impl Strategy<Value = DVec3> {
    (0.0..FRAC_PI_2, 0.0..TAU).prop_map(|(t, p)| spherical_to_vec(t, p))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn half_diff_definitions_and_round_trip(wi in up(), wo in up()) {
        let hd = to_half_diff(wi, wo).unwrap();
        let h = (wi + wo).normalize();
        prop_assert!(close(hd.theta_h.cos(), h.z, 1e-12));
        prop_assert!(close(hd.theta_d.cos(), wi.dot(h), 1e-12));
        prop_assert!((0.0..TAU).contains(&hd.phi_h) && (0.0..TAU).contains(&hd.phi_d));
        let (a, b) = from_half_diff(hd);
        prop_assert!((a - wi).length() < 1e-9 && (b - wo).length() < 1e-9, "{a} {b} vs {wi} {wo}");
        // Reciprocity: swapping ωi and ωo keeps h, θd and moves φd by π.
        let sw = to_half_diff(wo, wi).unwrap();
        prop_assert!(close(sw.theta_h, hd.theta_h, 1e-12) && close(sw.theta_d, hd.theta_d, 1e-9));
        if hd.theta_d > 1e-6 {
            prop_assert!(dphi(sw.phi_d, hd.phi_d + PI) < 1e-6);
        }
    }

    #[test]
    fn isotropic_reduction(wi in up(), wo in up(), rot in 0.0..TAU) {
        let (ti, to, pd) = to_isotropic(wi, wo);
        prop_assert!((0.0..=PI).contains(&pd));
        // θ from atan2(|xy|, z), well conditioned everywhere: acos(z) loses digits near the
        // normal (θ ≈ 1.5e-4 rad: 1 ulp of z is 5e-9 of θ).
        let theta = |v: DVec3| v.x.hypot(v.y).atan2(v.z);
        prop_assert!(close(ti, theta(wi), 1e-12) && close(to, theta(wo), 1e-12));
        // Invariant under a rotation of both directions about the normal, and under mirroring.
        let r = |v: DVec3| DVec3::new(v.x * rot.cos() - v.y * rot.sin(), v.x * rot.sin() + v.y * rot.cos(), v.z);
        let (ti2, to2, pd2) = to_isotropic(r(wi), r(wo));
        prop_assert!(close(ti, ti2, 1e-12) && close(to, to2, 1e-12) && close(pd, pd2, 1e-9));
        let m = |v: DVec3| DVec3::new(v.x, -v.y, v.z);
        prop_assert!(close(pd, to_isotropic(m(wi), m(wo)).2, 1e-9));
        // The canonical pair has the same reduction.
        let (a, b) = from_isotropic(ti, to, pd);
        let (ti3, to3, pd3) = to_isotropic(a, b);
        prop_assert!(close(ti, ti3, 1e-12) && close(to, to3, 1e-12));
        if ti > 1e-6 && to > 1e-6 {
            prop_assert!(close(pd, pd3, 1e-9));
        }
    }
}
