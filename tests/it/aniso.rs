//! Anisotropic samples end to end against known truth: the four-axis default rig (`gonio init
//! --axes 4`: its text is its value; three axes unchanged), the anisotropic fit of synthetic
//! samples (`gonio::fit::synthetic`, poses turned by a sample stage) recovering (m_x, m_y, τ)
//! within 2 % / 1°, `auto` choosing isotropic for red-plastic and anisotropic for
//! brushed-aluminium over 5 seeds each, and a simulated four-axis capture of brushed-aluminium
//! against the simulator's truth and fitted.

use gonio::config::{default_config_toml, default_config_toml_axes, Coordinate, RigConfig};
use gonio::fit::synthetic::{noisy_samples, rig_poses};
use gonio::fit::{fit, FitModel, ModelChoice};
use gonio::pose::Pose;
use gonio_brdf::{AnisoCookTorrance, Material};

#[test]
fn the_four_axis_default_text_is_its_value() {
    assert_eq!(default_config_toml_axes(3).as_deref(), Some(default_config_toml()));
    assert_eq!(default_config_toml_axes(5), None);
    let text = default_config_toml_axes(4).unwrap();
    let parsed = RigConfig::from_toml_str(&text, "<four-axis default>").unwrap();
    assert_eq!(parsed, RigConfig::default_rig_four_axes());
    let three = RigConfig::default_rig();
    assert_eq!(parsed.axes[..3], three.axes[..], "the three axes are the default rig's");
    let (i, stage) = parsed.axis_for(Coordinate::SamplePhi).expect("a sample_phi axis");
    assert_eq!((i, stage.id, stage.name.as_str()), (3, 4, "sample-stage"));
    assert!(stage.soft_max_deg - stage.soft_min_deg >= 360.0, "any sample azimuth");
    assert!(stage.profile_velocity_deg_s > 0.0 && stage.settle_ms > 0.0);
}

