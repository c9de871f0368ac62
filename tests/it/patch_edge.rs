//! A lobe's edge across the one-cell patch: at grazing angles 10° off specular on the cells
//! study's rig with one cell (a glossy plastic, m = 0.1, on a 40 mm patch seen from 200 mm)
//! the quadratic over the whole region does not describe its pixels and its centre value was
//! far off (negative at θi = θo = 80°). Captured on the in-process simulator (noise on) and
//! checked against the material at each sample's measured angles: the value is read off a
//! narrower surface centred on the patch, unflagged, and its σ covers the truth.

use gonio::plan::Plan;
use gonio::pose::Pose;
use gonio::sample::{flags, Sample};
use gonio_brdf::{Brdf, Material};

use crate::cell_budget::{capture_run, curved_cells_rig};

/// Seeds pooled (a run's values share one white calibration's error).
const SEEDS: u64 = 3;

/// The grazing poses near specular (as `cell_edge`'s) and a spread of ordinary ones.
pub(crate) fn poses() -> (Vec<Pose>, Vec<Pose>) {
    let mut grazing = Vec::new();
    for theta_i in [70.0, 80.0] {
        for theta_o in [60.0, 70.0, 80.0] {
            grazing.push(Pose::new(theta_i, 0.0, theta_o, 170.0));
        }
    }
    let mut ordinary = Vec::new();
    for theta_i in [0.0, 20.0, 40.0, 60.0] {
        for (theta_o, phi_o) in [(10.0, 180.0), (30.0, 180.0), (50.0, 150.0), (40.0, 90.0)] {
            ordinary.push(Pose::new(theta_i, 0.0, theta_o, phi_o));
        }
    }
    (grazing, ordinary)
}

/// red-plastic at m = 0.1 (the cells study's `glossy`).
pub(crate) fn glossy() -> Material {
    let base = Material::preset("red-plastic").unwrap();
    gonio::tradeoff::truth::with_roughness(&base, 0.1).unwrap()
}

/// What a set of samples says against the truth at their measured angles: how many are
/// flagged PATCH_MODEL, and over the others' channels the RMS relative error, the share
/// within 3σ (σ the total) and the worst |z|.
#[derive(Debug, Default)]
pub(crate) struct Against {
    pub samples: usize,
    pub flagged: usize,
    pub rms: f64,
    pub within_3: f64,
    pub worst: f64,
}

pub(crate) fn against<'a>(samples: impl Iterator<Item = &'a Sample>, truth: &dyn Brdf) -> Against {
    let (mut rel, mut z, mut out) = (Vec::new(), Vec::new(), Against::default());
    for s in samples {
        out.samples += 1;
        if s.flags & flags::PATCH_MODEL != 0 {
            out.flagged += 1;
            continue;
        }
        let t = truth.eval(s.measured.wi(), s.measured.wo());
        for ((f, t), sigma) in s.brdf.iter().zip(t).zip(s.std_total()) {
            rel.push((f - t) / t);
            z.push((f - t) / sigma);
        }
    }
    let n = rel.len().max(1) as f64;
    out.rms = (rel.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    out.within_3 = z.iter().filter(|z| z.abs() <= 3.0).count() as f64 / n;
    out.worst = z.iter().fold(0.0f64, |w, z| w.max(z.abs()));
    out
}

/// Captures the grazing and the ordinary poses at one cell with `seed`: their samples apart.
pub(crate) fn capture(seed: u64, dir: &std::path::Path) -> (Vec<Sample>, Vec<Sample>) {
    let mut config = curved_cells_rig();
    config.measure.cells = 1;
    config.sim.seed = seed;
    let (grazing, ordinary) = poses();
    let n = grazing.len();
    let plan = Plan::from_poses(grazing.into_iter().chain(ordinary).collect());
    let samples = capture_run(&config, &glossy(), &plan, dir);
    assert_eq!(samples.len(), plan.poses.len());
    samples.into_iter().map(|(_, s)| s).partition(|s| (s.plan_index as usize) < n)
}

/// Before the narrow surfaces (the quadratic's centre kept, flagged PATCH_MODEL), seeds
/// 3000–3019 one at a time: all 6 grazing samples flagged in every run (values down to −4.3
/// against a truth of 0.16) and 6–9 of the 16 ordinary ones (RMS relative error over all 16:
/// 1.47–1.62 %); this test on the old code: 18 of 18 grazing and 20 of 48 ordinary flagged.
/// After, not flaky: over seeds 3000–3019 one at a time (a pool of one), 0–1 of the 6 grazing
/// samples flagged (θi = θo = 80°, where a dim channel's centre is within its noise of 0 and
/// every narrow value ≤ 0), the others' RMS 11.6–53.6 %, 93.3–100 % within 3σ, worst |z| ≤ 3.8;
/// of the 16 ordinary ones 4–7 flagged (their bias dominates but the quartic describes them:
/// the estimate stands, as the fit's patch forward model expects), the others' RMS 0.10–0.37 %,
/// ≥ 96.7 % within 3σ, worst |z| ≤ 3.6. This pool (3000–3002): grazing 2 of 18 flagged, RMS
/// 20.8 %, 95.8 % within 3σ, worst 3.7; ordinary 13 of 48 flagged, 0.25 %, 99.0 %, 3.6.
#[test]
fn a_one_cell_patch_across_a_lobes_edge_takes_a_narrower_surface_and_its_sigma_covers() {
    let truth = glossy();
    let dir = tempfile::tempdir().unwrap();
    let (mut grazing, mut ordinary) = (Vec::new(), Vec::new());
    for seed in 0..SEEDS {
        let (g, o) = capture(3000 + seed, dir.path());
        grazing.extend(g);
        ordinary.extend(o);
    }
    let (g, o) = (against(grazing.iter(), &truth), against(ordinary.iter(), &truth));
    println!("grazing {g:?}\nordinary {o:?}");
    assert!(g.flagged * 4 <= g.samples, "{g:?}");
    assert!(g.rms < 0.6 && g.within_3 >= 0.9 && g.worst < 6.0, "{g:?}");
    assert!(o.rms < 0.006 && o.within_3 >= 0.95 && o.worst < 5.0, "{o:?}");
}
