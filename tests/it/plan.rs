//! Planner: ordering never longer than the strategy order (and ≥ 30 % shorter for the default
//! grid), move times recomputed independently of the planner's own bookkeeping, rejected poses
//! really unreachable, rusinkiewicz poses at the centres of their bins (and MERL's bins at MERL
//! resolution), pose lists with named bad rows, plan files, the estimate's components and the
//! adaptive strategy concentrating poses at the specular peak.

use glam::DVec3;
use gonio::config::RigConfig;
use gonio::kinematics::{Kinematics, Unreachable};
use gonio::motion::MotionModel;
use gonio::plan::{
    rusinkiewicz, AdaptiveSpec, GridSpec, ListSpec, Plan, PlanError, Planner, RusinkiewiczSpec,
    StrategySpec,
};
use gonio::pose::Pose;
use gonio::sample::Sample;
use proptest::prelude::*;

fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Move time (profile + settle) of visiting `poses` from home, recomputed step by step, each
/// move as the mover makes it: in legs where straight would pass one arm through the other.
fn travel_s(c: &RigConfig, poses: &[Pose]) -> f64 {
    moves_s(c, poses, true)
}

/// As [`travel_s`] with every move straight (`routed` false): the optimizer's objective, which
/// does not see the detours.
fn moves_s(c: &RigConfig, poses: &[Pose], routed: bool) -> f64 {
    let k = Kinematics::new(c);
    let m = MotionModel::new(c);
    let mut cur = k.home_ticks();
    let mut total = 0.0;
    for p in poses {
        let next = k.to_ticks(p, &cur).expect("plan poses are reachable");
        if routed {
            // A route may end with a turntable a turn round (`Kinematics::route`).
            let route = k.route(&m, &cur, &next).expect("plan moves have a clear way");
            total += route.move_time(&m, &cur).total().as_secs_f64();
            cur = route.legs.last().cloned().unwrap_or(next);
        } else {
            total += m.move_time(&cur, &next).total().as_secs_f64();
            cur = next;
        }
    }
    total
}

/// `a` and `b` hold the same poses (as multisets).
fn same_poses(a: &[Pose], b: &[Pose]) -> bool {
    let key = |p: &Pose| {
        [p.theta_i_deg, p.phi_i_deg, p.theta_o_deg, p.phi_o_deg].map(|x| (x * 1e9).round() as i64)
    };
    let mut x: Vec<_> = a.iter().map(key).collect();
    let mut y: Vec<_> = b.iter().map(key).collect();
    x.sort();
    y.sort();
    x == y
}

