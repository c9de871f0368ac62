//! End to end on the in-process simulator (paused clock): plan an in-plane grid of
//! `red-plastic`, capture it with sensor noise on, and compare every sample with the simulator's
//! ground truth — the mounted material evaluated at the sample's actual (encoder) angles — and
//! the calibration constant with the closed form K = g·I/d² of the simulated sensor and light.
//!
//! Ground truth for a sample is the mounted material evaluated at the sample's actual (encoder)
//! angles: the measurement reports the patch-centre value (measure::patch), not the patch mean.
//!
//! The patch is 5 mm here, not the default 20 mm. The lecture's V-cavity G = min(1, …) has a
//! kink where the masking term reaches 1 — in the plane, opposite sides, at θo = (180° + θi)/3
//! (and its reciprocal) — and this grid lands on it exactly: 0/60, 15/65, 30/70, 45/75, 75/45.
//! A smooth (quadratic) patch fit cannot resolve a kink: over a 20 mm patch (±1.4° of
//! incidence) its centre value there is 0.2–0.3 % low, 4–8 standard errors of these very
//! precise values (rendered without noise; a quartic fit still leaves 0.19 %: the bias falls
//! only as the width, not as a power of it). Elsewhere the 20 mm bias stays ≤ 0.13 % (the
//! curvature of the grazing specular peak, 75°/75°). At 5 mm the kink bias is ≈ 0.075 %, under
//! 2σ, the rest negligible. Nothing else is biased: the calibration constant is right to 1e-5
//! without noise, and cos θi is taken at the actual angles.
//!
//! A sample's `std` is its own noise only; against absolute truth a value also carries the
//! white calibration's scale error (common to the whole run, kept in the calibration), so each
//! value is judged by both in quadrature (`Calibration::total_std`).

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, Event, JobControl};
use gonio::plan::{GridSpec, Planner, StrategySpec};
use gonio::store::RunStore;
use gonio_brdf::{Brdf, Material};

fn in_plane_grid() -> StrategySpec {
    StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 15.0,
        theta_o_step_deg: 5.0,
        phi_d_step_deg: 180.0,
        in_plane: true,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    })
}

#[tokio::test(start_paused = true)]
async fn in_plane_grid_on_red_plastic_matches_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = RigConfig::default_rig();
    assert_eq!(config.bus.port, "sim");
    config.sample.size_mm = 5.0;
    let plan = Planner::new(&config).plan(&in_plane_grid()).unwrap();
    assert!(plan.poses.len() > 60, "grid too small: {}", plan.poses.len());
    let mut rig = gonio::rig::Rig::open(&config).await.unwrap();
    let job = CaptureJob {
        plan: plan.clone(),
        out: dir.path().join("run.gonio"),
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, mut rx) = tokio::sync::broadcast::channel(4096);
    let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(summary.outcome, "completed");
    assert_eq!(summary.done, plan.poses.len());

    // Calibration constant against the closed form of the simulator's sensor and light.
    let spec = rig.sim().unwrap().spec().clone();
    let d_m = spec.geometry.light_distance_mm / 1000.0;
    let k_true =
        spec.sensor.gain * spec.light.intensity_w_sr * config.light.intensity / (d_m * d_m);
    for c in 0..3 {
        let k = summary.calibration.as_ref().unwrap().rig_constant[c];
        assert!(
            ((k - k_true) / k_true).abs() < 0.005,
            "channel {c}: K = {k}, closed form {k_true}"
        );
    }

    // Every sample against the truth at its actual angles.
    let truth = Material::preset("red-plastic").unwrap();
    let store = RunStore::open(&job.out).unwrap();
    let samples = store.samples().unwrap();
    assert_eq!(samples.len(), plan.poses.len());
    let (mut within, mut n) = (0, 0);
    let calibration: gonio::measure::Calibration = store.calibration().unwrap().unwrap();
    assert_eq!(Some(&calibration), summary.calibration.as_ref());
    for s in &samples {
        let truth_f = truth.eval(s.measured.wi(), s.measured.wo());
        let sigma = calibration.total_std(s.brdf, s.std);
        for (c, &f) in truth_f.iter().enumerate() {
            n += 1;
            let z = (s.brdf[c] - f) / sigma[c];
            if z.abs() <= 3.0 {
                within += 1;
            } else {
                eprintln!(
                    "index {} ch {c}: measured {} ± {}, truth {} (z = {z:.1}) at {:?}",
                    s.plan_index, s.brdf[c], sigma[c], f, s.measured
                );
            }
        }
    }
    let frac = within as f64 / n as f64;
    assert!(frac >= 0.99, "only {:.1} % of values within 3σ of the truth", 100.0 * frac);
    // Events: one Sample event per pose, ending with Finished.
    let mut sample_events = 0;
    let mut finished = false;
    while let Ok(e) = rx.try_recv() {
        match e {
            Event::Sample(_) => sample_events += 1,
            Event::Finished { .. } => finished = true,
            _ => {}
        }
    }
    assert_eq!(sample_events, plan.poses.len());
    assert!(finished);
}
