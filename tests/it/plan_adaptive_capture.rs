//! An adaptive capture on the simulated rig (paused clock) of `glossy-black`: the engine asks the
//! strategy for refinement passes from the values it measured, and the run ends up with more
//! poses near the specular direction than a grid of the same budget (issue 6). The truth is the
//! geometry of the poses the run file holds, not the planner's intent.

use glam::DVec3;
use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, JobControl};
use gonio::plan::{AdaptiveSpec, GridSpec, Planner, StrategySpec};
use gonio::pose::Pose;
use gonio::store::RunStore;

/// Angle between ωo and the mirror direction of ωi, degrees.
fn off_specular_deg(p: &Pose) -> f64 {
    let wi = p.wi();
    let mirror = DVec3::new(-wi.x, -wi.y, wi.z);
    p.wo().dot(mirror).clamp(-1.0, 1.0).acos().to_degrees()
}

fn near_specular(poses: &[Pose], within_deg: f64) -> usize {
    poses.iter().filter(|p| off_specular_deg(p) < within_deg).count()
}

#[tokio::test(start_paused = true)]
async fn adaptive_capture_of_glossy_black_concentrates_at_the_specular_peak() {
    let mut config = RigConfig::default_rig();
    config.sim.material = "glossy-black".into();
    let planner = Planner::new(&config);
    let grid = planner
        .plan(&StrategySpec::Grid(GridSpec {
            theta_i_step_deg: 15.0,
            theta_o_step_deg: 15.0,
            phi_d_step_deg: 45.0,
            in_plane: false,
            theta_max_deg: None,
            phi_i_step_deg: None,
        }))
        .unwrap();
    let budget = grid.poses.len();
    let spec = StrategySpec::Adaptive(AdaptiveSpec {
        coarse: GridSpec {
            theta_i_step_deg: 30.0,
            theta_o_step_deg: 30.0,
            phi_d_step_deg: 60.0,
            in_plane: false,
            theta_max_deg: None,
            phi_i_step_deg: None,
        },
        passes: 4,
        budget: budget as u32,
    });
    let plan = planner.plan(&spec).unwrap();
    let coarse = plan.poses.len();
    assert!(coarse < budget / 2, "coarse pass {coarse} of budget {budget}");

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("adaptive.gonio");
    let mut rig = gonio::rig::Rig::open(&config).await.unwrap();
    let job = CaptureJob {
        plan,
        out: out.clone(),
        label: "glossy-black".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(16);
    let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(summary.outcome, "completed");

    let store = RunStore::open(&out).unwrap();
    let samples = store.samples().unwrap();
    let measured: Vec<Pose> = samples.iter().map(|s| s.measured).collect();
    assert!(measured.len() > coarse, "the engine ran refinement passes");
    assert!(measured.len() <= budget, "{} poses exceed the budget {budget}", measured.len());
    assert!(measured.len() >= budget * 9 / 10, "budget used: {} of {budget}", measured.len());
    assert_eq!(store.plan_poses().unwrap().len(), measured.len(), "every plan pose measured");

    // Off-specular angle histograms in 5° bins (the last bin: 45° and more).
    let hist = |poses: &[Pose]| {
        let mut h = [0usize; 10];
        for p in poses {
            h[((off_specular_deg(p) / 5.0) as usize).min(9)] += 1;
        }
        h
    };
    eprintln!("off-specular, 5° bins: adaptive {:?}", hist(&measured));
    eprintln!("off-specular, 5° bins: grid     {:?}", hist(&grid.poses));
    // "Near" is the lobe and its flanks: glossy-black's m = 0.08 is a lobe ~5° wide, and the
    // refinement puts poses where f changes fastest — on the flanks more than at the peak.
    for within in [10.0, 15.0] {
        let (a, g) = (near_specular(&measured, within), near_specular(&grid.poses, within));
        eprintln!("within {within}° of specular: adaptive {a}, grid {g} (budget {budget})");
        assert!(a >= 2 * g, "within {within}°: adaptive {a} vs grid {g}");
    }
}
