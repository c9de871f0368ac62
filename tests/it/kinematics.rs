//! Kinematics: Pose → ticks → Pose round trips within a tick, every rejection checked against
//! an independent computation of the rule it names, soft limits never exceeded, and the
//! turntable's short way round.

use glam::DVec3;
use gonio::config::{AxisConfig, AxisMode, Coordinate, RigConfig};
use gonio::kinematics::{Direction, Kinematics, Unreachable};
use gonio::pose::Pose;
use proptest::prelude::*;

fn rig() -> RigConfig {
    RigConfig::default_rig()
}

/// Angle between two directions, degrees (independent of the library's own helpers).
fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
}

fn dir(theta_deg: f64, phi_deg: f64) -> DVec3 {
    let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
    DVec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
}

/// The soft-limit tick interval of an axis, computed from the config alone.
fn tick_interval(a: &AxisConfig) -> (f64, f64) {
    let t = |deg: f64| a.zero_ticks as f64 + a.sign as f64 * deg * a.ticks_per_deg;
    let (x, y) = (t(a.soft_min_deg), t(a.soft_max_deg));
    (x.min(y), x.max(y))
}

/// Whether some angle ≡ `target` (mod 360) lies in [lo, hi] — by brute force over turns.
fn azimuth_fits(target: f64, lo: f64, hi: f64) -> bool {
    (-300..=300).any(|k| {
        let a = target + 360.0 * k as f64;
        a >= lo - 1e-9 && a <= hi + 1e-9
    })
}

/// A rig with a narrow light arm and a turntable that cannot reach every azimuth.
fn narrow_rig() -> RigConfig {
    let mut c = rig();
    c.axes[0].soft_min_deg = -30.0;
    c.axes[0].soft_max_deg = 70.0;
    c.axes[2].soft_min_deg = 20.0;
    c.axes[2].soft_max_deg = 300.0;
    c.axes[2].mode = AxisMode::Position;
    c.axes[2].zero_ticks = 0;
    c.validate().expect("narrow rig is valid");
    c
}

/// Independent check of one rejection against the rule it names, for a rig like `rig()`
/// (light arm in the φ = 0 plane, camera arm + turntable).
fn assert_violates(c: &RigConfig, pose: &Pose, why: &Unreachable) {
    let wi = pose.wi();
    let wo = pose.wo();
    match why {
        Unreachable::Grazing { direction, theta_deg, max_deg } => {
            let w = if *direction == Direction::Light { wi } else { wo };
            let theta = w.z.clamp(-1.0, 1.0).acos().to_degrees();
            assert!(
                theta > c.max_theta_deg,
                "{pose:?}: θ {theta} is not beyond {}",
                c.max_theta_deg
            );
            assert!(
                (theta - theta_deg).abs() < 1e-6,
                "{pose:?}: reported θ {theta_deg}, is {theta}"
            );
            assert_eq!(*max_deg, c.max_theta_deg);
        }
        Unreachable::Separation { angle_deg: reported, min_deg } => {
            let sep = angle_deg(wi, wo);
            assert!(
                sep < c.min_separation_deg,
                "{pose:?}: separation {sep} is not below the minimum"
            );
            assert!((sep - reported).abs() < 1e-6);
            assert_eq!(*min_deg, c.min_separation_deg);
        }
        Unreachable::AxisLimit { axis, value_deg, min_deg, max_deg } => {
            let a = c.axes.iter().find(|a| &a.name == axis).expect("axis exists");
            assert_eq!((a.soft_min_deg, a.soft_max_deg), (*min_deg, *max_deg));
            match a.coordinate {
                Coordinate::ThetaI => {
                    // Signed arm angle: positive on the φ = 0 side, negative on the far side.
                    let (theta, phi) = (wi.z.acos().to_degrees(), wi.y.atan2(wi.x).to_degrees());
                    let signed = if phi.abs() < 90.0 { theta } else { -theta };
                    assert!(
                        signed < a.soft_min_deg || signed > a.soft_max_deg,
                        "{pose:?}: {signed}"
                    );
                    assert!((signed - value_deg).abs() < 1e-6);
                }
                Coordinate::PhiO => {
                    let phi = wo.y.atan2(wo.x).to_degrees();
                    assert!(
                        !azimuth_fits(phi, a.soft_min_deg, a.soft_max_deg),
                        "{pose:?}: φo {phi} fits"
                    );
                }
                other => panic!("unexpected axis {other}"),
            }
        }
        Unreachable::NoAxisFor { coordinate, .. } => {
            assert_eq!(*coordinate, Coordinate::PhiI);
            let theta_i = wi.z.acos().to_degrees();
            let in_plane = wi.y.abs() < 1e-9;
            assert!(theta_i > 1e-6 && !in_plane, "{pose:?}: the light is in the arm's plane");
        }
        Unreachable::NotFinite => assert!(!pose.is_finite()),
        Unreachable::Path { .. } => panic!("{pose:?}: a pose alone is never refused for a path"),
        Unreachable::OutOfRange { field, value_deg, max_deg } => {
            assert_eq!(*max_deg, 720.0);
            assert!(value_deg.abs() > 720.0, "{pose:?}: {field} = {value_deg}");
            let v = serde_json::to_value(pose).unwrap();
            assert_eq!(v[field.as_str()].as_f64(), Some(*value_deg), "{pose:?}: {field}");
        }
    }
}

