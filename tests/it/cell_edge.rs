//! A lobe's edge across a cell (issue 19): at grazing angles 10° off specular on the cells
//! study's rig (a glossy plastic, m = 0.1, on a 40 mm patch seen from 200 mm, 4 cells a side)
//! ln R rises by ~9 across the patch past a flat diffuse floor, the cubic over a cell's 3 × 3
//! window does not describe it, and a cell's plain mean is up to 4.6× its centre's value.
//! Captured on the in-process simulator (noise on) and checked against the material at each
//! cell's measured angles: the cells take a narrower surface and their σ covers the truth.

use gonio::plan::Plan;
use gonio::pose::Pose;
use gonio::sample::flags;
use gonio_brdf::{Brdf, Material};

use crate::cell_budget::{capture_run, curved_cells_rig};

/// Seeds pooled (a run's values share one white calibration's error).
const SEEDS: u64 = 3;

/// Before the narrow surfaces (every misfit cell kept its plain mean, flagged PATCH_MODEL),
/// on these six poses with seeds 3000–3002: 88 of 96 cells flagged, RMS relative error 72 %,
/// 94 % within 3σ, worst |z| 35. After, not flaky: over seeds 3000–3019 one at a time (a pool
/// of one), 0–3 of 96 cells flagged, RMS 16.4–21.7 %, 99.31–100 % within 3σ, worst |z| ≤ 3.4
/// (the dim centre of a cell next to pixels e⁹ brighter is noisy: the error is large and so
/// is its σ).
#[test]
fn cells_across_a_lobes_edge_take_a_narrower_surface_and_their_sigma_covers_the_truth() {
    let mut config = curved_cells_rig();
    let mut poses = Vec::new();
    for theta_i in [70.0, 80.0] {
        for theta_o in [60.0, 70.0, 80.0] {
            poses.push(Pose::new(theta_i, 0.0, theta_o, 170.0));
        }
    }
    let plan = Plan::from_poses(poses);
    let base = Material::preset("red-plastic").unwrap();
    let truth = gonio::tradeoff::truth::with_roughness(&base, 0.1).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (mut rel, mut z, mut cells, mut flagged) = (Vec::new(), Vec::new(), 0, 0);
    for seed in 0..SEEDS {
        config.sim.seed = 3000 + seed;
        let samples = capture_run(&config, &truth, &plan, dir.path());
        assert_eq!(samples.len(), 16 * plan.poses.len());
        for (_, s) in &samples {
            cells += 1;
            flagged += usize::from(s.flags & flags::PATCH_MODEL != 0);
            let t = truth.eval(s.measured.wi(), s.measured.wo());
            for ((f, t), sigma) in s.brdf.iter().zip(t).zip(s.std_total()) {
                rel.push((f - t) / t);
                z.push((f - t) / sigma);
            }
        }
    }
    let rms = (rel.iter().map(|e| e * e).sum::<f64>() / rel.len() as f64).sqrt();
    let within_3 = z.iter().filter(|z| z.abs() <= 3.0).count() as f64 / z.len() as f64;
    let worst = z.iter().fold(0.0f64, |w, z| w.max(z.abs()));
    println!(
        "{flagged} of {cells} cells flagged; RMS relative error {:.1} %, within 3σ {:.2} %, \
         worst |z| {worst:.1}",
        100.0 * rms,
        100.0 * within_3
    );
    assert!(flagged * 10 < cells, "{flagged} of {cells} cells flagged");
    assert!(rms < 0.3, "RMS relative error {rms}");
    assert!(within_3 >= 0.99, "within 3σ: {within_3}");
    assert!(worst < 5.0, "a cell at {worst}σ");
}
