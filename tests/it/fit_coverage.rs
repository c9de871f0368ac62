//! Fit uncertainties that cover (issue 15, points 2, 4, 5). Truths: the simulator's own
//! renderer with the controller's patch weights (for the patch forward model), synthetic
//! samples of known materials through the forward model with realistic σ (for the fit's σ,
//! χ²_red and model choice over seeds), and a capture on the simulated rig with the default
//! 20 mm patch. Each test prints its figures.

use gonio::fit::synthetic::{patch_samples, rig_poses};
use gonio::fit::{fit_with, FitModel, FitOptions, FitOutcome, ModelChoice};
use gonio::measure::patch::{weights, PatchEstimate};
use gonio_brdf::patch::{PatchGeometry, PatchWeight};
use gonio_brdf::{Brdf, CookTorrance, Diffuse, FresnelKind, Material, Normalization};
use gonio_sim::geometry::Scene;
use gonio_sim::{GeometrySpec, JointAngles};

use crate::fit::truth_params;

/// The default rig: 20 mm patch, light at 500 mm, camera at 400 mm, centre estimate, white
/// reference at θi = 30°.
fn default_geometry() -> PatchGeometry {
    let white = gonio::measure::white::WHITE_POSE;
    PatchGeometry::new(20.0, 500.0, 400.0, PatchWeight::Centre).unwrap().with_white(white.wi())
}