#[test]
fn gonio_init_axes_4_writes_the_four_axis_rig_and_refuses_other_counts() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_gonio")).args(args).output().unwrap()
    };
    let four = dir.path().join("four.toml");
    let out = run(&["init", four.to_str().unwrap(), "--axes", "4"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("axis `sample-stage`: ID 4, sample_phi"), "{stdout}");
    assert_eq!(RigConfig::load(&four).unwrap(), RigConfig::default_rig_four_axes());
    let three = dir.path().join("three.toml");
    assert!(run(&["init", three.to_str().unwrap()]).status.success());
    assert_eq!(std::fs::read_to_string(&three).unwrap(), default_config_toml());
    let out = run(&["init", dir.path().join("x.toml").to_str().unwrap(), "--axes", "5"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("3") && stderr.contains("4") && stderr.contains("axes"), "{stderr}");
    assert!(!dir.path().join("x.toml").exists());
}

/// Rig-like poses (`rig_poses`) as a four-axis rig takes them: each turned about the normal by
/// its own stage angle, so φi in the sample frame covers the circle.
fn turned_poses(n: usize, seed: u64) -> Vec<Pose> {
    rig_poses(n, seed)
        .into_iter()
        .enumerate()
        .map(|(i, p)| {
            let s = (i as f64 * 137.507_764) % 360.0; // golden-angle steps
            Pose::new(
                p.theta_i_deg,
                (p.phi_i_deg + s) % 360.0,
                p.theta_o_deg,
                (p.phi_o_deg + s) % 360.0,
            )
        })
        .collect()
}

fn satin_at(tangent_deg: f64) -> Material {
    let Material::CookTorranceAniso(c) = Material::preset("satin-plastic").unwrap() else {
        panic!("satin-plastic is anisotropic")
    };
    AnisoCookTorrance { tangent_deg, ..c }.into()
}

#[test]
fn the_anisotropic_fit_recovers_the_roughnesses_and_the_tangent() {
    let truth = satin_at(30.0);
    let Material::CookTorranceAniso(t) = &truth else { unreachable!() };
    let samples = noisy_samples(&truth, &turned_poses(600, 3), 0.01, 1e-3, 4);
    let out = fit(&samples, ModelChoice::Fixed(FitModel::CookTorranceAniso)).unwrap();
    let p = &out.report.params;
    let (mx, my, tau) = (p["roughness_x"].value, p["roughness_y"].value, p["tangent_deg"].value);
    assert!((mx / t.roughness[0] - 1.0).abs() < 0.02, "m_x {mx} vs {}", t.roughness[0]);
    assert!((my / t.roughness[1] - 1.0).abs() < 0.02, "m_y {my} vs {}", t.roughness[1]);
    assert!((tau - t.tangent_deg).abs() < 1.0, "τ {tau}° vs {}°", t.tangent_deg);
    for name in ["roughness_x", "roughness_y", "tangent_deg"] {
        let e = p[name];
        let std = e.std.unwrap_or_else(|| panic!("{name} has no σ"));
        let truth = match name {
            "roughness_x" => t.roughness[0],
            "roughness_y" => t.roughness[1],
            _ => t.tangent_deg,
        };
        assert!((e.value - truth).abs() <= 4.0 * std, "{name}: {} ± {std} vs {truth}", e.value);
    }
    assert!((0.85..1.15).contains(&out.report.chi2_reduced), "{}", out.report.chi2_reduced);
    let Material::CookTorranceAniso(m) = &out.material else { panic!("{:?}", out.material) };
    assert!(m.roughness[0] <= m.roughness[1], "canonical: m_x ≤ m_y");
    // fit.json reads back as the material.
    let back = Material::from_json_str(&out.to_json()).unwrap();
    assert_eq!(back, out.material);
}

#[test]
fn auto_chooses_isotropic_for_red_plastic_and_anisotropic_for_brushed_aluminium() {
    let red = Material::preset("red-plastic").unwrap();
    let brushed = Material::preset("brushed-aluminium").unwrap();
    for seed in 0..5 {
        let poses = turned_poses(300, 100 + seed);
        let out = fit(&noisy_samples(&red, &poses, 0.02, 1e-3, seed), ModelChoice::Auto).unwrap();
        assert_eq!(out.report.model, "cook-torrance", "seed {seed}: {:?}", out.report.rejected);
        let out =
            fit(&noisy_samples(&brushed, &poses, 0.02, 1e-3, seed), ModelChoice::Auto).unwrap();
        assert_eq!(
            out.report.model, "cook-torrance-conductor-aniso",
            "seed {seed}: {:?} {:?}",
            out.report.bic, out.report.rejected
        );
        // The metal's own model (the dielectric `cook-torrance-aniso` misfits its Fresnel
        // curve), and the preset's lobe, m = (0.05, 0.35) brushed along x, within 2 % / 1°.
        assert!(out.report.error_inflation.is_none(), "seed {seed}: {}", out.report.chi2_reduced);
        let p = &out.report.params;
        let (mx, my, tau) =
            (p["roughness_x"].value, p["roughness_y"].value, p["tangent_deg"].value);
        eprintln!("seed {seed}: brushed-aluminium by auto: m = ({mx:.4}, {my:.4}), τ = {tau:.2}°");
        let ok = (mx / 0.05 - 1.0).abs() < 0.02 && (my / 0.35 - 1.0).abs() < 0.02;
        assert!(ok && tau.abs() < 1.0, "seed {seed}: m = ({mx}, {my}), τ = {tau}°");
    }
}

/// A hand-made four-axis plan (a `list` of poses with φi on the sample, so the stage turns):
/// the light at θi ∈ {25°, 45°} and φi every 45°, the camera at the mirror direction and
/// around it (θo ± 6°, ± 12°; φo ± 10°, ± 20°) — where a brushed metal reflects.
fn streak_plan_csv() -> String {
    streak_plan_csv_at(&[25.0, 45.0])
}

/// [`streak_plan_csv`] with the light at each of `theta_i` (degrees).
pub(crate) fn streak_plan_csv_at(theta_i: &[f64]) -> String {
    let mut csv = String::from("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n");
    for &ti in theta_i {
        for pi in [0.0, 45.0, 90.0, 135.0] {
            let offsets = [(0.0, 0.0), (-12.0, 0.0), (-6.0, 0.0), (6.0, 0.0), (12.0, 0.0)]
                .into_iter()
                .chain([-20.0, -10.0, 10.0, 20.0].map(|d| (0.0, d)));
            for (dt, dp) in offsets {
                let po: f64 = pi + 180.0 + dp;
                csv += &format!("{ti},{pi},{},{}\n", ti + dt, po.rem_euclid(360.0));
            }
        }
    }
    csv
}

/// The usable samples (flags 0) of an anisotropic run against `truth` at their measured angles
/// in the sample frame.
pub(crate) struct Judged {
    /// Median relative error over the values well above their noise (f > 10 σ_total).
    pub median: f64,
    /// Share of values within 3 σ_total of the truth.
    pub share: f64,
    /// The values in the median.
    pub values: usize,
    /// The measured φi on the sample, rounded to degrees.
    pub phi_i: std::collections::BTreeSet<i64>,
}

pub(crate) fn judge(samples: &[gonio::sample::Sample], truth: &Material) -> Judged {
    use gonio_brdf::Brdf;
    let (mut rel, mut within, mut n) = (Vec::new(), 0, 0);
    let mut phi_i = std::collections::BTreeSet::new();
    for s in samples.iter().filter(|s| s.flags == 0) {
        phi_i.insert(s.measured.phi_i_deg.round() as i64);
        let f = truth.eval(s.measured.wi(), s.measured.wo());
        let sigma = s.std_total();
        for c in 0..3 {
            n += 1;
            within += usize::from((s.brdf[c] - f[c]).abs() <= 3.0 * sigma[c]);
            if f[c] > 10.0 * sigma[c] {
                rel.push(((s.brdf[c] - f[c]) / f[c]).abs());
            }
        }
    }
    rel.sort_by(f64::total_cmp);
    Judged {
        median: rel.get(rel.len() / 2).copied().unwrap_or(f64::INFINITY),
        share: within as f64 / n.max(1) as f64,
        values: rel.len(),
        phi_i,
    }
}

/// Issue 18's acceptance on the simulated four-axis rig (paused clock, sensor noise on, 5 mm
/// patch as `capture_e2e`): every usable sample of `brushed-aluminium` against the truth at its
/// measured angles (median relative error, share within 3 σ_total), and the anisotropic fit of
/// the run (the patch forward model on its geometry) against the preset's (m_x, m_y, τ).
#[tokio::test(start_paused = true)]
async fn a_four_axis_capture_of_brushed_aluminium_matches_the_truth_and_fits() {
    use gonio::plan::{ListSpec, Planner, StrategySpec};
    use gonio::store::RunStore;

    let dir = tempfile::tempdir().unwrap();
    let mut config = RigConfig::default_rig_four_axes();
    config.sim.material = "brushed-aluminium".into();
    config.sample.size_mm = 5.0;
    let list = dir.path().join("streak.csv");
    std::fs::write(&list, streak_plan_csv()).unwrap();
    let spec = StrategySpec::List(ListSpec { path: list.display().to_string(), isotropic: false });
    let plan = Planner::new(&config).plan(&spec).unwrap();
    assert_eq!(plan.poses.len(), 72, "every pose reachable: {:?}", plan.rejected);
    let out = dir.path().join("run.gonio");
    let summary = crate::capture_support::Capture::new(&config, &plan, &out).run().await.summary;
    let store = RunStore::open(&out).unwrap();
    let samples = store.samples().unwrap();
    let truth = Material::preset("brushed-aluminium").unwrap();
    let Judged { median, share, phi_i, values } = judge(&samples, &truth);
    assert!(phi_i.len() >= 4, "φi on the sample: {phi_i:?}");
    let out = gonio::fit::fit_run(&store, ModelChoice::Fixed(FitModel::CookTorranceAniso)).unwrap();
    let p = &out.report.params;
    let (mx, my, tau) = (p["roughness_x"].value, p["roughness_y"].value, p["tangent_deg"].value);
    eprintln!(
        "four-axis brushed-aluminium: {} samples ({} usable), median |rel. error| {:.4} % over \
         {} values, {:.2} % within 3σ_total; fit m = ({mx:.5}, {my:.5}) τ = {tau:.3}°, \
         χ²_red {:.2}; rig time {:.0} s",
        samples.len(),
        samples.iter().filter(|s| s.flags == 0).count(),
        100.0 * median,
        values,
        100.0 * share,
        out.report.chi2_reduced,
        summary.rig_time_s,
    );
    // The metal's own model: the conductor Fresnel of η + ik with the anisotropic lobe
    // describes the data, where the dielectric lobe above cannot (its Fresnel curve is not a
    // metal's), and auto takes it.
    let metal =
        gonio::fit::fit_run(&store, ModelChoice::Fixed(FitModel::CookTorranceConductorAniso))
            .unwrap();
    let q = &metal.report.params;
    let Material::ConductorAniso(t) = &truth else { panic!("{truth:?}") };
    eprintln!(
        "cook-torrance-conductor-aniso: χ²_red {:.3}, m = ({:.5}, {:.5}) τ = {:.3}°, \
         η = ({:.3}, {:.3}, {:.3}), k = ({:.3}, {:.3}, {:.3})",
        metal.report.chi2_reduced,
        q["roughness_x"].value,
        q["roughness_y"].value,
        q["tangent_deg"].value,
        q["eta_r"].value,
        q["eta_g"].value,
        q["eta_b"].value,
        q["k_r"].value,
        q["k_g"].value,
        q["k_b"].value,
    );
    assert!(metal.report.error_inflation.is_none(), "χ²_red {}", metal.report.chi2_reduced);
    assert!(out.report.error_inflation.is_some(), "the dielectric lobe misfits a metal");
    for (name, want) in [
        ("roughness_x", t.roughness[0]),
        ("roughness_y", t.roughness[1]),
        ("tangent_deg", t.tangent_deg),
        ("eta_r", t.eta[0]),
        ("eta_g", t.eta[1]),
        ("eta_b", t.eta[2]),
        ("k_r", t.k[0]),
        ("k_g", t.k[1]),
        ("k_b", t.k[2]),
    ] {
        let (v, sd) = (q[name].value, q[name].std.unwrap_or(f64::NAN));
        let z = (v - want) / sd;
        assert!(z.abs() <= 4.0, "{name}: {v} ± {sd} against {want} ({z:.1}σ)");
    }
    let auto = gonio::fit::fit_run(&store, ModelChoice::Auto).unwrap();
    assert_eq!(auto.report.model, "cook-torrance-conductor-aniso", "{:?}", auto.report.bic);
    assert!(median <= 0.002, "median relative error {median}");
    assert!(share >= 0.99, "{:.2} % within 3σ", 100.0 * share);
    assert!((mx / 0.05 - 1.0).abs() <= 0.02, "m_x {mx}");
    assert!((my / 0.35 - 1.0).abs() <= 0.02, "m_y {my}");
    assert!(tau.abs() <= 1.0, "τ {tau}°");
}
