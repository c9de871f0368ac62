//! Anisotropic samples end to end against known truth: the four-axis default rig (`gonio init
//! --axes 4`: its text is its value; three axes unchanged), the anisotropic fit of synthetic
//! samples (`gonio::fit::synthetic`, poses turned by a sample stage) recovering (m_x, m_y, τ)
//! within 2 % / 1°, and `auto` choosing isotropic for red-plastic and anisotropic for
//! brushed-aluminium over 5 seeds each.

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
            out.report.model, "cook-torrance-aniso",
            "seed {seed}: {:?} {:?}",
            out.report.bic, out.report.rejected
        );
        // The lobe is anisotropic; its parameters are those of the nearest dielectric, not
        // the metal's (the fit model's Fresnel is the dielectric one, n ≤ 3).
        let p = &out.report.params;
        let (mx, my) = (p["roughness_x"].value, p["roughness_y"].value);
        assert!(my > 1.2 * mx, "seed {seed}: m = ({mx}, {my})");
    }
}