/// Independent check that an accepted pose breaks no rule and its ticks are inside the limits.
fn assert_fine(c: &RigConfig, pose: &Pose, ticks: &[i32]) {
    assert!(angle_deg(pose.wi(), DVec3::Z) <= c.max_theta_deg + 1e-6);
    assert!(angle_deg(pose.wo(), DVec3::Z) <= c.max_theta_deg + 1e-6);
    assert!(angle_deg(pose.wi(), pose.wo()) >= c.min_separation_deg - 1e-6);
    for (a, &t) in c.axes.iter().zip(ticks) {
        let (lo, hi) = tick_interval(a);
        assert!(
            (t as f64) >= lo.floor() && (t as f64) <= hi.ceil(),
            "{}: tick {t} outside {lo}…{hi}",
            a.name
        );
    }
}

fn any_pose() -> impl Strategy<Value = Pose> {
    (
        -100.0..100.0f64,
        prop_oneof![Just(0.0), Just(180.0), 0.0..360.0f64],
        0.0..95.0f64,
        0.0..360.0f64,
    )
        .prop_map(|(ti, pi, to, po)| Pose::new(ti, pi, to, po))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn round_trip_within_a_tick(ti in 0.0..80.0f64, far in any::<bool>(), to in 0.0..80.0f64, po in 0.0..360.0f64) {
        let c = rig();
        let k = Kinematics::new(&c);
        let pose = Pose::new(ti, if far { 180.0 } else { 0.0 }, to, po);
        if let Ok(ticks) = k.to_ticks(&pose, &k.home_ticks()) {
            let back = k.to_pose(&ticks);
            // One tick of the 3:1 arm is 0.0293°, of the turntable 0.088° (times sin θo).
            let arm_tick = 1.0 / c.axes[0].ticks_per_deg;
            let table_tick = 1.0 / c.axes[2].ticks_per_deg;
            prop_assert!(angle_deg(pose.wi(), back.wi()) <= 0.5 * arm_tick + 1e-9, "{pose:?} → {back:?}");
            prop_assert!(angle_deg(pose.wo(), back.wo()) <= 0.5 * (arm_tick + table_tick) + 1e-9, "{pose:?} → {back:?}");
            // And ticks → pose → ticks is the identity — unless quantization put the actual pose
            // just past a rule's boundary (the rules hold for the exact angles).
            match k.to_ticks(&back, &ticks) {
                Ok(again) => prop_assert_eq!(again, ticks),
                Err(Unreachable::Grazing { theta_deg, max_deg, .. }) => {
                    prop_assert!(theta_deg - max_deg <= arm_tick, "{pose:?} → {back:?}")
                }
                Err(Unreachable::Separation { angle_deg, min_deg }) => {
                    prop_assert!(min_deg - angle_deg <= arm_tick + table_tick, "{pose:?} → {back:?}")
                }
                Err(e) => prop_assert!(false, "{pose:?} → {back:?}: {e}"),
            }
        }
    }

    #[test]
    fn rejections_are_true_and_acceptances_are_safe(pose in any_pose()) {
        for c in [rig(), narrow_rig()] {
            let k = Kinematics::new(&c);
            match k.to_ticks(&pose, &k.home_ticks()) {
                Ok(ticks) => assert_fine(&c, &pose, &ticks),
                Err(why) => assert_violates(&c, &pose, &why),
            }
        }
    }

    #[test]
    fn turntable_takes_the_short_way(from in -170.0..530.0f64, to_phi in 0.0..360.0f64) {
        let c = rig();
        let k = Kinematics::new(&c);
        let mut start = k.home_ticks();
        start[2] = k.angle_to_tick(2, from);
        let ticks = k.to_ticks(&Pose::new(30.0, 0.0, 45.0, to_phi), &start).unwrap();
        let moved = k.tick_to_angle(2, ticks[2]) - k.tick_to_angle(2, start[2]);
        let tick = 1.0 / c.axes[2].ticks_per_deg;
        // Where the soft limits (−180°…540°) leave room, the move is at most half a turn.
        let short = [-360.0, 0.0, 360.0]
            .iter()
            .map(|k| to_phi + k - from)
            .filter(|d| (from + d) >= -180.0 && (from + d) <= 540.0)
            .map(f64::abs)
            .fold(f64::INFINITY, f64::min);
        prop_assert!((moved.abs() - short).abs() <= 1.5 * tick, "from {from} to {to_phi}: moved {moved}, shortest {short}");
        let r = (k.tick_to_angle(2, ticks[2]) - to_phi).rem_euclid(360.0);
        prop_assert!(r.min(360.0 - r) <= tick, "lands on φo {to_phi} (mod 360°)");
    }
}

