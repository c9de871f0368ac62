//! Honest σ for every cell and the angle part a patch cannot bound (issue 19 on issue 15):
//! captures on the in-process simulator (noise on) checked against its ground truth — a
//! strongly curved case (a glossy plastic, m = 0.1, on a 40 mm patch with the camera at 200 mm,
//! 4 cells a side: a cell spans ~2.8° of ωo) and a grazing camera (θo = 80°) on a rough plastic
//! with backlash, where the patch cannot see the value's slope and the sample must be flagged.

use glam::DVec3;
use gonio::config::{RigConfig, SimNoise};
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::pose::Pose;
use gonio::sample::{flags, Sample};
use gonio::store::RunStore;
use gonio_brdf::{Brdf, CookTorrance, Diffuse, FresnelKind, Material, Normalization};

/// Captures `plan` with `config` (its `sim.material` a file written here) into `dir` and
/// returns every sample of the run (the cells when it has cells) with its cell index.
pub(crate) fn capture_run(
    config: &RigConfig,
    material: &Material,
    plan: &Plan,
    dir: &std::path::Path,
) -> Vec<(Option<u32>, Sample)> {
    let mut config = config.clone();
    let file = dir.join("material.toml");
    std::fs::write(&file, material.to_toml_string().unwrap()).unwrap();
    config.sim.material = file.display().to_string();
    let out = dir.join(format!("s{}.gonio", config.sim.seed));
    crate::capture_support::Capture::new(&config, plan, &out).label("t").run_paused();
    RunStore::open(&out).unwrap().samples_with_cells().unwrap()
}

/// red-plastic at m = 0.1 (the cells study's `glossy`).
fn glossy() -> Material {
    let base = Material::preset("red-plastic").unwrap();
    gonio::tradeoff::truth::with_roughness(&base, 0.1).unwrap()
}

/// z = (f − truth)/σ_total per channel of every sample that carries none of `skip`, the
/// truth at its measured angles.
fn z_scores(samples: &[(Option<u32>, Sample)], truth: &dyn Brdf, skip: u32) -> Vec<f64> {
    let mut z = Vec::new();
    for (_, s) in samples.iter().filter(|(_, s)| s.flags & skip == 0) {
        let t = truth.eval(s.measured.wi(), s.measured.wo());
        for ((f, t), sigma) in s.brdf.iter().zip(t).zip(s.std_total()) {
            z.push((f - t) / sigma);
        }
    }
    z
}

fn spread(z: &[f64]) -> f64 {
    let m = z.iter().sum::<f64>() / z.len() as f64;
    (z.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (z.len() as f64 - 1.0)).sqrt()
}

fn within_3(z: &[f64]) -> f64 {
    z.iter().filter(|z| z.abs() <= 3.0).count() as f64 / z.len() as f64
}

/// The mean of the truth over cell (i, j)'s pixels against its value at the cell's centre,
/// relative, green: the bias a cell's plain mean would carry. Written out from the simulated
/// camera's convention (pixel (x, y) of the 32 × 32 region sees the patch point
/// ((x + ½)/32 − ½, (y + ½)/32 − ½) · a; light and camera along the pose's encoder directions
/// at d_l and d_c; irradiance cos θi'/r'²), not from the controller's `PatchGeometry`.
fn cell_mean_bias(
    truth: &dyn Brdf,
    pose: &Pose,
    cell: u32,
    n: u32,
    a: f64,
    dl: f64,
    dc: f64,
) -> f64 {
    let px = 32 / n;
    let (i, j) = (cell % n, cell / n);
    let sees = |x: f64, y: f64| pixel_rate(truth, pose, (x, y), a, dl, dc)[1];
    let mut mean = 0.0;
    for y in j * px..(j + 1) * px {
        for x in i * px..(i + 1) * px {
            mean += sees(f64::from(x) + 0.5, f64::from(y) + 0.5);
        }
    }
    mean /= f64::from(px * px);
    let centre =
        sees(f64::from(i * px) + f64::from(px) / 2.0, f64::from(j * px) + f64::from(px) / 2.0);
    mean / centre - 1.0
}

