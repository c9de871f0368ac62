//! The plan's rig-time estimate against the simulator: the same plan captured on the in-process
//! simulated rig (paused clock) takes the estimated rig time within 2 % (issue 6).

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, JobControl};
use gonio::plan::{GridSpec, Planner, RusinkiewiczSpec, StrategySpec};

async fn rig_time_vs_estimate(spec: StrategySpec) -> (f64, f64, usize) {
    rig_time_vs_estimate_on(RigConfig::default_rig(), spec).await
}

/// (rig time, estimate, poses) of `spec` planned for and captured on `config`'s in-process rig.
pub(crate) async fn rig_time_vs_estimate_on(
    config: RigConfig,
    spec: StrategySpec,
) -> (f64, f64, usize) {
    let dir = tempfile::tempdir().unwrap();
    let plan = Planner::new(&config).plan(&spec).unwrap();
    let estimate = plan.estimate.clone().unwrap();
    let mut rig = gonio::rig::Rig::open(&config).await.unwrap();
    let job = CaptureJob {
        plan: plan.clone(),
        out: dir.path().join("run.gonio"),
        label: config.sim.material.clone(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(16);
    let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(summary.outcome, "completed");
    (summary.rig_time_s, estimate.total_s, plan.poses.len())
}

#[tokio::test(start_paused = true)]
async fn grid_estimate_matches_the_simulated_rig_time_within_2_percent() {
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 15.0,
        theta_o_step_deg: 15.0,
        phi_d_step_deg: 45.0,
        in_plane: false,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    });
    let (rig, est, n) = rig_time_vs_estimate(spec).await;
    eprintln!(
        "grid: {n} poses, rig {rig:.1} s, estimate {est:.1} s ({:+.2} %)",
        100.0 * (est - rig) / rig
    );
    assert!(((est - rig) / rig).abs() < 0.02, "estimate {est:.1} s vs rig time {rig:.1} s");
}

#[tokio::test(start_paused = true)]
async fn rusinkiewicz_estimate_matches_the_simulated_rig_time_within_2_percent() {
    let spec = StrategySpec::Rusinkiewicz(RusinkiewiczSpec {
        theta_h_bins: 8,
        theta_d_bins: 6,
        phi_d_bins: 4,
        phi_h_bins: None,
    });
    let (rig, est, n) = rig_time_vs_estimate(spec).await;
    eprintln!(
        "rusinkiewicz: {n} poses, rig {rig:.1} s, estimate {est:.1} s ({:+.2} %)",
        100.0 * (est - rig) / rig
    );
    assert!(((est - rig) / rig).abs() < 0.02, "estimate {est:.1} s vs rig time {rig:.1} s");
}

/// A darker, glossier sample: brackets climb to long exposures off the peak and drop to short
/// ones on it, so the forecast is tested away from red-plastic's mid-range exposures.
#[tokio::test(start_paused = true)]
async fn glossy_black_estimate_matches_the_simulated_rig_time_within_2_percent() {
    let mut config = RigConfig::default_rig();
    config.sim.material = "glossy-black".into();
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 20.0,
        theta_o_step_deg: 10.0,
        phi_d_step_deg: 60.0,
        in_plane: false,
        theta_max_deg: Some(70.0),
        phi_i_step_deg: None,
    });
    let (rig, est, n) = rig_time_vs_estimate_on(config, spec).await;
    eprintln!(
        "glossy-black grid: {n} poses, rig {rig:.1} s, estimate {est:.1} s ({:+.2} %)",
        100.0 * (est - rig) / rig
    );
    assert!(((est - rig) / rig).abs() < 0.02, "estimate {est:.1} s vs rig time {rig:.1} s");
}
