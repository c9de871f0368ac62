//! Plans over four axes (issue 18 point 3): anisotropic grid, Rusinkiewicz and adaptive
//! strategies choose φi as well; a three-axis rig refuses them by name; on a rig with a sample
//! rotation stage every pose is split among the four axes, and the estimate — the stage's moves
//! counted — matches the in-process simulated capture's rig time.

use std::collections::HashSet;

use gonio::config::{Coordinate, RigConfig};
use gonio::plan::{
    bounds, grid, AdaptiveSpec, GridSpec, PlanError, Planner, RusinkiewiczSpec, StrategySpec,
};
use gonio::pose::Pose;

/// The four-axis default rig (`gonio init --axes 4`: a sample rotation stage on ID 4).
fn four_axis_rig() -> RigConfig {
    let c = RigConfig::default_rig_four_axes();
    assert_eq!(c.axes[3].coordinate, Coordinate::SamplePhi);
    c
}

fn aniso_grid(step_i: f64, step_o: f64, step_pi: f64, step_pd: f64, in_plane: bool) -> GridSpec {
    GridSpec {
        theta_i_step_deg: step_i,
        theta_o_step_deg: step_o,
        phi_d_step_deg: step_pd,
        in_plane,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: Some(step_pi),
    }
}

/// The directions of a pose turned by a half turn about the normal, as a key that identifies
/// a measurement geometry up to the symmetry (θ = 0 directions have no azimuth).
fn key(p: &Pose, half_turn: bool) -> [i64; 4] {
    let turn = if half_turn { 180.0 } else { 0.0 };
    let az = |theta: f64, phi: f64| {
        if theta.abs() < 1e-9 {
            0
        } else {
            ((phi + turn).rem_euclid(360.0) * 1e6).round() as i64 % 360_000_000
        }
    };
    [
        (p.theta_i_deg * 1e6).round() as i64,
        az(p.theta_i_deg, p.phi_i_deg),
        (p.theta_o_deg * 1e6).round() as i64,
        az(p.theta_o_deg, p.phi_o_deg),
    ]
}

/// The closed-form count is the generated count; no two poses measure the same geometry, not
/// even up to the half turn the grid relies on; φi stays in [0°, 180°).
#[test]
fn anisotropic_grids_count_in_closed_form_and_cover_each_geometry_once() {
    for spec in [
        aniso_grid(15.0, 15.0, 30.0, 45.0, false),
        aniso_grid(25.0, 10.0, 45.0, 60.0, false),
        aniso_grid(15.0, 15.0, 30.0, 45.0, true),
        aniso_grid(20.0, 25.0, 50.0, 70.0, true),
    ] {
        let poses = grid::poses(&spec, 80.0).unwrap();
        assert_eq!(poses.len() as f64, grid::pose_count(&spec, 75.0), "{spec:?}");
        assert!(bounds::first_duplicate(&poses).is_none(), "{spec:?}");
        let mut seen = HashSet::new();
        for p in &poses {
            assert!((0.0..180.0).contains(&p.phi_i_deg), "{p:?}");
            assert!(seen.insert(key(p, false)), "{p:?} twice");
            assert!(!seen.contains(&key(p, true)) || key(p, true) == key(p, false), "{p:?}");
        }
        let isotropic = GridSpec { phi_i_step_deg: None, ..spec.clone() };
        let iso = grid::poses(&isotropic, 80.0).unwrap();
        assert!(poses.len() > iso.len(), "{spec:?}: {} vs {}", poses.len(), iso.len());
    }
    // Every (φi, φd) of the full grid is there: 12 · 8 of them at θi = θo = 30°.
    let poses = grid::poses(&aniso_grid(30.0, 30.0, 15.0, 45.0, false), 80.0).unwrap();
    let at_30 = poses.iter().filter(|p| p.theta_i_deg == 30.0 && p.theta_o_deg == 30.0).count();
    assert_eq!(at_30, 12 * 8);
}

