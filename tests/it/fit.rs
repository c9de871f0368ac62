//! The fitter against known truth: synthetic samples of a known `Material` with Gaussian noise
//! of known σ at rig-like angles (`gonio::fit::synthetic`). Fitted parameters within 3 reported
//! σ and 5 % of the truth, reduced χ² near 1 (the noise is known), `auto` choosing Lambert for a
//! matte sample and Cook–Torrance for a plastic, and degenerate data reported, not fitted.
//! The calibration's run-wide scale error against its closed form (Lambert: ε_c·kd_c) and
//! against the parameter shifts of the same data really rescaled.

use gonio::fit::synthetic::{noisy_samples, rig_poses};
use gonio::fit::{fit, fit_calibrated, FitError, FitModel, FitOutcome, ModelChoice};
use gonio::pose::Pose;
use gonio::sample::flags;
use gonio_brdf::{CookTorrance, Diffuse, FresnelKind, Material, Normalization};

/// (name, value) of the parameters a fit of `m` should recover (also `fit_coverage`'s).
pub(crate) fn truth_params(m: &Material) -> Vec<(&'static str, f64)> {
    match m {
        Material::Lambert(l) => vec![("kd_r", l.kd[0]), ("kd_g", l.kd[1]), ("kd_b", l.kd[2])],
        Material::CookTorrance(c) => vec![
            ("kd_r", c.kd[0]),
            ("kd_g", c.kd[1]),
            ("kd_b", c.kd[2]),
            ("ks", c.ks[0]),
            ("roughness", c.roughness),
            ("ior", c.ior),
        ],
        Material::Sum(s) => {
            let (Material::CookTorrance(a), Material::CookTorrance(b)) = (&s.lobes[0], &s.lobes[1])
            else {
                panic!("two Cook–Torrance lobes: {s:?}")
            };
            vec![
                ("kd_r", a.kd[0]),
                ("kd_g", a.kd[1]),
                ("kd_b", a.kd[2]),
                ("ks", a.ks[0]),
                ("roughness", a.roughness),
                ("ks_2", b.ks[0]),
                ("roughness_2", b.roughness),
                ("ior", a.ior),
            ]
        }
        Material::CookTorranceAniso(c) => vec![
            ("kd_r", c.kd[0]),
            ("kd_g", c.kd[1]),
            ("kd_b", c.kd[2]),
            ("ks", c.ks[0]),
            ("roughness_x", c.roughness[0]),
            ("roughness_y", c.roughness[1]),
            ("tangent_deg", c.tangent_deg),
            ("ior", c.ior),
        ],
        Material::Conductor(c) => vec![
            ("eta_r", c.eta[0]),
            ("eta_g", c.eta[1]),
            ("eta_b", c.eta[2]),
            ("k_r", c.k[0]),
            ("k_g", c.k[1]),
            ("k_b", c.k[2]),
            ("roughness", c.roughness),
        ],
        Material::ConductorAniso(_) => unreachable!("not fitted"),
    }
}

/// Every parameter within 3 reported σ and 5 % of the truth.
fn assert_recovers(out: &FitOutcome, truth: &Material) {
    for (name, t) in truth_params(truth) {
        let p = out.report.params[name];
        let std = p.std.unwrap_or_else(|| panic!("{name} at a bound: {:?}", out.report));
        assert!(std > 0.0 && std.is_finite(), "{name}: std {std}");
        assert!((p.value - t).abs() <= 3.0 * std, "{name}: {} ± {std} vs truth {t}", p.value);
        assert!((p.value - t).abs() <= 0.05 * t, "{name}: {} vs truth {t} (> 5 %)", p.value);
    }
}

fn red_plastic() -> Material {
    Material::preset("red-plastic").unwrap()
}

