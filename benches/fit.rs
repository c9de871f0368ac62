//! Fit time for 2,000 samples (DESIGN.md §8): synthetic red-plastic samples (2 % + 0.001/sr
//! Gaussian noise, rig-like angles) fitted with Cook–Torrance (6 starts) and with `auto`
//! (four models), on point values; and as `gonio fit` runs on a run of the default rig: the
//! samples through the patch forward model (20 mm patch, 0.3 % + 2e-4/sr noise) fitted with
//! it, with the calibration error. The samples go to $GONIO_BENCH_DIR/fit_samples.csv (the export CSV format)
//! and the Rust fit to fit_rust.json, so `benches/fit_scipy.py` fits the same samples with
//! scipy.optimize.least_squares and compares time and parameters.

use criterion::{criterion_group, criterion_main, Criterion};
use gonio::fit::synthetic::{noisy_samples, patch_samples, rig_poses};
use gonio::fit::{fit, fit_calibrated, fit_with, FitModel, FitOptions, ModelChoice};
use gonio_brdf::{Material, PatchGeometry, PatchWeight};
use std::hint::black_box;
use std::path::PathBuf;

fn bench(c: &mut Criterion) {
    let truth = Material::preset("red-plastic").unwrap();
    let samples = noisy_samples(&truth, &rig_poses(2000, 1), 0.02, 1e-3, 2);
    let dir = std::env::var_os("GONIO_BENCH_DIR").map_or_else(std::env::temp_dir, PathBuf::from);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("fit_samples.csv"), gonio::export::samples_csv(&samples).unwrap())
        .unwrap();
    let out = fit(&samples, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap();
    std::fs::write(dir.join("fit_rust.json"), out.to_json()).unwrap();
    eprintln!(
        "samples and fit written to {} (run benches/fit_scipy.py {})",
        dir.display(),
        dir.display()
    );

    let mut g = c.benchmark_group("fit_2000_samples");
    g.sample_size(10);
    g.bench_function("cook_torrance_6_starts", |b| {
        b.iter(|| fit(black_box(&samples), ModelChoice::Fixed(FitModel::CookTorrance)).unwrap())
    });
    // As `gonio fit` runs it on a run file: plus the calibration's scale error carried onto the
    // parameters (six local re-fits from the optimum, `fit::scale`).
    g.bench_function("cook_torrance_6_starts_with_calibration_error", |b| {
        b.iter(|| {
            let m = ModelChoice::Fixed(FitModel::CookTorrance);
            fit_calibrated(black_box(&samples), m, Some([2e-4; 3])).unwrap()
        })
    });
    g.bench_function("auto_4_models", |b| {
        b.iter(|| fit(black_box(&samples), ModelChoice::Auto).unwrap())
    });
    let white = gonio::measure::white::WHITE_POSE.wi();
    let geometry =
        PatchGeometry::new(20.0, 500.0, 400.0, PatchWeight::Centre).unwrap().with_white(white);
    let measured = patch_samples(&truth, &rig_poses(2000, 1), &geometry, 0.003, 2e-4, 2);
    let options = FitOptions {
        scale_std_rel: Some([2e-4; 3]),
        geometry: Some(geometry),
        ..Default::default()
    };
    let m = ModelChoice::Fixed(FitModel::CookTorrance);
    let out = fit_with(&measured, m, &options).unwrap();
    eprintln!("patch model orders: {:?}", out.report.patch.as_ref().map(|p| &p.orders));
    g.bench_function("cook_torrance_6_starts_patch_model_with_calibration_error", |b| {
        b.iter(|| fit_with(black_box(&measured), m, &options).unwrap())
    });
    g.bench_function("auto_4_models_patch_model_with_calibration_error", |b| {
        b.iter(|| fit_with(black_box(&measured), ModelChoice::Auto, &options).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
