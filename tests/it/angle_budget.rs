//! Angle errors in the fit (issue 15): a simulated drive whose arms stop 0.02° (1σ) off where
//! the encoder reads them and with 0.05° of backlash, captured and fitted as `gonio fit` fits a
//! run. Truth: the simulator's material. The fit's parameters must lie within 3 reported σ of
//! it and χ²_red within its expected spread, over seeds — which needs the angle errors carried
//! through the fitted model's own slope, and the shared ones (an axis's error kept while it
//! stays, its backlash per approach direction) as offsets, not as independent noise.

use gonio::tradeoff::coverage::{self, CoverageStudy, CoverageTable};

/// χ²_red's expected spread for ν degrees of freedom: 1 + 3·√(2/ν) (`fit::report`).
fn chi2_bound(residuals: usize, params: usize) -> f64 {
    1.0 + 3.0 * (2.0 / (residuals - params) as f64).sqrt()
}

#[test]
fn fitted_sigmas_cover_the_truth_with_repeatability_and_backlash() {
    let dir = tempfile::tempdir().unwrap();
    let cases = coverage::select(
        coverage::cases(false),
        &["gold / grid / 20".into(), "plastic-m0.5-n1.3 / grid / 20".into()],
    );
    assert_eq!(cases.len(), 2);
    let seeds = 5;
    let study = CoverageStudy {
        config: gonio::config::RigConfig::default_rig(),
        cases,
        seeds,
        fit: true,
        out: dir.path().to_path_buf(),
        backlash_deg: 0.05,
        repeatability_deg: 0.02,
    };
    let rows = coverage::run(&study, &mut |_| {}).unwrap();
    eprintln!("{}", CoverageTable(&rows));
    for r in &rows {
        assert!(r.error.is_none(), "{}: {:?}", r.case, r.error);
        let d = r.fit_sigma_distance.unwrap();
        assert!(d <= 3.0, "{}: {:?} at {d:.2}σ", r.case, r.fit_worst_param);
        let per_seed = r.samples / seeds as usize;
        let bound = chi2_bound(3 * per_seed, 7);
        let chi = r.chi2_reduced.unwrap();
        assert!(chi <= bound, "{}: χ²_red {chi:.3} beyond {bound:.3}", r.case);
    }
}

fn budget(backlash: Option<[f64; 3]>) -> gonio::sample::Budget {
    gonio::sample::Budget {
        noise: Some([3e-4; 3]),
        dark: Some([1e-5; 3]),
        calibration: Some([1e-3; 3]),
        angle: Some([2e-4; 3]),
        patch: Some([0.0; 3]),
        drift: Some([0.0; 3]),
        backlash,
    }
}

fn sample(i: u32, b: gonio::sample::Budget) -> gonio::sample::Sample {
    gonio::sample::Sample {
        plan_index: i,
        nominal: gonio::pose::Pose::new(30.0, 0.0, 40.0, 180.0),
        measured: gonio::pose::Pose::new(30.0, 0.0, 40.0, 180.0),
        brdf: [0.1, 0.2, 0.3],
        std: b.independent(),
        flags: 0,
        rig_time_s: f64::from(i),
        budget: b,
    }
}

/// The backlash is a budget component of its own, outside `std` and inside `std_total`, with
/// its store columns at the end; a version-2 file (its samples and its cells table without
/// them) opens, reads with the backlash unknown, and takes new samples and cells that keep it.
#[test]
fn the_backlash_column_is_kept_apart_and_a_version_2_file_with_cells_migrates() {
    use gonio::measure::cells::CellSample;
    use gonio::store::{RunInfo, RunStore, SCHEMA_VERSION};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v2.gonio");
    let info = RunInfo {
        material_label: "grey".into(),
        config_toml: "[bus]\nport = \"sim\"\n".into(),
        plan_json: r#"{"strategy":"grid","poses":[]}"#.into(),
        plan_poses: vec![gonio::pose::Pose::new(30.0, 0.0, 40.0, 180.0); 3],
    };
    let b = budget(Some([4e-4; 3]));
    assert_eq!(b.independent(), budget(None).independent(), "backlash outside std");
    assert!((b.total()[0] / budget(None).total()[0].hypot(4e-4) - 1.0).abs() < 1e-12);
    drop({
        let store = RunStore::create(&path, &info).unwrap();
        let cells = [CellSample { cell: 0, sample: sample(0, b) }];
        store.commit_pose(&sample(0, b), &cells).unwrap();
        store
    });
    let raw = rusqlite::Connection::open(&path).unwrap();
    for table in ["samples", "cells"] {
        for ch in ["r", "g", "b"] {
            raw.execute_batch(&format!("ALTER TABLE {table} DROP COLUMN u_backlash_{ch};"))
                .unwrap();
        }
    }
    raw.pragma_update(None, "user_version", 2).unwrap();
    drop(raw);
    let store = RunStore::open(&path).unwrap();
    assert_eq!(store.info().unwrap().schema_version, SCHEMA_VERSION);
    let old = &store.samples_raw().unwrap()[0];
    assert_eq!(old.budget.backlash, None, "unknown, not zero");
    let cells = [CellSample { cell: 0, sample: sample(1, b) }];
    store.commit_pose(&sample(1, b), &cells).unwrap();
    assert_eq!(store.samples_raw().unwrap()[1].budget, b);
    let with_cells = store.samples_with_cells().unwrap();
    assert!(with_cells.iter().any(|(c, s)| c.is_some() && s.budget == b), "{with_cells:?}");
}
