//! Round trip on the simulator (issue 8): capture a preset on the in-process simulated rig
//! (paused clock, default sensor noise), fit it, and compare every fitted parameter with the
//! preset's true value — within its reported 3σ and within 5 % for m, n, kd and ks — and check
//! that `auto` picks Lambert for the white reference and Cook–Torrance for red-plastic.
//!
//! The reported σ has two parts: the statistical one, from the samples' own independent noise,
//! and the calibration one — the white reference's scale error ε_c, one factor (1 + ε_c) on
//! every value of channel c of the run, which no number of samples averages away. The store
//! keeps the calibration; `fit_calibrated` carries ε onto the parameters.

use std::collections::BTreeMap;

use gonio::config::RigConfig;
use gonio::fit::{fit, fit_calibrated, FitModel, ModelChoice};
use gonio::measure::Calibration;
use gonio::plan::{GridSpec, Planner, StrategySpec};
use gonio::sample::Sample;
use gonio::store::RunStore;

/// A capture of `material` on the default rig changed by `setup`, over a 10° grid (θ ≤ 75°,
/// φd every 45°), completed: the run file (in the returned directory).
pub(crate) async fn capture_grid(
    material: &str,
    setup: impl FnOnce(&mut RigConfig),
) -> (tempfile::TempDir, RunStore) {
    let dir = tempfile::tempdir().unwrap();
    let mut config = RigConfig::default_rig();
    config.sim.material = material.into();
    setup(&mut config);
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 10.0,
        theta_o_step_deg: 10.0,
        phi_d_step_deg: 45.0,
        in_plane: false,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    });
    let plan = Planner::new(&config).plan(&spec).unwrap();
    let out = dir.path().join("run.gonio");
    crate::capture_support::Capture::new(&config, &plan, &out).run().await;
    let store = RunStore::open(&out).unwrap();
    (dir, store)
}

/// The run's samples and its white calibration, as the store keeps them, of a capture of
/// `material` on the default rig changed by `setup`.
async fn captured_run(
    material: &str,
    setup: impl FnOnce(&mut RigConfig),
) -> (Vec<Sample>, Calibration) {
    let (_dir, store) = capture_grid(material, setup).await;
    let calibration = Calibration::from_stored(&store.calibration().unwrap().unwrap()).unwrap();
    (store.samples().unwrap(), calibration)
}

async fn captured(material: &str) -> Vec<Sample> {
    captured_run(material, |_| ()).await.0
}

/// red-plastic: kd = (0.50, 0.05, 0.04), ks = 0.5, m = 0.2, n = 1.5 (brdf/src/presets.rs).
const RED_PLASTIC: [(&str, f64); 6] =
    [("kd_r", 0.50), ("kd_g", 0.05), ("kd_b", 0.04), ("ks", 0.5), ("roughness", 0.2), ("ior", 1.5)];