/// A rig without a sample stage or light azimuth refuses every anisotropic strategy before it
/// makes a pose, naming the parameter; the same strategies without it plan as before.
#[test]
fn a_three_axis_rig_refuses_an_anisotropic_plan_by_name() {
    let planner = Planner::new(&RigConfig::default_rig());
    let grid = aniso_grid(15.0, 15.0, 30.0, 45.0, false);
    let rus = RusinkiewiczSpec { phi_h_bins: Some(4), ..RusinkiewiczSpec::default() };
    let adaptive = AdaptiveSpec { coarse: grid.clone(), ..AdaptiveSpec::default() };
    for (spec, field) in [
        (StrategySpec::Grid(grid.clone()), "phi_i_step_deg"),
        (StrategySpec::Rusinkiewicz(rus.clone()), "phi_h_bins"),
        (StrategySpec::Adaptive(adaptive), "phi_i_step_deg"),
    ] {
        let e = planner.plan(&spec).unwrap_err();
        assert!(matches!(e, PlanError::NeedsAzimuthAxis { .. }), "{e:?}");
        let text = e.to_string();
        assert!(text.contains(field) && text.contains("sample_phi"), "{text}");
    }
    let iso = StrategySpec::Grid(GridSpec { phi_i_step_deg: None, ..grid });
    assert!(planner.plan(&iso).is_ok());
    let iso = StrategySpec::Rusinkiewicz(RusinkiewiczSpec { phi_h_bins: None, ..rus });
    assert!(planner.plan(&iso).is_ok());
}

/// On four axes nothing is rejected for want of an axis, every pose's joint angles give back
/// the pose, and the Rusinkiewicz φh bins are where they say.
#[test]
fn a_four_axis_rig_reaches_anisotropic_poses_through_its_sample_stage() {
    let planner = Planner::new(&four_axis_rig());
    let rus =
        RusinkiewiczSpec { theta_h_bins: 6, theta_d_bins: 5, phi_d_bins: 4, phi_h_bins: Some(6) };
    for spec in [
        StrategySpec::Grid(aniso_grid(15.0, 15.0, 30.0, 45.0, false)),
        StrategySpec::Rusinkiewicz(rus),
    ] {
        let plan = planner.plan(&spec).unwrap();
        assert!(plan.rejected.iter().all(|r| r.reason.rule() != "no_axis"), "{:?}", plan.rejected);
        assert!(plan.poses.iter().any(|p| p.phi_i_deg > 1.0), "no pose turns the sample");
        let k = &planner.kinematics;
        let mut stage_angles = HashSet::new();
        for p in &plan.poses {
            let ticks = k.to_ticks(p, &k.home_ticks()).unwrap();
            let back = k.to_pose(&ticks);
            let d = gonio_brdf::coords::to_half_diff(p.wi(), p.wo()).unwrap();
            let e = gonio_brdf::coords::to_half_diff(back.wi(), back.wo()).unwrap();
            assert!((d.theta_h - e.theta_h).abs() < 1e-3, "{p:?} → {back:?}");
            assert!(p.wi().angle_between(back.wi()) < 0.2f64.to_radians(), "{p:?} → {back:?}");
            assert!(p.wo().angle_between(back.wo()) < 0.2f64.to_radians(), "{p:?} → {back:?}");
            stage_angles.insert(ticks[3]);
        }
        assert!(stage_angles.len() > 3, "the stage hardly moves: {stage_angles:?}");
    }
    // φh bin centres: (k + ½)·180°/n for an anisotropic Rusinkiewicz plan.
    let spec =
        RusinkiewiczSpec { theta_h_bins: 3, theta_d_bins: 2, phi_d_bins: 2, phi_h_bins: Some(3) };
    let poses = gonio::plan::rusinkiewicz::poses(&spec).unwrap();
    assert_eq!(poses.len(), 3 * 2 * 2 * 3);
    for (i, (_, p)) in poses.iter().enumerate() {
        let hd = gonio_brdf::coords::to_half_diff(p.wi(), p.wo()).unwrap();
        let want = (i % 3) as f64 * 60.0 + 30.0;
        let got = hd.phi_h.to_degrees().rem_euclid(360.0);
        assert!((got - want).abs() < 1e-6, "pose {i}: φh {got} vs {want}");
    }
}

/// The estimate counts the stage's moves: an anisotropic grid captured on the in-process
/// simulated four-axis rig (paused clock) takes its estimated rig time within 2 %, as the
/// three-axis plans do (`plan_estimate`, whose capture this is).
#[tokio::test(start_paused = true)]
async fn the_four_axis_estimate_matches_the_simulated_rig_time() {
    let spec = StrategySpec::Grid(aniso_grid(25.0, 25.0, 60.0, 90.0, false));
    let (rig_s, est, n) =
        crate::plan_estimate::rig_time_vs_estimate_on(four_axis_rig(), spec).await;
    eprintln!(
        "four-axis grid: {n} poses, rig {rig_s:.1} s, estimate {est:.1} s ({:+.2} %)",
        100.0 * (est - rig_s) / rig_s
    );
    assert!(((est - rig_s) / rig_s).abs() < 0.02, "estimate {est:.1} s vs rig time {rig_s:.1} s");
}