/// The rate pixel (x, y) (a point of it: x + ½ is its centre) of the simulated camera's 32 × 32
/// region sees, up to the light's intensity and the sensor's gain, per channel: f(ωi', ωo') ·
/// cos θi'/r'² at the patch point ((x/32 − ½) · a, (y/32 − ½) · a) of a patch of side `a`, the
/// light and the camera along the pose's directions at `dl` and `dc` (mm).
pub(crate) fn pixel_rate(
    truth: &dyn Brdf,
    pose: &Pose,
    (x, y): (f64, f64),
    a: f64,
    dl: f64,
    dc: f64,
) -> [f64; 3] {
    let p = DVec3::new((x / 32.0 - 0.5) * a, (y / 32.0 - 0.5) * a, 0.0);
    let l = pose.wi() * dl - p;
    let wi = l.normalize();
    let wo = (pose.wo() * dc - p).normalize();
    truth.eval(wi, wo).map(|f| f * wi.z / l.length_squared())
}

/// The strongly curved rig: a 40 mm patch seen from 200 mm, 4 cells a side, sensor noise on.
pub(crate) fn curved_cells_rig() -> RigConfig {
    let mut config = RigConfig::default_rig();
    config.sample.size_mm = 40.0;
    config.camera.distance_mm = 200.0;
    config.measure.cells = 4;
    config.sim.noise = SimNoise::On;
    config
}

/// Seeds pooled per test (a run's values share one white calibration's error, so one run
/// alone is too few for a share of 99 %).
const SEEDS: u64 = 5;

/// The strongly curved case: on the 40 mm patch seen from 200 mm with 4 cells a side, the
/// plain mean of a cell near the glossy lobe is off its centre's value by many σ (the
/// computed bias above, from the truth); each cell's value, corrected to its stated angles by
/// its local surface, and its budget cover the truth: z's spread within 0.9…1.15 and ≥ 99 %
/// within 3σ over 5 seeds (before the correction, on the cells study's adaptive 300-pose plan:
/// 95.4 %, spread 1.6). Not flaky: over seeds 1000–1049 in 10 pools of 5, the pools gave
/// 99.44–99.65 % within 3σ and spreads 0.971–1.005.
#[test]
fn cells_on_a_strongly_curved_lobe_are_corrected_to_their_angles_and_their_sigma_covers() {
    let mut config = curved_cells_rig();
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 20.0,
        theta_o_step_deg: 10.0,
        phi_d_step_deg: 180.0,
        in_plane: true,
        theta_max_deg: Some(70.0),
        phi_i_step_deg: None,
    });
    let plan = Planner::new(&config).plan(&spec).unwrap();
    let truth = glossy();
    let dir = tempfile::tempdir().unwrap();
    let (mut z, mut biased, mut cells) = (Vec::new(), 0, 0);
    let not_values = flags::OCCLUDED | flags::SATURATED;
    for seed in 0..SEEDS {
        config.sim.seed = 1000 + seed;
        let samples = capture_run(&config, &truth, &plan, dir.path());
        assert_eq!(samples.len(), 16 * plan.poses.len());
        z.extend(z_scores(&samples, &truth, u32::MAX));
        let poses = RunStore::open(dir.path().join(format!("s{}.gonio", config.sim.seed)))
            .unwrap()
            .pose_samples()
            .unwrap();
        for (cell, s) in samples.iter().filter(|(_, s)| s.flags & not_values == 0) {
            let pose = poses.iter().find(|p| p.plan_index == s.plan_index).unwrap();
            let bias = cell_mean_bias(&truth, &pose.measured, cell.unwrap(), 4, 40.0, 500.0, 200.0);
            cells += 1;
            biased += usize::from(bias.abs() > 3.0 * s.std[1] / s.brdf[1]);
        }
    }
    let flagged = cells - z.len() / 3;
    let (sd, w3) = (spread(&z), within_3(&z));
    println!(
        "{cells} cells, {flagged} flagged; plain mean beyond 3σ of its centre: {biased}; \
         corrected: spread {sd:.3}, within 3σ {:.2} %",
        100.0 * w3
    );
    assert!(biased * 10 > cells, "a strongly curved case: {biased} of {cells} cells biased");
    assert!(flagged * 10 < cells, "{flagged} of {cells} cells flagged");
    assert!((0.9..1.15).contains(&sd), "spread of z: {sd}");
    assert!(w3 >= 0.99, "within 3σ: {w3}");
}