#[test]
fn default_grid_is_at_least_25_percent_shorter_optimized() {
    let c = RigConfig::default_rig();
    let planner = Planner::new(&c);
    let spec = StrategySpec::Grid(GridSpec::default());
    let plan = planner.plan(&spec).unwrap();
    let (candidates, _) = planner.candidates(&spec).unwrap();
    let k = Kinematics::new(&c);
    let strategy_order: Vec<Pose> = candidates.into_iter().filter(|p| k.check(p).is_ok()).collect();
    assert!(same_poses(&strategy_order, &plan.poses), "the plan holds exactly the reachable poses");
    let before = travel_s(&c, &strategy_order);
    let after = travel_s(&c, &plan.poses);
    let order = plan.order.as_ref().unwrap();
    assert!(
        (order.strategy_order_s - before).abs() < 1e-6,
        "{} vs {before}",
        order.strategy_order_s
    );
    assert!((order.optimized_s - after).abs() < 1e-6, "{} vs {after}", order.optimized_s);
    println!("default grid: {} poses, {before:.1} s → {after:.1} s", plan.poses.len());
    // The optimizer's own objective, straight moves: 30 % shorter, as before the moves were
    // routed round each other. Executed (some moves in legs, `kinematics::path`), the detours
    // it does not see cost about 3 points: 26.8 % on this grid.
    let (straight_before, straight_after) =
        (moves_s(&c, &strategy_order, false), moves_s(&c, &plan.poses, false));
    println!("straight moves: {straight_before:.1} s → {straight_after:.1} s");
    assert!(
        straight_after <= 0.7 * straight_before,
        "optimized {straight_after:.1} s is not 30 % below {straight_before:.1} s (straight moves)"
    );
    assert!(after <= 0.75 * before, "optimized {after:.1} s is not 25 % below {before:.1} s");
    // Quality: every pose must be entered by some move, which costs at least the cheapest
    // move into it from any other pose (or from home) — a lower bound on any order.
    let m = MotionModel::new(&c);
    let home = k.home_ticks();
    let ticks: Vec<Vec<i32>> = plan.poses.iter().map(|p| k.to_ticks(p, &home).unwrap()).collect();
    let bound: f64 = (0..plan.poses.len())
        .map(|v| {
            std::iter::once(&home)
                .chain(ticks.iter().enumerate().filter(|(u, _)| *u != v).map(|(_, t)| t))
                .map(|from| {
                    let to = k.to_ticks(&plan.poses[v], from).unwrap();
                    m.move_time(from, &to).total().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .sum();
    println!("lower bound {bound:.1} s (straight moves)");
    assert!(
        straight_after <= 1.05 * bound,
        "optimized {straight_after:.1} s is more than 5 % above the bound {bound:.1} s"
    );
}

fn reachable_poses() -> impl Strategy<Value = Vec<Pose>> {
    prop::collection::vec(
        (0.0..80.0f64, any::<bool>(), 0.0..80.0f64, 0.0..360.0f64)
            .prop_map(|(ti, far, to, po)| Pose::new(ti, if far { 180.0 } else { 0.0 }, to, po)),
        2..70,
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn optimized_order_is_never_longer(poses in reachable_poses(), table_speed in 20.0..200.0f64, settle in 0.0..500.0f64) {
        let mut c = RigConfig::default_rig();
        c.axes[2].profile_velocity_deg_s = table_speed;
        c.axes[1].settle_ms = settle;
        let planner = Planner::new(&c);
        let k = Kinematics::new(&c);
        let poses: Vec<Pose> = poses.into_iter().filter(|p| k.check(p).is_ok()).collect();
        let (ordered, report) = planner.order(&poses, &k.home_ticks()).unwrap();
        prop_assert!(same_poses(&poses, &ordered));
        let (before, after) = (travel_s(&c, &poses), travel_s(&c, &ordered));
        prop_assert!(after <= before + 1e-9, "{after} > {before}");
        prop_assert!((report.strategy_order_s - before).abs() < 1e-6);
        prop_assert!((report.optimized_s - after).abs() < 1e-6);
    }
}

#[test]
fn every_rejected_pose_breaks_its_rule() {
    let c = RigConfig::default_rig();
    let planner = Planner::new(&c);
    let specs = [
        StrategySpec::Grid(GridSpec { theta_max_deg: Some(90.0), ..GridSpec::default() }),
        StrategySpec::Rusinkiewicz(RusinkiewiczSpec::default()),
    ];
    for spec in specs {
        let plan = planner.plan(&spec).unwrap();
        assert!(!plan.rejected.is_empty());
        for r in &plan.rejected {
            let (wi, wo) = (r.pose.wi(), r.pose.wo());
            match &r.reason {
                Unreachable::Grazing { .. } => assert!(
                    angle_deg(wi, DVec3::Z).max(angle_deg(wo, DVec3::Z)) > c.max_theta_deg,
                    "{:?}",
                    r.pose
                ),
                Unreachable::Separation { .. } => {
                    assert!(angle_deg(wi, wo) < c.min_separation_deg, "{:?}", r.pose)
                }
                other => panic!("unexpected rejection on the default rig: {other}"),
            }
        }
        for p in &plan.poses {
            assert!(angle_deg(p.wi(), DVec3::Z) <= c.max_theta_deg + 1e-9);
            assert!(angle_deg(p.wo(), DVec3::Z) <= c.max_theta_deg + 1e-9);
            assert!(angle_deg(p.wi(), p.wo()) >= c.min_separation_deg - 1e-9);
        }
        let counted: usize = plan.rejected_by_rule().iter().map(|(_, n)| n).sum();
        assert_eq!(counted, plan.rejected.len());
        let summary = plan.summary().to_string();
        assert!(summary.contains(&format!("rejected:   {}", plan.rejected.len())), "{summary}");
    }
}

#[test]
fn rusinkiewicz_poses_sit_at_the_centres_of_their_bins() {
    let spec =
        RusinkiewiczSpec { theta_h_bins: 10, theta_d_bins: 9, phi_d_bins: 6, phi_h_bins: None };
    let plan = Planner::new(&RigConfig::default_rig())
        .plan(&StrategySpec::Rusinkiewicz(spec.clone()))
        .unwrap();
    assert_eq!(plan.poses.len() + plan.rejected.len(), 10 * 9 * 6);
    let mut bins = std::collections::HashSet::new();
    for p in &plan.poses {
        assert_eq!(p.phi_i_deg, 0.0);
        let bin = rusinkiewicz::bin_of(&spec, p).unwrap();
        assert!(bins.insert(bin), "two poses in bin {bin:?}");
        let (th, td, pd) = rusinkiewicz::bin_center(&spec, bin);
        let hd = gonio_brdf::coords::to_half_diff(p.wi(), p.wo()).unwrap();
        assert!((hd.theta_h.to_degrees() - th).abs() < 1e-6, "{p:?}: θh");
        assert!((hd.theta_d.to_degrees() - td).abs() < 1e-6, "{p:?}: θd");
        assert!((hd.phi_d.to_degrees().rem_euclid(180.0) - pd).abs() < 1e-6, "{p:?}: φd");
    }
    // θh bins follow MERL's √ spacing: bin k starts at 90°·(k/n)².
    assert!((rusinkiewicz::bin_center(&spec, (0, 0, 0)).0 - 90.0 * 0.05f64.powi(2)).abs() < 1e-12);
}

#[test]
fn rusinkiewicz_bins_at_merl_resolution_are_merls() {
    use gonio_brdf::table::MeasuredTable;
    let spec =
        RusinkiewiczSpec { theta_h_bins: 90, theta_d_bins: 90, phi_d_bins: 180, phi_h_bins: None };
    let mut state = 12345u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..5000 {
        let p = Pose::new(next() * 89.0, next() * 360.0, next() * 89.0, next() * 360.0);
        let (h, d, f) = rusinkiewicz::bin_of(&spec, &p).unwrap();
        let merl = MeasuredTable::bin_coords(MeasuredTable::bin_index_of(p.wi(), p.wo()).unwrap());
        assert_eq!((h as usize, d as usize, f as usize), merl, "{p:?}");
    }
}

#[test]
fn in_plane_grid_stays_in_the_plane() {
    let c = RigConfig::default_rig();
    let spec = StrategySpec::Grid(GridSpec { in_plane: true, ..GridSpec::default() });
    let plan = Planner::new(&c).plan(&spec).unwrap();
    assert!(plan
        .poses
        .iter()
        .all(|p| p.phi_i_deg == 0.0 && (p.phi_o_deg == 0.0 || p.phi_o_deg == 180.0)));
    // 9 θi × 17 signed θo, θi = 0 once per |θo|: 8·17 + 9 = 145 candidates.
    assert_eq!(plan.poses.len() + plan.rejected.len(), 145);
}

fn write_csv(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("poses.csv");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

#[test]
fn list_strategy_reads_csv_and_rotates_only_when_asked() {
    let (_d, path) =
        write_csv("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n30,0,45,180\n20,37,40,10\n");
    let planner = Planner::new(&RigConfig::default_rig());
    let spec =
        |isotropic| StrategySpec::List(ListSpec { path: path.display().to_string(), isotropic });
    let plain = planner.plan(&spec(false)).unwrap();
    assert_eq!(plain.poses, vec![Pose::new(30.0, 0.0, 45.0, 180.0)]);
    assert!(matches!(plain.rejected[0].reason, Unreachable::NoAxisFor { .. }));
    let rotated = planner.plan(&spec(true)).unwrap();
    assert!(rotated.isotropic_rotation);
    assert_eq!(rotated.rotated, 1);
    assert_eq!(rotated.poses.len(), 2);
    let r = rotated.poses.iter().find(|p| p.theta_i_deg == 20.0).unwrap();
    let orig = Pose::new(20.0, 37.0, 40.0, 10.0);
    assert!((angle_deg(r.wi(), r.wo()) - angle_deg(orig.wi(), orig.wo())).abs() < 1e-9);
    assert!(rotated.summary().to_string().contains("isotropic"), "{}", rotated.summary());
}

#[test]
fn bad_list_rows_are_named() {
    let planner = Planner::new(&RigConfig::default_rig());
    let plan_of = |text: &str| {
        let (_d, path) = write_csv(text);
        planner.plan(&StrategySpec::List(ListSpec {
            path: path.display().to_string(),
            isotropic: false,
        }))
    };
    let e = plan_of("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n30,0,45,0\n30,0,abc,0\n")
        .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, PlanError::List { line: 3, .. }), "{msg}");
    assert!(
        msg.contains("theta_o_deg") && msg.contains("abc") && msg.contains("poses.csv:3"),
        "{msg}"
    );
    let msg = plan_of("theta_i_deg,theta_o_deg\n30,NaN\n").unwrap_err().to_string();
    assert!(msg.contains(":2:") && msg.contains("finite"), "{msg}");
    let msg = plan_of("theta_i_deg,theta_o,phi_o_deg\n30,40,0\n").unwrap_err().to_string();
    assert!(msg.contains("unknown column `theta_o`"), "{msg}");
    let msg = plan_of("theta_i_deg,theta_o_deg\n30,40,7\n").unwrap_err().to_string();
    assert!(msg.contains(":2"), "{msg}");
}

#[test]
fn plan_files_round_trip_and_bare_lists_load() {
    let dir = tempfile::tempdir().unwrap();
    let plan = Planner::new(&RigConfig::default_rig())
        .plan(&StrategySpec::Grid(GridSpec::default()))
        .unwrap();
    let path = dir.path().join("plan.json");
    plan.save(&path).unwrap();
    let loaded = Plan::load(&path).unwrap();
    assert_eq!(loaded.poses.len(), plan.poses.len());
    // serde_json without its `float_roundtrip` feature may parse a float 1 ULP off; everything
    // else must be identical.
    assert_json_close(
        &serde_json::to_value(&loaded).unwrap(),
        &serde_json::to_value(&plan).unwrap(),
        "plan",
    );

    let bare = dir.path().join("bare.json");
    std::fs::write(&bare, r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 40, "phi_o_deg": 180}, {"theta_i_deg": 10, "phi_i_deg": 0, "theta_o_deg": 60, "phi_o_deg": 90}]"#).unwrap();
    let p = Plan::load(&bare).unwrap();
    assert_eq!(p.strategy, StrategySpec::Poses);
    assert_eq!(p.poses, vec![Pose::new(30.0, 0.0, 40.0, 180.0), Pose::new(10.0, 0.0, 60.0, 90.0)]);
    assert!(p.summary().to_string().contains("hand-written"));

    let text = plan.to_json().replacen("\"version\": 1", "\"version\": 7", 1);
    assert!(matches!(
        Plan::from_json_str(&text, "p.json"),
        Err(PlanError::Version { found: 7, .. })
    ));
    let text = plan.to_json().replacen("\"poses\":", "\"posse\": [],\n  \"poses\":", 1);
    let e = Plan::from_json_str(&text, "p.json").unwrap_err();
    assert!(
        matches!(e, PlanError::Json { line: 2.., .. }) && e.to_string().contains("posse"),
        "{e}"
    );
    let e =
        Plan::from_json_str(r#"[{"theta_i_deg": "x", "theta_o_deg": 1}]"#, "p.json").unwrap_err();
    assert!(e.to_string().starts_with("p.json:1:"), "{e}");
}

/// Equal JSON, numbers within 2 ULP.
fn assert_json_close(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value::*;
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= 2.0 * f64::EPSILON * x.abs().max(y.abs()), "{at}: {x} vs {y}");
        }
        (Array(x), Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_json_close(x, y, &format!("{at}[{i}]"));
            }
        }
        (Object(x), Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>(), "{at}");
            for (k, v) in x {
                assert_json_close(v, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn unreachable_pose_in_a_hand_written_plan_is_found_before_motion() {
    let planner = Planner::new(&RigConfig::default_rig());
    let plan =
        Plan::from_poses(vec![Pose::new(30.0, 0.0, 40.0, 180.0), Pose::new(30.0, 0.0, 30.0, 0.0)]);
    let e = planner.check(&plan).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::Unreachable { index: 1, reason: Unreachable::Separation { .. }, .. }
        ),
        "{e}"
    );
}

#[test]
fn estimate_components_add_up() {
    let c = RigConfig::default_rig();
    let planner = Planner::new(&c);
    let plan = planner.plan(&StrategySpec::Grid(GridSpec::default())).unwrap();
    let e = plan.estimate.as_ref().unwrap();
    // Bus per move at 1 Mbit/s, 1 ms latency, 3 servos (by hand): the poll of 14 + 3 = 17 B
    // leaves as the travel ends counted from the goals' arrival — the goal Sync Write's
    // 14 + 5·3 = 29 B on the wire (0.29 ms) less its own 0.17 ms, + the 0.02 ms margin — on the
    // timer's next 1 ms tick (0.5 ms late on average), and counts until the servos can have
    // it (0.17 + 1 ms latency = 1.17 ms); the settle from then ends on the tick after it
    // (0.83 ms more): 0.12 + 0.02 + 0.5 + 1.17 + 0.83 = 2.64 ms.
    let per_move = (0.12 + 0.02 + 0.5 + 1.17 + 0.83) / 1000.0;
    assert!((e.bus_s - e.moves as f64 * per_move).abs() < 1e-9, "{} vs {}", e.bus_s, per_move);
    // The poses' moves start at the white reference's pose, after the white-reference step.
    let k = Kinematics::new(&c);
    let white = k.to_ticks(&gonio::engine::WHITE_POSE, &k.home_ticks()).unwrap();
    let moves = planner.travel(&plan.poses, &white).unwrap();
    assert!((e.travel_s + e.settle_s - moves.total_s()).abs() < 1e-6);
    assert_eq!(e.moves, moves.moves);
    let parts = e.travel_s
        + e.settle_s
        + e.exposure_s
        + e.camera_overhead_s
        + e.dark_s
        + e.light_s
        + e.bus_s
        + e.calibration_s
        + e.bring_up_s
        - e.overlap_s;
    assert!((e.total_s - parts).abs() < 1e-9);
    assert!((e.lower_bound_s - (e.travel_s + e.settle_s + e.exposure_s)).abs() < 1e-9);
    assert!(e.lower_bound_s <= e.total_s);
    assert_eq!(e.poses, plan.poses.len());
    // The forecast's frames: 20 ms readout each (the simulated camera), ≥ 2 per pose.
    let m = &e.exposure_model;
    assert_eq!(m.source, "forecast");
    assert!((e.camera_overhead_s - e.frames as f64 * 0.02).abs() < 1e-9);
    assert!(e.frames >= 2 * e.poses, "{} frames for {} poses", e.frames, e.poses);
    assert!((m.frames_per_pose - e.frames as f64 / e.poses as f64).abs() < 1e-9);
    // Dark frames come in sets of 4, one set per ladder rung, at most all ten rungs.
    assert_eq!(e.dark_frames % 4, 0);
    assert!(e.dark_frames <= 40);
    // The white-reference step: its move, and 8 brackets of ≥ 2 frames of ≥ 20 ms readout.
    let cal_move = planner.travel(&[gonio::engine::WHITE_POSE], &k.home_ticks()).unwrap();
    assert!(e.calibration_s > cal_move.total_s() + 8.0 * 2.0 * 0.02);
}

#[test]
fn an_unknown_camera_gets_the_assumed_model() {
    let mut c = RigConfig::default_rig();
    c.camera.backend = gonio::config::CameraBackend::Command;
    c.camera.command = Some("cam {exposure_us} {out}".into());
    let planner = Planner::new(&c);
    assert!(planner.forecast.is_none());
    let plan = planner.plan(&StrategySpec::Grid(GridSpec::default())).unwrap();
    let e = plan.estimate.as_ref().unwrap();
    let n = plan.poses.len() as f64;
    // 3 frames × 20 ms a pose, the default assumption.
    assert!((e.exposure_s - n * 3.0 * 0.02).abs() < 1e-9, "{}", e.exposure_s);
    assert_eq!(e.exposure_model.source, "assumed");
    assert!(e.basis.contains("assumed"), "{}", e.basis);
}

/// A glossy test BRDF: a 4° lobe around the mirror direction on a dim diffuse floor.
fn glossy(p: &Pose) -> f64 {
    let wi = p.wi();
    let mirror = DVec3::new(-wi.x, -wi.y, wi.z);
    let a = angle_deg(p.wo(), mirror);
    0.05 + 50.0 * (-(a * a) / (2.0 * 16.0)).exp()
}

fn sample(i: usize, p: &Pose) -> Sample {
    let f = glossy(p);
    Sample {
        plan_index: i as u32,
        nominal: *p,
        measured: *p,
        brdf: [f; 3],
        std: [0.0; 3],
        flags: 0,
        rig_time_s: 0.0,
        budget: Default::default(),
    }
}

/// Distance of two poses in (θi, θo, φd) degrees, φd = |φo − φi| folded into [0°, 180°].
fn iso_distance(a: &Pose, b: &Pose) -> f64 {
    let iso = |p: &Pose| {
        let d = (p.phi_o_deg - p.phi_i_deg).rem_euclid(360.0);
        [p.theta_i_deg, p.theta_o_deg, d.min(360.0 - d)]
    };
    let (x, y) = (iso(a), iso(b));
    ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt()
}

fn near_specular(poses: &[Pose]) -> usize {
    poses
        .iter()
        .filter(|p| {
            let wi = p.wi();
            angle_deg(p.wo(), DVec3::new(-wi.x, -wi.y, wi.z)) < 10.0
        })
        .count()
}

#[test]
fn adaptive_puts_more_poses_at_the_specular_peak_than_a_grid() {
    let c = RigConfig::default_rig();
    let planner = Planner::new(&c);
    let grid = planner.plan(&StrategySpec::Grid(GridSpec::default())).unwrap();
    let budget = grid.poses.len();
    let spec =
        StrategySpec::Adaptive(AdaptiveSpec { budget: budget as u32, ..AdaptiveSpec::default() });
    let first = planner.plan(&spec).unwrap();
    let mut measured: Vec<Sample> =
        first.poses.iter().enumerate().map(|(i, p)| sample(i, p)).collect();
    let k = Kinematics::new(&c);
    for _ in 1..AdaptiveSpec::default().passes {
        let remaining = budget - measured.len();
        let fresh = planner.next_pass(&spec, &measured, remaining);
        assert!(fresh.len() <= remaining);
        for p in &fresh {
            assert!(k.check(p).is_ok(), "{p:?} is unreachable");
            assert!(
                measured.iter().all(|s| iso_distance(&s.measured, p) >= 1.0 - 1e-9),
                "{p:?} repeats a measured pose"
            );
        }
        let n0 = measured.len();
        measured.extend(fresh.iter().enumerate().map(|(i, p)| sample(n0 + i, p)));
    }
    assert!(measured.len() <= budget);
    assert!(
        measured.len() >= budget * 9 / 10,
        "the budget is used: {} of {budget}",
        measured.len()
    );
    let poses: Vec<Pose> = measured.iter().map(|s| s.measured).collect();
    let (adaptive_near, grid_near) = (near_specular(&poses), near_specular(&grid.poses));
    println!(
        "within 10° of specular: adaptive {adaptive_near}, grid {grid_near} (budget {budget})"
    );
    assert!(adaptive_near >= 2 * grid_near, "adaptive {adaptive_near} vs grid {grid_near}");
    assert!(planner.next_pass(&spec, &measured, 0).is_empty());
}