#[test]
fn cook_torrance_parameters_from_noisy_samples() {
    let truth = red_plastic();
    let samples = noisy_samples(&truth, &rig_poses(1500, 1), 0.02, 1e-3, 2);
    let out = fit(&samples, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap();
    assert_recovers(&out, &truth);
    let r = &out.report;
    assert!(r.converged && r.n_samples == 1500 && r.n_residuals == 4500 && r.dof == 4494);
    assert!(
        (0.9..1.1).contains(&r.chi2_reduced),
        "known σ: reduced χ² ≈ 1, got {}",
        r.chi2_reduced
    );
    assert_eq!(r.starts.len(), 6);
    assert!(!r.in_plane_only);
    let Material::CookTorrance(ct) = &out.material else { panic!("{:?}", out.material) };
    assert_eq!(ct.normalization, Normalization::Classic);
    assert_eq!(ct.ks[0], ct.ks[2]);
}

#[test]
fn walter_parameters_from_noisy_samples() {
    let truth: Material = CookTorrance {
        kd: [0.1, 0.3, 0.6],
        ks: [0.8; 3],
        roughness: 0.35,
        ior: 1.7,
        normalization: Normalization::Walter,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
    .into();
    let samples = noisy_samples(&truth, &rig_poses(1200, 3), 0.02, 1e-3, 4);
    let out = fit(&samples, ModelChoice::Fixed(FitModel::CookTorranceWalter)).unwrap();
    assert_recovers(&out, &truth);
    // The same data through the classic form: one family, f_classic(ks) = f_walter(4 ks).
    let classic = fit(&samples, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap();
    let (kw, kc) = (out.report.params["ks"].value, classic.report.params["ks"].value);
    assert!((kw / kc - 4.0).abs() < 1e-3, "Walter ks {kw} = 4 × classic ks {kc}");
    assert!((classic.report.chi2 - out.report.chi2).abs() < 1e-3 * out.report.chi2);
}

#[test]
fn lambert_parameters_from_noisy_samples() {
    let truth = Material::preset("grey-card").unwrap();
    let samples = noisy_samples(&truth, &rig_poses(400, 5), 0.02, 1e-3, 6);
    let out = fit(&samples, ModelChoice::Fixed(FitModel::Lambert)).unwrap();
    assert_recovers(&out, &truth);
    assert!((0.85..1.15).contains(&out.report.chi2_reduced), "{}", out.report.chi2_reduced);
}

#[test]
fn auto_picks_lambert_for_white_reference_and_cook_torrance_for_red_plastic() {
    let poses = rig_poses(800, 7);
    let white = noisy_samples(&Material::preset("white-reference").unwrap(), &poses, 0.02, 1e-3, 8);
    let out = fit(&white, ModelChoice::Auto).unwrap();
    assert_eq!(out.report.model, "lambert", "{:?}", out.report);
    assert_eq!(out.report.requested, "auto");
    assert!(matches!(out.material, Material::Lambert(_)));
    let kd = out.report.params["kd_g"];
    assert!((kd.value - 0.99).abs() < 3.0 * kd.std.unwrap(), "{kd:?}");

    let red = noisy_samples(&red_plastic(), &poses, 0.02, 1e-3, 9);
    let out = fit(&red, ModelChoice::Auto).unwrap();
    assert_eq!(out.report.model, "cook-torrance", "{:?}", out.report.bic);
    // Two lobes, anisotropy and a Fresnel-weighted diffuse are tried too; on a one-lobe
    // isotropic Lambert-diffuse truth the data do not determine a second lobe, an anisotropy
    // or a Fresnel weighting.
    for (model, why) in &out.report.rejected {
        let second = model == "cook-torrance-2" && why.contains("second lobe");
        let aniso = model == "cook-torrance-aniso" && why.contains("anisotropy");
        let fd = model == "cook-torrance-walter-fd" && why.contains("Fresnel-weighted diffuse");
        assert!(second || aniso || fd, "{model}: {why}");
    }
    let bic = &out.report.bic;
    assert!(bic["lambert"] > bic["cook-torrance"] + 100.0, "{bic:?}");
    assert!(out.report.at_bound.is_empty());
    assert!(
        (bic["cook-torrance"] - bic["cook-torrance-walter"]).abs() < 1.0,
        "one family: {bic:?}"
    );
    assert_recovers(&out, &red_plastic());
}

#[test]
fn one_plane_of_incidence_is_enough_for_isotropic_cook_torrance() {
    let truth = red_plastic();
    let mut poses = Vec::new();
    for ti in (0..=80).step_by(5) {
        for to in (0..=80).step_by(2) {
            for po in [0.0, 180.0] {
                let p = Pose::new(ti as f64, 0.0, to as f64, po);
                if p.wi().dot(p.wo()) < 5f64.to_radians().cos() {
                    poses.push(p);
                }
            }
        }
    }
    let samples = noisy_samples(&truth, &poses, 0.02, 1e-3, 10);
    let out = fit(&samples, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap();
    assert!(out.report.in_plane_only);
    assert_recovers(&out, &truth);
}

#[test]
fn low_signal_and_negative_values_are_fitted_without_bias() {
    // Blue channel kd = 0.04 → f ≈ 0.013/sr against a noise floor of 0.01/sr: many blue values
    // are within 3σ of zero, some negative.
    let truth = red_plastic();
    let samples = noisy_samples(&truth, &rig_poses(1500, 11), 0.02, 1e-2, 12);
    assert!(samples.iter().any(|s| s.brdf[2] < 0.0));
    let out = fit(&samples, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap();
    let p = out.report.params["kd_b"];
    assert!((p.value - 0.04).abs() <= 3.0 * p.std.unwrap(), "kd_b {p:?}");
    assert_recovers(&out, &truth);
}

#[test]
fn fit_json_is_a_material_file() {
    let truth = red_plastic();
    let samples = noisy_samples(&truth, &rig_poses(300, 13), 0.02, 1e-3, 14);
    let out = fit(&samples, ModelChoice::Auto).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fit.json");
    std::fs::write(&path, out.to_json()).unwrap();
    assert_eq!(Material::from_path(&path).unwrap(), out.material);
    let doc: gonio::fit::FitDocument = serde_json::from_str(&out.to_json()).unwrap();
    assert_eq!(doc.fit, out.report);
    let v: serde_json::Value = serde_json::from_str(&out.to_json()).unwrap();
    for key in ["model", "chi2_reduced", "n_samples", "params", "converged", "starts", "bic"] {
        assert!(v["fit"].get(key).is_some(), "fit.{key}");
    }
    // With a calibration error: both parts in the document, and read back the same.
    let out = fit_calibrated(&samples, ModelChoice::Auto, Some([1e-3; 3])).unwrap();
    let v: serde_json::Value = serde_json::from_str(&out.to_json()).unwrap();
    assert!(v["fit"]["params"]["ks"]["std_stat"].is_number(), "{}", v["fit"]["params"]);
    assert!(v["fit"]["params"]["ks"]["std_calibration"].is_number());
    assert!(v["fit"]["calibration_scale_std_rel"].is_array());
    let doc: gonio::fit::FitDocument = serde_json::from_str(&out.to_json()).unwrap();
    assert_eq!(doc.fit, out.report);
}

#[test]
fn lambert_calibration_error_is_the_scale_error_times_kd() {
    // f = kd/π: a factor (1 + ε_c) on channel c's values moves kd_c by exactly ε_c·kd_c.
    let truth = Material::preset("grey-card").unwrap();
    let samples = noisy_samples(&truth, &rig_poses(200, 21), 0.02, 1e-3, 22);
    let stat = fit(&samples, ModelChoice::Fixed(FitModel::Lambert)).unwrap();
    let eps = [1e-3, 2e-3, 5e-4];
    let out = fit_calibrated(&samples, ModelChoice::Fixed(FitModel::Lambert), Some(eps)).unwrap();
    assert_eq!(out.report.calibration_scale_std_rel, Some(eps));
    for (c, name) in ["kd_r", "kd_g", "kd_b"].into_iter().enumerate() {
        let p = out.report.params[name];
        let s = stat.report.params[name];
        assert_eq!((p.value, p.std_stat), (s.value, s.std), "{name}: same fit, same σ_stat");
        assert_eq!(s.std_calibration, None, "{name}: no calibration given, no such part");
        let cal = p.std_calibration.unwrap();
        assert!((cal / (eps[c] * p.value) - 1.0).abs() < 1e-5, "{name}: {cal} vs ε·kd");
        let total = p.std.unwrap();
        assert!((total - s.std.unwrap().hypot(cal)).abs() <= 1e-12 * total, "{name}: {p:?}");
    }
}

/// The samples with channel `c`'s values and errors times `factor` (what a calibration off by
/// that factor in channel c produces).
fn rescaled(
    samples: &[gonio::sample::Sample],
    c: usize,
    factor: f64,
) -> Vec<gonio::sample::Sample> {
    let mut out = samples.to_vec();
    for s in &mut out {
        s.brdf[c] *= factor;
        s.std[c] *= factor;
    }
    out
}

#[test]
fn cook_torrance_calibration_error_matches_the_shift_of_rescaled_data() {
    // Truth for the propagation: fit the same samples with one channel really rescaled by
    // (1 + δ) (a fresh multi-start fit) and take the parameters' shift; the reported
    // calibration σ for ε = δ in that channel alone must equal |shift| (linear to ~δ).
    let truth = red_plastic();
    let samples = noisy_samples(&truth, &rig_poses(400, 23), 0.02, 1e-3, 24);
    let model = ModelChoice::Fixed(FitModel::CookTorrance);
    let base = fit(&samples, model).unwrap().report.params;
    let delta = 2e-3;
    let mut ks_sum = 0.0;
    for c in 0..3 {
        let moved = fit(&rescaled(&samples, c, 1.0 + delta), model).unwrap().report.params;
        let mut eps = [0.0; 3];
        eps[c] = delta;
        let out = fit_calibrated(&samples, model, Some(eps)).unwrap().report.params;
        for (name, p) in &out {
            let shift = (moved[name].value - base[name].value).abs();
            let cal = p.std_calibration.unwrap();
            assert!(
                (cal - shift).abs() <= 0.01 * shift + 1e-9 * base[name].value,
                "channel {c}, {name}: calibration σ {cal:e} vs shift {shift:e}"
            );
        }
        ks_sum += moved["ks"].value - base["ks"].value;
    }
    // f(λ·kd, λ·ks) = λ·f: the shifts of ks from the three channels add up to δ·ks.
    let ks = base["ks"].value;
    assert!(
        (ks_sum / (delta * ks) - 1.0).abs() < 0.01,
        "Σ_c Δks = {ks_sum:e}, δ·ks = {:e}",
        delta * ks
    );
}

#[test]
fn degenerate_data_are_reported_not_fitted() {
    let truth = red_plastic();
    assert_eq!(fit(&[], ModelChoice::Auto), Err(FitError::NoSamples));

    let few = noisy_samples(&truth, &rig_poses(8, 15), 0.02, 1e-3, 16);
    match fit(&few, ModelChoice::Fixed(FitModel::CookTorrance)) {
        Err(FitError::TooFewSamples { used: 8, needed: 12, .. }) => {}
        other => panic!("{other:?}"),
    }

    let mut saturated = noisy_samples(&truth, &rig_poses(50, 17), 0.02, 1e-3, 18);
    for (i, s) in saturated.iter_mut().enumerate() {
        s.flags = if i % 2 == 0 { flags::SATURATED } else { flags::OCCLUDED };
    }
    let e = fit(&saturated, ModelChoice::Auto).unwrap_err();
    assert!(matches!(e, FitError::AllExcluded { offered: 50, .. }), "{e}");
    assert!(e.to_string().contains("saturated 25") && e.to_string().contains("occluded 25"), "{e}");

    // One geometry measured 60 times: m, n and ks cannot be told apart.
    let one = noisy_samples(&truth, &[Pose::new(30.0, 0.0, 30.0, 180.0); 60], 0.02, 1e-3, 19);
    let e = fit(&one, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap_err();
    assert!(
        matches!(e, FitError::Degenerate { .. }) && e.to_string().contains("only 1 distinct"),
        "{e}"
    );

    // A matte sample has no specular lobe to fit.
    let white = noisy_samples(
        &Material::preset("white-reference").unwrap(),
        &rig_poses(400, 20),
        0.02,
        1e-3,
        21,
    );
    let e = fit(&white, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap_err();
    assert!(matches!(e, FitError::Degenerate { .. }) && e.to_string().contains("lambert"), "{e}");
}