/// A rough plastic (the coverage study's m 0.5, n 1.3).
fn rough_plastic() -> Material {
    CookTorrance {
        kd: [0.08, 0.21, 0.33],
        ks: [0.6; 3],
        roughness: 0.5,
        ior: 1.3,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
    .into()
}

/// The grazing camera: with 0.05° of backlash on every axis, a camera at θo = 80° turns ωo
/// by only cos θo/d_c per mm across the patch, so the patch cannot measure the value's slope
/// along θo (the budget's estimate ~0.4 per radian, the truth's 7.6) and the sample is
/// flagged ANGLE_UNBOUNDED; no unflagged sample is beyond 5σ, samples at moderate angles are
/// not flagged, and an exact drive flags nothing. Over seeds 2000–2049 in 10 pools of 5: every
/// grazing sample flagged in each, no moderate one, worst unflagged |z| 2.0–3.4 (the flagged
/// grazing samples reach 4.5–5.3σ: the flag is needed there).
#[test]
fn a_grazing_cameras_angle_part_is_flagged_where_the_patch_cannot_see_its_slope() {
    let mut config = RigConfig::default_rig();
    config.sim.noise = SimNoise::On;
    let mut poses = Vec::new();
    for theta_i in [20.0, 40.0, 60.0] {
        for (theta_o, phi_o) in [(80.0, 180.0), (80.0, 0.0), (20.0, 180.0), (40.0, 180.0)] {
            poses.push(Pose::new(theta_i, 0.0, theta_o, phi_o));
        }
    }
    let plan = Plan::from_poses(poses);
    let truth = rough_plastic();
    let dir = tempfile::tempdir().unwrap();
    let exact = capture_run(&config, &truth, &plan, dir.path());
    assert!(exact.iter().all(|(_, s)| s.flags & flags::ANGLE_UNBOUNDED == 0), "exact drive");
    for a in &mut config.axes {
        a.backlash_deg = 0.05;
    }
    let (mut grazing, mut grazing_flagged, mut moderate, mut moderate_flagged) = (0, 0, 0, 0);
    let mut worst_unflagged: f64 = 0.0;
    for seed in 0..SEEDS {
        config.sim.seed = 2000 + seed;
        let samples = capture_run(&config, &truth, &plan, dir.path());
        for (_, s) in &samples {
            let unbounded = s.flags & flags::ANGLE_UNBOUNDED != 0;
            if s.measured.theta_o_deg > 75.0 {
                grazing += 1;
                grazing_flagged += usize::from(unbounded);
            } else {
                moderate += 1;
                moderate_flagged += usize::from(unbounded);
            }
        }
        let z = z_scores(&samples, &truth, u32::MAX);
        worst_unflagged = z.iter().fold(worst_unflagged, |w, z| w.max(z.abs()));
    }
    println!(
        "grazing: {grazing_flagged} of {grazing} flagged; moderate: {moderate_flagged} of \
         {moderate}; worst unflagged |z| {worst_unflagged:.2}"
    );
    assert_eq!(grazing_flagged, grazing, "every grazing camera's sample is flagged");
    assert!(moderate_flagged * 2 < moderate, "{moderate_flagged} of {moderate} moderate");
    assert!(worst_unflagged <= 5.0, "an unflagged sample at {worst_unflagged}σ");
}
