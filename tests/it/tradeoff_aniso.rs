//! The anisotropy sweep (issue 18 point 6) on a tiny sweep against the simulator's truth: at
//! m_y/m_x = 1 the three-axis isotropic capture + fit and the four-axis anisotropic one both
//! describe the material (their errors small and alike); at 8 the isotropic one's error is
//! several times the anisotropic one's and above the target, so the crossing lies between;
//! the files (CSV, charts, summary) are written and bad arguments are named.

use std::path::Path;

use gonio::config::RigConfig;
use gonio::tradeoff::aniso::{self, AnisoStudy, Capture, RatioCrossing};
use gonio::tradeoff::StrategyKind;

fn png_size(path: &Path) -> (u32, u32) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (img.width(), img.height())
}

#[test]
fn a_tiny_anisotropy_sweep_finds_where_the_isotropic_capture_fails() {
    let dir = tempfile::tempdir().unwrap();
    let mut study = AnisoStudy::new(dir.path());
    study.ratios = vec![1.0, 8.0];
    study.budgets = vec![120];
    study.validation_step_deg = 10.0;
    study.validation_phi_i_step_deg = 30.0;
    study.chart_size = (640, 480);
    let mut seen = 0;
    let outcome = aniso::run(&study, &mut |i, n, r| {
        seen += 1;
        assert_eq!((i, n), (seen, 4));
        eprintln!(
            "[{i}/{n}] {} m_y/m_x {}: {:?} {}",
            r.capture.name(),
            r.ratio,
            r.row.rms_error,
            r.row.fit_status
        );
    })
    .unwrap();
    let error = |c: Capture, ratio: f64| {
        let r = outcome.rows.iter().find(|r| r.capture == c && r.ratio == ratio).unwrap();
        assert_eq!(r.row.fit_status, "ok", "{r:?}");
        assert!(r.row.poses > 80, "{r:?}");
        r.row.rms_error.unwrap()
    };
    let (a1, b1) =
        (error(Capture::ThreeAxisIsotropic, 1.0), error(Capture::FourAxisAnisotropic, 1.0));
    let (a8, b8) =
        (error(Capture::ThreeAxisIsotropic, 8.0), error(Capture::FourAxisAnisotropic, 8.0));
    eprintln!("ratio 1: (a) {a1:.4} (b) {b1:.4}; ratio 8: (a) {a8:.4} (b) {b8:.4}");
    // Ratio 1: the material is isotropic; both fits hold the truth, their errors are the
    // noise's (well under the 5 % target) and alike.
    assert!(a1 < 0.02 && b1 < 0.02, "ratio 1: (a) {a1} (b) {b1}");
    assert!((a1 - b1).abs() < 0.01, "ratio 1: (a) {a1} (b) {b1}");
    // Ratio 8: the isotropic model cannot hold the streak; the anisotropic one can.
    assert!(a8 > study.target_error, "(a) at 8: {a8}");
    assert!(a8 > 10.0 * b8, "ratio 8: (a) {a8} (b) {b8}");
    // Rig time: the four-axis capture also turns the stage.
    let rig = |c: Capture| outcome.rows.iter().find(|r| r.capture == c).unwrap().row.rig_s;
    assert!(rig(Capture::ThreeAxisIsotropic) > 0.0 && rig(Capture::FourAxisAnisotropic) > 0.0);
    let (budget, a, _) = &outcome.crossings[0];
    assert_eq!(*budget, 120);
    let RatioCrossing::Crosses { ratio: Some(r), .. } = a else { panic!("{a:?}") };
    assert!(*r > 1.0 && *r < 8.0, "{r}");
    // Files: the CSV row per capture with its header, both charts, the summary.
    let text = std::fs::read_to_string(dir.path().join("anisotropy.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), aniso::report::ANISO_HEADER.join(","));
    assert_eq!(lines.count(), 4);
    assert!(text.contains("three-axis isotropic,120,8,0.08,0.64,"), "{text}");
    for png in ["anisotropy.png", "anisotropy_rig_time.png"] {
        assert_eq!(png_size(&dir.path().join(png)), (640, 480));
    }
    let summary = std::fs::read_to_string(dir.path().join("anisotropy.txt")).unwrap();
    assert!(summary.contains("exceeds the target above m_y/m_x ≈"), "{summary}");
}

#[test]
fn the_sweep_names_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let err = |f: &dyn Fn(&mut AnisoStudy)| {
        let mut s = AnisoStudy::new(dir.path());
        f(&mut s);
        aniso::run(&s, &mut |_, _, _| {}).unwrap_err().to_string()
    };
    let e = err(&|s| s.ratios = vec![0.5]);
    assert!(e.contains("--anisotropy") && e.contains("≥ 1"), "{e}");
    let e = err(&|s| s.ratios = vec![20.0]);
    assert!(e.contains("m_y") && e.contains("≤ 1"), "{e}");
    let e = err(&|s| s.m_x = 0.0);
    assert!(e.contains("--anisotropy-mx"), "{e}");
    let e = err(&|s| s.material = "grey-card".into());
    assert!(e.contains("no roughness"), "{e}");
    let e = err(&|s| s.strategy = StrategyKind::Adaptive);
    assert!(e.contains("grid or rusinkiewicz"), "{e}");
    let e = err(&|s| {
        s.config = RigConfig::default_rig();
        s.config.bus.port = "/dev/ttyUSB0".into();
    });
    assert!(e.contains("in-process simulator"), "{e}");
}