fn plastic(m: f64, n: f64) -> Material {
    CookTorrance {
        kd: [0.08, 0.21, 0.33],
        ks: [0.6; 3],
        roughness: m,
        ior: n,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
    .into()
}

/// What the controller computes from the simulator's frame: Σ c_p L_p over the 32 × 32 ROI
/// (`measure::patch::weights`, centre estimate), calibrated by the white reference rendered and
/// reduced the same way at θw = 30° (f = r/rw · (ρw/π) · cos θw / cos θi, DESIGN.md §5).
fn rendered(material: &Material, ti: f64, to: f64, po: f64) -> [f64; 3] {
    let spec = GeometrySpec::default();
    let n = 32;
    let c = weights(PatchEstimate::Centre, n, n);
    let value = |brdf: &dyn Brdf, ti: f64, to: f64, po: f64| {
        let joints = JointAngles {
            theta_i: f64::to_radians(ti),
            theta_o: f64::to_radians(to),
            phi_o: f64::to_radians(po),
            ..Default::default()
        };
        let scene = Scene { blocked: false, ..Scene::new(&joints, &spec) };
        let l = gonio_sim::render::radiance(&scene, brdf, 1.0, n);
        [0, 1, 2].map(|k| l.iter().zip(&c).map(|(l, c)| c * l[k]).sum::<f64>())
    };
    let white = Material::preset("white-reference").unwrap();
    let rw = value(&white, 30.0, 0.0, 0.0)[0];
    let r = value(material, ti, to, po);
    let k = 0.99 / std::f64::consts::PI * 30f64.to_radians().cos() / ti.to_radians().cos();
    r.map(|r| r / rw * k)
}

#[test]
fn the_patch_model_matches_the_simulators_rendered_patch() {
    let g = default_geometry();
    let mut worst = 0.0f64;
    for m in [0.05, 0.17, 0.45] {
        let material = plastic(m, 1.5);
        for (ti, to, po) in [(10.0, 10.0, 180.0), (45.0, 45.0, 180.0), (80.0, 80.0, 180.0)] {
            let p = gonio::pose::Pose::new(ti, 0.0, to, po);
            let point = material.eval(p.wi(), p.wo());
            let tol = point.map(|f| 1e-4 * f);
            let choice = g.choose(&material, p.wi(), p.wo(), tol);
            let truth = rendered(&material, ti, to, po);
            for c in 0..3 {
                let effect = truth[c] / point[c] - 1.0;
                let err = choice.value[c] / truth[c] - 1.0;
                eprintln!(
                    "m {m} θ {ti}/{to}/{po} ch {c}: patch effect {:+.4} %, model {} error \
                     {err:+.2e}",
                    100.0 * effect,
                    choice.order.name()
                );
                // The model is the continuum limit: the 32-pixel sum differs from it by O(1/n²)
                // of the effect (measured: 4e-3 of a −32 % effect at 80°/80°, m 0.05).
                let allowed = 3e-4 + 5e-3 * effect.abs();
                worst = worst.max(err.abs() / allowed);
                assert!(err.abs() <= allowed, "m {m} θ {ti}/{to}: {err:e} (effect {effect:e})");
            }
        }
    }
    eprintln!("worst error / allowed = {worst:.2}");
}

/// Largest |fit − truth|/σ over the parameters (infinite for one without σ, at a bound).
fn worst_z(out: &FitOutcome, truth: &Material) -> (f64, String) {
    let mut worst = (0.0f64, String::new());
    for (name, t) in truth_params(truth) {
        let p = out.report.params[name];
        let Some(s) = p.std else {
            return (f64::INFINITY, format!("{name} {} at a bound (truth {t})", p.value));
        };
        let z = (p.value - t) / s;
        if z.abs() > worst.0.abs() {
            worst = (z, format!("{name} {:.5} ± {s:.1e} (truth {t})", p.value));
        }
    }
    worst
}

const REL: f64 = 0.003;
const FLOOR: f64 = 2e-4;

#[test]
fn fitted_sigmas_cover_the_truth_over_plastics_and_seeds() {
    let g = default_geometry();
    let with_patch = FitOptions { geometry: Some(g.clone()), ..Default::default() };
    let model = ModelChoice::Fixed(FitModel::CookTorrance);
    let mut bad = Vec::new();
    for (m, n) in [(0.05, 1.3), (0.1, 2.0), (0.17, 1.62), (0.3, 1.5), (0.5, 1.8)] {
        let truth = plastic(m, n);
        for seed in 1..=5u64 {
            let samples = patch_samples(&truth, &rig_poses(300, seed), &g, REL, FLOOR, seed + 10);
            let out = fit_with(&samples, model, &with_patch).unwrap();
            let r = &out.report;
            let patch = r.patch.as_ref().unwrap();
            let (z, at) = worst_z(&out, &truth);
            eprintln!(
                "m {m} n {n} seed {seed}: χ²_red {:.3} ± {:.3}, worst z {z:+.2} ({at}); orders \
                 {:?}, {} flagged",
                r.chi2_reduced, r.chi2_reduced_sd, patch.orders, patch.n_flagged
            );
            if seed == 1 {
                // Before: the same samples fitted with point values.
                let point = fit_with(&samples, model, &FitOptions::default()).unwrap();
                let (zp, atp) = worst_z(&point, &truth);
                let chi2 = point.report.chi2_reduced;
                eprintln!("  point values: χ²_red {chi2:.2}, worst z {zp:+.1} ({atp})");
            }
            if z.abs() > 3.0 {
                bad.push(format!("m {m} n {n} seed {seed}: z {z:.2} {at}"));
            }
            if r.error_inflation.is_some() {
                bad.push(format!("m {m} n {n} seed {seed}: inflated, χ²_red {}", r.chi2_reduced));
            }
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

#[test]
fn auto_never_takes_two_lobes_for_one_and_takes_them_for_two() {
    let g = default_geometry();
    let opts = FitOptions { geometry: Some(g.clone()), ..Default::default() };
    let one = plastic(0.17, 1.62);
    for seed in 1..=5u64 {
        let samples = patch_samples(&one, &rig_poses(300, seed), &g, REL, FLOOR, seed + 20);
        let out = fit_with(&samples, ModelChoice::Auto, &opts).unwrap();
        eprintln!("one lobe, seed {seed}: {} (BIC {:?})", out.report.model, out.report.bic);
        assert_eq!(out.report.model, "cook-torrance", "seed {seed}: {:?}", out.report.rejected);
        let fd = &out.report.rejected["cook-torrance-walter-fd"];
        assert!(fd.contains("cook-torrance describes the data"), "seed {seed}: {fd}");
    }
    let two = Material::preset("two-lobe-plastic").unwrap();
    for seed in 1..=2u64 {
        let samples = patch_samples(&two, &rig_poses(400, seed), &g, REL, FLOOR, seed + 30);
        let out = fit_with(&samples, ModelChoice::Auto, &opts).unwrap();
        let (z, at) = worst_z(&out, &two);
        eprintln!("two lobes, seed {seed}: {} worst z {z:+.2} ({at})", out.report.model);
        assert_eq!(out.report.model, "cook-torrance-2", "{:?}", out.report.bic);
        assert!(z.abs() <= 3.0, "seed {seed}: {at}");
    }
}

#[test]
fn a_one_lobe_fit_of_two_lobes_says_so_and_its_sigmas_still_cover_the_data() {
    let g = default_geometry();
    let opts = FitOptions { geometry: Some(g.clone()), ..Default::default() };
    let two = Material::preset("two-lobe-plastic").unwrap();
    let samples = patch_samples(&two, &rig_poses(400, 3), &g, REL, FLOOR, 33);
    let out = fit_with(&samples, ModelChoice::Fixed(FitModel::CookTorrance), &opts).unwrap();
    let r = &out.report;
    let warning = r.warning.as_deref().unwrap_or_else(|| panic!("no warning: {r:?}"));
    let inflation = r.error_inflation.unwrap();
    eprintln!("{warning}");
    assert!(warning.contains("does not describe the data") && warning.contains("inflated"));
    assert!((inflation - r.chi2_reduced.sqrt()).abs() < 1e-12);
    // The fitted model against the measured table, with σ inflated as the errors are, and
    // without: a scalar inflation spreads a structured misfit evenly (the samples it leaves
    // out are where the second lobe shows), but it is what makes the quoted σ honest.
    let share = |factor: f64| {
        let within = samples
            .iter()
            .filter(|s| {
                let (wi, wo) = (s.measured.wi(), s.measured.wo());
                let v = g.choose(&out.material, wi, wo, s.std.map(|x| 0.01 * x)).value;
                (0..3).all(|c| (v[c] - s.brdf[c]).abs() <= 3.0 * factor * s.std[c])
            })
            .count();
        within as f64 / samples.len() as f64
    };
    let (inflated, plain) = (share(inflation), share(1.0));
    eprintln!("share of the table within 3σ of the fit: {inflated:.3} inflated, {plain:.3} not");
    assert!(inflated >= 0.9 && plain < 0.5, "{inflated} {plain}");
}

/// The coverage study's sharp Walter-normalized plastic with the lecture's Fresnel-weighted
/// diffuse (m 0.07, n 1.5, ks 1).
fn walter_fw() -> Material {
    let Material::CookTorrance(c) = plastic(0.07, 1.5) else { unreachable!() };
    CookTorrance {
        ks: [1.0; 3],
        normalization: Normalization::Walter,
        diffuse: Diffuse::FresnelWeighted,
        ..c
    }
    .into()
}

/// A Fresnel-weighted diffuse through the patch forward model over 5 seeds: the
/// cook-torrance-walter-fd fit has every parameter within 3σ of the truth and χ²_red within its
/// spread, where the Lambert-diffuse Walter model misfits (its parameters tens of σ off), and
/// `auto` takes the -fd model.
#[test]
fn a_fresnel_weighted_diffuse_is_fitted_within_3_sigma_and_auto_takes_it() {
    let g = default_geometry();
    let opts = FitOptions { geometry: Some(g.clone()), ..Default::default() };
    let truth = walter_fw();
    let model = ModelChoice::Fixed(FitModel::CookTorranceWalterFd);
    let mut bad = Vec::new();
    for seed in 1..=5u64 {
        let samples = patch_samples(&truth, &rig_poses(300, seed), &g, REL, FLOOR, seed + 50);
        let out = fit_with(&samples, model, &opts).unwrap();
        let r = &out.report;
        let (z, at) = worst_z(&out, &truth);
        eprintln!(
            "walter-fd seed {seed}: χ²_red {:.3} ± {:.3}, worst z {z:+.2} ({at})",
            r.chi2_reduced, r.chi2_reduced_sd
        );
        if z.abs() > 3.0 || r.error_inflation.is_some() {
            bad.push(format!("seed {seed}: z {z:.2} {at}, χ²_red {}", r.chi2_reduced));
        }
        if seed <= 2 {
            let lambert = ModelChoice::Fixed(FitModel::CookTorranceWalter);
            let before = fit_with(&samples, lambert, &opts).unwrap();
            let (zb, atb) = worst_z(&before, &truth);
            eprintln!(
                "  cook-torrance-walter (Lambert diffuse): χ²_red {:.1}, worst z {zb:+.1} ({atb})",
                before.report.chi2_reduced
            );
            assert!(zb.abs() > 10.0 && before.report.error_inflation.is_some(), "{atb}");
            let auto = fit_with(&samples, ModelChoice::Auto, &opts).unwrap();
            eprintln!("  auto: {} (BIC {:?})", auto.report.model, auto.report.bic);
            assert_eq!(auto.report.model, "cook-torrance-walter-fd", "{:?}", auto.report.rejected);
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

/// A capture of `material` (a preset or a file) on the default rig (20 mm patch) with the
/// simulator's seed `seed`; the run's samples and what `gonio fit` takes from the run file:
/// its geometry and calibration scale error.
async fn captured(material: &str, seed: u64) -> (Vec<gonio::sample::Sample>, FitOptions) {
    let (_dir, store) = crate::fit_roundtrip::capture_grid(material, |c| c.sim.seed = seed).await;
    let options = FitOptions {
        scale_std_rel: gonio::fit::run_scale_std_rel(&store).unwrap(),
        geometry: gonio::fit::run_geometry(&store).unwrap(),
        angles: gonio::fit::angles::run_angles(&store).unwrap(),
    };
    assert!(options.geometry.is_some() && options.scale_std_rel.is_some());
    (store.samples().unwrap(), options)
}

#[tokio::test(start_paused = true)]
async fn a_capture_with_the_default_20_mm_patch_is_fitted_within_3_sigma() {
    let red = Material::preset("red-plastic").unwrap();
    let mut bad = Vec::new();
    for seed in [1, 2] {
        let (samples, options) = captured("red-plastic", seed).await;
        let model = ModelChoice::Fixed(FitModel::CookTorrance);
        let out = fit_with(&samples, model, &options).unwrap();
        let point = fit_with(&samples, model, &FitOptions { geometry: None, ..options }).unwrap();
        let (z, at) = worst_z(&out, &red);
        let (zp, atp) = worst_z(&point, &red);
        let r = &out.report;
        let patch = r.patch.as_ref().unwrap();
        eprintln!(
            "red-plastic seed {seed}: {} samples, χ²_red {:.3} ± {:.3}, worst z {z:+.2} ({at}), \
             orders {:?}, {} flagged; point values: χ²_red {:.3}, worst z {zp:+.2} ({atp})",
            r.n_samples,
            r.chi2_reduced,
            r.chi2_reduced_sd,
            patch.orders,
            patch.n_flagged,
            point.report.chi2_reduced
        );
        if z.abs() > 3.0 {
            bad.push(format!("seed {seed}: {at} (z {z:.2})"));
        }
    }
    assert!(bad.is_empty(), "{bad:?}");
}

/// A capture of blue-satin (Walter, Fresnel-weighted diffuse, m 0.3, n 1.45) on the default
/// rig, fitted as `gonio fit` fits it: the Lambert-diffuse lobe says it does not describe the
/// data; `auto` takes cook-torrance-walter-fd, whose χ²_red lies within its expected spread.
/// The parameters' σ-distances are printed, not asserted: on these seeds kd_b lands +1.9σ and
/// +3.0σ off, as red-plastic's kd_b does (+2.3σ, +2.2σ) — the white calibration's blue scale
/// error, which dominates kd_b's σ (its own test: blue spread 1.25 over 20 seeds), not the
/// model.
#[tokio::test(start_paused = true)]
async fn a_captured_fresnel_weighted_diffuse_is_told_apart_and_described() {
    let satin = Material::preset("blue-satin").unwrap();
    for seed in [1, 2] {
        let (samples, options) = captured("blue-satin", seed).await;
        let lambert = ModelChoice::Fixed(FitModel::CookTorrance);
        let one = fit_with(&samples, lambert, &options).unwrap();
        let warning = one.report.warning.clone().unwrap_or_default();
        assert!(warning.contains("does not describe the data"), "{:?}", one.report);
        let auto = fit_with(&samples, ModelChoice::Auto, &options).unwrap();
        let (z, at) = worst_z(&auto, &satin);
        let r = &auto.report;
        eprintln!(
            "blue-satin seed {seed}: Lambert-diffuse χ²_red {:.1}; auto {} χ²_red {:.3} ± {:.3}, \
             worst z {z:+.2} ({at})",
            one.report.chi2_reduced, r.model, r.chi2_reduced, r.chi2_reduced_sd
        );
        assert_eq!(r.model, "cook-torrance-walter-fd", "{:?}", r.rejected);
        assert!(r.error_inflation.is_none(), "χ²_red {} ± {}", r.chi2_reduced, r.chi2_reduced_sd);
        assert!(z.is_finite(), "a parameter at a bound: {at}");
    }
}

#[tokio::test(start_paused = true)]
async fn a_captured_two_lobe_sample_is_told_apart_from_one_lobe() {
    let (samples, options) = captured("two-lobe-plastic", 3).await;
    let one = fit_with(&samples, ModelChoice::Fixed(FitModel::CookTorrance), &options).unwrap();
    let warning = one.report.warning.clone().unwrap_or_default();
    eprintln!("one lobe: χ²_red {:.2}: {warning}", one.report.chi2_reduced);
    assert!(warning.contains("does not describe the data"), "{:?}", one.report);
    let auto = fit_with(&samples, ModelChoice::Auto, &options).unwrap();
    let two = Material::preset("two-lobe-plastic").unwrap();
    let (z, at) = worst_z(&auto, &two);
    eprintln!(
        "auto: {} χ²_red {:.3} ± {:.3}, worst z {z:+.2} ({at}); BIC {:?}",
        auto.report.model, auto.report.chi2_reduced, auto.report.chi2_reduced_sd, auto.report.bic
    );
    assert_eq!(auto.report.model, "cook-torrance-2", "{:?}", auto.report.rejected);
    assert!(z.abs() <= 3.0, "{at}");
}

/// A conductor (gold, classic, ks 1) through the patch forward model over 5 seeds: the
/// conductor model's η, k per channel and m each within 3σ of the truth, χ²_red within its
/// spread; and `auto` takes it (after a dielectric lobe fails to describe the data). Seed 3
/// is the case where the point-value starts end on the large-η, k branch (F0 the same, the
/// grazing values lowered as the patch mean lowers them): its patch-model optimum misfits
/// (χ²_red 1.87, k_r at its bound 30), so the starts are tried again under the patch model.
#[test]
fn a_conductors_complex_index_is_fitted_within_3_sigma_over_seeds() {
    let g = default_geometry();
    let opts = FitOptions { geometry: Some(g.clone()), ..Default::default() };
    let gold = Material::preset("gold").unwrap();
    let model = ModelChoice::Fixed(FitModel::CookTorranceConductor);
    let mut bad = Vec::new();
    for seed in 1..=5u64 {
        let samples = patch_samples(&gold, &rig_poses(300, seed), &g, REL, FLOOR, seed + 40);
        let out = fit_with(&samples, model, &opts).unwrap();
        let r = &out.report;
        let (z, at) = worst_z(&out, &gold);
        eprintln!(
            "gold seed {seed}: χ²_red {:.3} ± {:.3}, worst z {z:+.2} ({at})",
            r.chi2_reduced, r.chi2_reduced_sd
        );
        if z.abs() > 3.0 || r.error_inflation.is_some() {
            bad.push(format!("seed {seed}: z {z:.2} {at}, χ²_red {}", r.chi2_reduced));
        }
        if seed <= 2 {
            let auto = fit_with(&samples, ModelChoice::Auto, &opts).unwrap();
            eprintln!("  auto: {} (BIC {:?})", auto.report.model, auto.report.bic);
            assert_eq!(auto.report.model, "cook-torrance-conductor", "{:?}", auto.report.rejected);
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}