async fn red_plastic_fit() -> BTreeMap<String, gonio::fit::ParamEstimate> {
    let samples = captured("red-plastic").await;
    fit(&samples, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap().report.params
}

#[tokio::test(start_paused = true)]
async fn red_plastic_fit_recovers_the_material_within_5_percent() {
    let params = red_plastic_fit().await;
    for (name, t) in RED_PLASTIC {
        let p = params.get(name).unwrap_or_else(|| panic!("no parameter {name}: {params:?}"));
        assert!(
            ((p.value - t) / t).abs() <= 0.05,
            "{name} = {}, truth {t}: more than 5 % off",
            p.value
        );
    }
}

/// The measured patch for the 3σ round trip: 5 mm, not the default 20 mm. With every parameter
/// known to ~1e-4 relative, the 20 mm patch's own systematic shows: the patch-centre estimate
/// (measure::patch, a smooth fit over the patch) cannot follow the kink of the lecture's
/// V-cavity G = min(1, …) where masking reaches 1 (in the plane, opposite sides, at
/// θo = (180° + θi)/3), and is 0.2–0.3 % low there (tests/capture_e2e.rs has the figures). The
/// fit then comes out biased in the specular parameters, by 1–3σ and always the same way: over
/// seeds 1–10 with 20 mm, ks z = −0.4…−2.8, roughness −0.3…−3.5 (seed 8 fails), ior
/// +0.6…+2.5. At 5 mm that bias is 3–4× smaller, and the same seeds give |z| ≤ 2.7 with no
/// consistent sign in ks, m or n. The 5 % test above keeps the default patch. These fits use
/// point values (`fit_calibrated`); with the run's geometry, `gonio fit` compares the data
/// with the patch forward model instead, and the default 20 mm patch needs no special case
/// (`fit_coverage::a_capture_with_the_default_20_mm_patch_is_fitted_within_3_sigma`).
const ROUND_TRIP_PATCH_MM: f64 = 5.0;

/// Every parameter within 3 reported σ of the truth. The σ has two parts, both printed:
/// the statistical one (the samples’ own, independent noise: 1e-5–1e-4 relative with 251 samples)
/// and the calibration one (the white reference's scale error, common to every sample of the
/// run, carried onto kd and ks by `fit_calibrated`); judged by their quadrature sum.
async fn red_plastic_within_3_sigma(seed: u64) {
    let (samples, calibration) = captured_run("red-plastic", |c| {
        c.sim.seed = seed;
        c.sample.size_mm = ROUND_TRIP_PATCH_MM;
    })
    .await;
    let eps = calibration.scale_std_rel();
    let out =
        fit_calibrated(&samples, ModelChoice::Fixed(FitModel::CookTorrance), Some(eps)).unwrap();
    let params = out.report.params;
    eprintln!(
        "seed {seed}: {} samples, χ²_red = {:.3}, calibration ε = {:.2e} {:.2e} {:.2e}",
        out.report.n_samples, out.report.chi2_reduced, eps[0], eps[1], eps[2]
    );
    let mut bad = Vec::new();
    for (name, t) in RED_PLASTIC {
        let p = params.get(name).unwrap_or_else(|| panic!("no parameter {name}: {params:?}"));
        let sigma = p.std.unwrap_or_else(|| panic!("{name} has no standard error (at a bound?)"));
        let (stat, cal) = (p.std_stat.unwrap(), p.std_calibration.unwrap());
        let z = (p.value - t) / sigma;
        eprintln!(
            "  {name:<9} {:.6} truth {t}: error {:+.2e} ({:+.3} %), σ {sigma:.2e} = stat \
             {stat:.2e} ⊕ calibration {cal:.2e}, z = {z:+.2}",
            p.value,
            p.value - t,
            100.0 * (p.value - t) / t
        );
        if z.abs() > 3.0 {
            bad.push(format!("{name} = {} ± {sigma:.2e}, truth {t} (z = {z:.1})", p.value));
        }
    }
    assert!(bad.is_empty(), "seed {seed}: outside 3σ: {bad:?}");
}

#[tokio::test(start_paused = true)]
async fn red_plastic_fit_is_within_3_reported_sigma() {
    red_plastic_within_3_sigma(1).await;
}

#[tokio::test(start_paused = true)]
async fn red_plastic_fit_is_within_3_reported_sigma_on_another_seed() {
    red_plastic_within_3_sigma(2).await;
}

#[tokio::test(start_paused = true)]
async fn auto_picks_lambert_for_the_white_reference_and_cook_torrance_for_red_plastic() {
    let white = fit(&captured("white-reference").await, ModelChoice::Auto).unwrap();
    assert_eq!(white.report.model, "lambert", "bic: {:?}", white.report.bic);
    let red = fit(&captured("red-plastic").await, ModelChoice::Auto).unwrap();
    assert_eq!(red.report.model, "cook-torrance", "bic: {:?}", red.report.bic);
}