#[test]
fn short_way_round_examples() {
    let k = Kinematics::new(&rig());
    let mut at = k.home_ticks();
    at[2] = k.angle_to_tick(2, 350.0);
    let t = k.to_ticks(&Pose::new(20.0, 0.0, 40.0, 10.0), &at).unwrap();
    assert_eq!(t[2], k.angle_to_tick(2, 370.0), "350° → 10° goes forward through 360°");
    at[2] = k.angle_to_tick(2, 10.0);
    let t = k.to_ticks(&Pose::new(20.0, 0.0, 40.0, 350.0), &at).unwrap();
    assert_eq!(t[2], k.angle_to_tick(2, -10.0), "10° → 350° goes back through 0°");
    at[2] = k.angle_to_tick(2, 530.0);
    let t = k.to_ticks(&Pose::new(20.0, 0.0, 40.0, 300.0), &at).unwrap();
    assert_eq!(t[2], k.angle_to_tick(2, 300.0), "660° is beyond the soft limit: the long way");
}

#[test]
fn far_side_light_and_irrelevant_azimuth() {
    let c = rig();
    let k = Kinematics::new(&c);
    let t = k.to_ticks(&Pose::new(30.0, 180.0, 30.0, 0.0), &k.home_ticks()).unwrap();
    assert_eq!(t[0], k.angle_to_tick(0, -30.0));
    assert!(k.tick_to_angle(0, t[0]) < 0.0);
    // θo = 0: the turntable stays wherever it is.
    let mut at = k.home_ticks();
    at[2] = k.angle_to_tick(2, 123.0);
    let t = k.to_ticks(&Pose::new(30.0, 0.0, 0.0, 77.0), &at).unwrap();
    assert_eq!(t[2], at[2]);
    // Negative θ in a pose is the far side, the same directions.
    let a = k.to_ticks(&Pose::new(-30.0, 0.0, 40.0, 90.0), &k.home_ticks()).unwrap();
    let b = k.to_ticks(&Pose::new(30.0, 180.0, 40.0, 90.0), &k.home_ticks()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn off_plane_light_needs_an_axis() {
    let k = Kinematics::new(&rig());
    let e = k.check(&Pose::new(30.0, 37.0, 40.0, 200.0)).unwrap_err();
    assert!(matches!(e, Unreachable::NoAxisFor { coordinate: Coordinate::PhiI, .. }), "{e}");
    assert!(e.to_string().contains("phi_i"), "{e}");
    assert!(k.check(&Pose::new(0.0, 37.0, 40.0, 200.0)).is_ok(), "θi = 0: φi does not matter");
    let e = k.check(&Pose::new(f64::NAN, 0.0, 40.0, 0.0)).unwrap_err();
    assert_eq!(e, Unreachable::NotFinite);
}

#[test]
fn sample_turntable_reaches_any_light_azimuth() {
    let mut c = rig();
    let mut table = c.axes[2].clone();
    table.name = "sample-turntable".into();
    table.id = 4;
    table.coordinate = Coordinate::SamplePhi;
    c.axes.push(table);
    c.validate().unwrap();
    let k = Kinematics::new(&c);
    for pose in [Pose::new(30.0, 37.0, 40.0, 200.0), Pose::new(60.0, 300.0, 20.0, 10.0)] {
        let ticks = k.to_ticks(&pose, &k.home_ticks()).expect("reachable with a sample turntable");
        let back = k.to_pose(&ticks);
        assert!(angle_deg(pose.wi(), back.wi()) < 0.1, "{pose:?} → {back:?}");
        assert!(angle_deg(pose.wo(), back.wo()) < 0.2, "{pose:?} → {back:?}");
    }
}

#[test]
fn rejection_messages_name_the_rule() {
    let k = Kinematics::new(&rig());
    let e = k.check(&Pose::new(85.0, 0.0, 30.0, 0.0)).unwrap_err();
    assert!(matches!(e, Unreachable::Grazing { direction: Direction::Light, .. }));
    assert!(e.to_string().contains("grazing"), "{e}");
    let e = k.check(&Pose::new(30.0, 0.0, 33.0, 0.0)).unwrap_err();
    assert!(matches!(e, Unreachable::Separation { .. }));
    assert!((angle_deg(dir(30.0, 0.0), dir(33.0, 0.0)) - 3.0).abs() < 1e-9);
    let n = Kinematics::new(&narrow_rig());
    let e = n.check(&Pose::new(50.0, 180.0, 30.0, 90.0)).unwrap_err();
    assert!(matches!(e, Unreachable::AxisLimit { .. }), "{e}");
    assert!(e.to_string().contains("light-arm"), "{e}");
}
