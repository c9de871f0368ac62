//! Every pixel a sample (`[measure] cells = N`, issue 19): one small in-plane grid of
//! red-plastic captured on the in-process simulator (noise on) with 1 and with 8 cells per
//! side, and at 8 cells noise-free and on a camera with 64× the pixels. Each cell is checked
//! against independent truth — its angles against the patch point the simulated camera
//! renders for its pixels (`gonio_sim::geometry::Scene::patch_point`, written out here), its
//! value against the mounted material at those angles — and the run's store, CSV, JSON and
//! MERL export take every cell.

use std::sync::OnceLock;

use glam::DVec3;
use gonio::config::{RigConfig, SimNoise};
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::sample::Sample;
use gonio::store::RunStore;
use gonio::tradeoff::cells::median_relative_error;
use gonio_brdf::{Brdf, Material};

/// The runs, captured once for every test of this module.
struct Runs {
    _dir: tempfile::TempDir,
    one: std::path::PathBuf,
    eight: std::path::PathBuf,
    /// 8 cells, the simulator's noise off.
    eight_clean: std::path::PathBuf,
    /// 8 cells on a camera with [`FINE_ROI_PX`]² pixels on the patch.
    eight_fine: std::path::PathBuf,
    config: RigConfig,
    plan: Plan,
}

/// Pixels a side of the default simulated camera's region of interest (`SensorSpec::roi_px`).
const ROI_PX: u32 = 32;
/// The finer camera's: a cell of 8 then has the default camera's whole region (32 × 32).
const FINE_ROI_PX: u32 = 256;

fn plan(config: &RigConfig) -> Plan {
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 30.0,
        theta_o_step_deg: 15.0,
        phi_d_step_deg: 180.0,
        in_plane: true,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    });
    Planner::new(config).plan(&spec).unwrap()
}

/// Captures `plan` with `config` into `out` on the simulator `config` describes, its sensor's
/// region of interest `roi_px` a side.
fn capture_into(config: &RigConfig, plan: &Plan, out: &std::path::Path, roi_px: u32) {
    crate::capture_support::Capture::new(config, plan, out)
        .sim(|spec| {
            assert_eq!(spec.sensor.roi_px, ROI_PX, "the default simulated camera");
            spec.sensor.roi_px = roi_px;
        })
        .run_paused();
}

fn runs() -> &'static Runs {
    static RUNS: OnceLock<Runs> = OnceLock::new();
    RUNS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = RigConfig::default_rig();
        let plan = plan(&config);
        let run = |name: &str, cells: u32, noise: SimNoise, roi_px: u32| {
            let mut c = config.clone();
            c.measure.cells = cells;
            c.sim.noise = noise;
            let out = dir.path().join(format!("{name}.gonio"));
            capture_into(&c, &plan, &out, roi_px);
            out
        };
        let one = run("c1", 1, SimNoise::On, ROI_PX);
        let eight = run("c8", 8, SimNoise::On, ROI_PX);
        let eight_clean = run("c8-clean", 8, SimNoise::Off, ROI_PX);
        let eight_fine = run("c8-fine", 8, SimNoise::On, FINE_ROI_PX);
        Runs { _dir: dir, one, eight, eight_clean, eight_fine, config, plan }
    })
}

/// The samples of every cell of a run.
fn cell_samples(path: &std::path::Path) -> Vec<Sample> {
    RunStore::open(path).unwrap().samples_with_cells().unwrap().into_iter().map(|c| c.1).collect()
}

/// Per unflagged sample and channel: (f − truth)/truth and (f − truth)/σ_total, the truth at
/// the sample's measured angles.
fn errors(samples: &[Sample], truth: &dyn Brdf) -> (Vec<f64>, Vec<f64>) {
    let (mut rel, mut z) = (Vec::new(), Vec::new());
    for s in samples.iter().filter(|s| s.flags == 0) {
        let t = truth.eval(s.measured.wi(), s.measured.wo());
        for ((f, t), sigma) in s.brdf.iter().zip(t).zip(s.std_total()) {
            rel.push((f - t) / t);
            z.push((f - t) / sigma);
        }
    }
    (rel, z)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Share of unflagged values within 3 σ_total of the truth at their angles.
fn within_3_sigma(samples: &[Sample], truth: &Material) -> f64 {
    gonio::accuracy::sample_error(samples, truth).within_3_sigma
}

#[test]
fn every_cell_is_a_sample_at_its_own_angles_and_its_errors_cover_the_truth() {
    let r = runs();
    let (one, eight) = (RunStore::open(&r.one).unwrap(), RunStore::open(&r.eight).unwrap());
    assert!(!one.has_cells().unwrap());
    assert_eq!(one.samples().unwrap(), one.pose_samples().unwrap(), "one cell: one sample a pose");
    let poses = eight.pose_samples().unwrap();
    let cells = eight.samples_with_cells().unwrap();
    assert_eq!(poses.len(), r.plan.poses.len());
    assert_eq!(cells.len(), 64 * poses.len());

    // Angles: pixel (x, y) of the 32 × 32 region renders the patch point
    // ((x + ½)/32 − ½, (y + ½)/32 − ½) · 20 mm; cell (i, j) is pixels 4i…4i+3, 4j…4j+3, its
    // centre ((i + ½)/8 − ½, (j + ½)/8 − ½) · 20 mm; the light and camera sit at 500 and 400 mm
    // along the pose's encoder directions.
    let (a, dl, dc) = (20.0, 500.0, 400.0);
    for (cell, s) in &cells {
        let k = cell.expect("every sample of this run is a cell");
        let pose = poses.iter().find(|p| p.plan_index == s.plan_index).unwrap();
        let (i, j) = (f64::from(k % 8), f64::from(k / 8));
        let p = DVec3::new(((i + 0.5) / 8.0 - 0.5) * a, ((j + 0.5) / 8.0 - 0.5) * a, 0.0);
        let wi = (pose.measured.wi() * dl - p).normalize();
        let wo = (pose.measured.wo() * dc - p).normalize();
        let angle = |x: DVec3, y: DVec3| (x - y).length();
        assert!(angle(wi, s.measured.wi()) < 1e-9, "cell {k} of {}: ωi", s.plan_index);
        assert!(angle(wo, s.measured.wo()) < 1e-9, "cell {k} of {}: ωo", s.plan_index);
    }
    // The cells of a pose span its patch: ±1.1° of incidence at 500 mm in the plane of the
    // light (cell centres ±8.75 mm · cos θi / 500 mm).
    let first: Vec<&Sample> = cells.iter().filter(|c| c.1.plan_index == 0).map(|c| &c.1).collect();
    let spread = first.iter().map(|s| s.measured.theta_i_deg).fold(f64::NAN, f64::max)
        - first.iter().map(|s| s.measured.theta_i_deg).fold(f64::NAN, f64::min);
    assert!(spread > 1.0 && spread < 2.2, "θi spread over the cells: {spread}°");

    // Against the simulator's truth at each sample's angles.
    let truth = Material::preset("red-plastic").unwrap();
    let cell_samples: Vec<Sample> = cells.into_iter().map(|c| c.1).collect();
    let pose_samples = one.samples().unwrap();
    let (m1, m8) = (
        median_relative_error(&pose_samples, &truth),
        median_relative_error(&cell_samples, &truth),
    );
    let (w1, w8) = (within_3_sigma(&pose_samples, &truth), within_3_sigma(&cell_samples, &truth));
    let flagged = cell_samples.iter().filter(|s| s.flags != 0).count();
    println!(
        "cells = 1: {} samples, median relative error {:.4} %, within 3σ {:.2} %",
        pose_samples.len(),
        100.0 * m1,
        100.0 * w1
    );
    println!(
        "cells = 8: {} samples ({flagged} flagged), median relative error {:.4} %, within 3σ {:.2} %",
        cell_samples.len(),
        100.0 * m8,
        100.0 * w8
    );
    assert!(w8 >= w1.min(0.99), "cells: {w8} within 3σ, one cell {w1}");
    // What the cells' larger median error is made of: `a_cells_error_is_its_noise…`.
    assert!(m8 > m1, "median relative error: cells {m8}, one cell {m1}");
    assert!(flagged * 20 < cell_samples.len(), "{flagged} of {} cells flagged", cell_samples.len());
}

#[test]
fn a_cells_run_exports_a_row_per_cell_and_bins_every_cell() {
    let r = runs();
    let store = RunStore::open(&r.eight).unwrap();
    let n = 64 * r.plan.poses.len();
    let csv = String::from_utf8(gonio::export::run_csv(&store).unwrap()).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("plan_index,theta_i_deg") && header.ends_with(",std_total_b,cell"));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), n);
    assert!(rows[0].starts_with("0,") && rows[0].ends_with(",0") && rows[63].ends_with(",63"));
    // The one-cell run's CSV has no cell column.
    let one = RunStore::open(&r.one).unwrap();
    let plain = String::from_utf8(gonio::export::run_csv(&one).unwrap()).unwrap();
    assert!(plain.lines().next().unwrap().ends_with(",std_total_b"));

    let dir = tempfile::tempdir().unwrap();
    let merl = dir.path().join("t.binary");
    let fill = gonio::export::write_merl_from_samples(&store, &merl, Default::default()).unwrap();
    assert_eq!(fill.samples_used + fill.samples_excluded, n);
    let fill1 = gonio::export::write_merl_from_samples(&one, &merl, Default::default()).unwrap();
    assert!(fill.bins_with_samples > 8 * fill1.bins_with_samples, "{fill:?} vs {fill1:?}");

    // The sidecar says what the cells are and that the map agreed with the white frames.
    let meta = gonio::export::run_metadata(&store).unwrap();
    assert_eq!(meta["cells"]["per_side"], 8);
    assert_eq!(meta["cells"]["samples"], n);
    assert_eq!(meta["columns"].as_array().unwrap().last().unwrap(), "cell");
    let check = &meta["cells"]["map_check"];
    assert_eq!(check["agrees"], true, "{check}");
    // At the white pose (light 30° along x) the irradiance falls across the patch along x:
    // d ln g/du = 3 sin θw · (a/2)/d_l = 0.03 per half edge, measured and predicted alike.
    let slope = check["slope_measured"][0].as_f64().unwrap();
    assert!((slope / 0.03 - 1.0).abs() < 0.05, "{check}");
    let json = gonio::export::run_json(&store).unwrap();
    assert_eq!(json["samples"].as_array().unwrap().len(), n);
    assert_eq!(json["samples"][65]["cell"], 1);
    assert!(r.config.measure.cells == 1, "the runs set cells per capture");
}

#[test]
fn a_pose_and_its_cells_commit_together_or_not_at_all() {
    let r = runs();
    let src = RunStore::open(&r.eight).unwrap();
    let rows = src.samples_with_cells().unwrap();
    let pose = src.pose_samples().unwrap()[0].clone();
    let cells: Vec<gonio::measure::cells::CellSample> = rows
        .iter()
        .filter(|(_, s)| s.plan_index == 0)
        .map(|(c, s)| gonio::measure::cells::CellSample { cell: c.unwrap(), sample: s.clone() })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let info = gonio::store::RunInfo {
        material_label: "t".into(),
        config_toml: String::new(),
        plan_json: "{}".into(),
        plan_poses: vec![pose.nominal],
    };
    let store = RunStore::create(dir.path().join("t.gonio"), &info).unwrap();
    store.commit_pose(&pose, &cells).unwrap();
    assert!(matches!(
        store.commit_pose(&pose, &cells),
        Err(gonio::store::StoreError::DuplicateSample { plan_index: 0, .. })
    ));
    // A cell with a non-finite value refuses the whole pose.
    let mut bad = cells.clone();
    bad[5].sample.brdf[1] = f64::NAN;
    let mut other = pose.clone();
    other.plan_index = 1;
    bad.iter_mut().for_each(|c| c.sample.plan_index = 1);
    assert!(store.commit_pose(&other, &bad).is_err());
    assert_eq!(store.measured_count().unwrap(), 1);
    assert_eq!(store.samples().unwrap().len(), cells.len());
}

#[test]
fn cells_outside_their_range_are_refused_naming_the_field() {
    let text = format!("{}\n[measure]\ncells = 0\n", gonio::config::default_config_toml());
    let e = RigConfig::from_toml_str(&text, "t.toml").unwrap_err().to_string();
    assert!(e.contains("measure.cells"), "{e}");
    let text = format!("{}\n[measure]\ncells = 8\n", gonio::config::default_config_toml());
    assert_eq!(RigConfig::from_toml_str(&text, "t.toml").unwrap().measure.cells, 8);
}

/// What a cell's error against the truth is made of (issue 19: the cells' median error is 4×
/// one cell's on the default simulated camera).
/// - Noise: with σ_total the sample's whole budget, z = (f − truth)/σ_total has median |z|
///   0.674 for a normal error; a bias the budget misses, or a wrong σ, moves it.
/// - No bias: with the simulator's noise off a cell is its truth at its centre to within the
///   12-bit ADC's rounding and the cell's curvature (second order in its 1/8 of the patch):
///   the signed median within ±3·10⁻⁵ (a uniform scale error of the cells, such as dividing
///   by the white's patch mean of the irradiance twice, 1.5·10⁻⁴ here, fails it).
/// - Pixels: the default simulated camera puts 32 × 32 pixels on the 20 mm patch (a real
///   camera at 400 mm about 500 × 500), so a cell of 8 averages 16. With 256 × 256, a cell
///   has the 1,024 pixels the default camera gives a whole pose, and its median error is no
///   worse than one cell's on the default camera.
#[test]
fn a_cells_error_is_its_noise_and_a_finer_camera_brings_it_under_one_cells() {
    let r = runs();
    let truth = Material::preset("red-plastic").unwrap();
    let (rel, z) = errors(&cell_samples(&r.eight), &truth);
    let (rel1, z1) = errors(&RunStore::open(&r.one).unwrap().samples().unwrap(), &truth);
    let abs = |v: &[f64]| median(v.iter().map(|x| x.abs()).collect());
    let (z8, z1) = (abs(&z), abs(&z1));
    println!("median |z|: cells = 8 {z8:.3}, cells = 1 {z1:.3} (normal: 0.674)");
    assert!((0.55..0.80).contains(&z8), "median |z| of the cells: {z8}");

    let (clean, _) = errors(&cell_samples(&r.eight_clean), &truth);
    let (signed, size) = (median(clean.clone()), abs(&clean));
    println!("noise off, cells = 8: median relative error {size:.2e}, signed {signed:.2e}");
    assert!(signed.abs() < 3e-5 && size < 2e-4, "noise off: {signed:e} signed, {size:e}");

    let fine = cell_samples(&r.eight_fine);
    let (rel_fine, z_fine) = errors(&fine, &truth);
    let (m1, m8, m_fine) = (abs(&rel1), abs(&rel), abs(&rel_fine));
    let within = gonio::accuracy::sample_error(&fine, &truth).within_3_sigma;
    println!(
        "median relative error: cells = 1 {:.4} %, cells = 8 {:.4} %, cells = 8 at {FINE_ROI_PX}² \
         pixels {:.4} % (median |z| {:.3}, within 3σ {:.2} %)",
        100.0 * m1,
        100.0 * m8,
        100.0 * m_fine,
        abs(&z_fine),
        100.0 * within
    );
    assert!(m_fine <= m1, "cells on the finer camera {m_fine}, one cell on the default {m1}");
    assert!(within >= 0.99, "{within}");
    assert_eq!(fine.len(), 64 * r.plan.poses.len());
}

/// The study's metric (`tradeoff::cells::table_score`: the R3 validation set, a hole
/// counting as error one) on the 8-cell capture's tables: resampled to the bin centres
/// (`export::resample`), the table covers more of the validation set than binned and errs
/// less on it; on the poses the binned table covers, it errs less there too (binned, a bin
/// holds its samples' mean at their own angles, read as if at its centre).
#[test]
fn the_resampled_table_beats_the_binned_one_on_the_study_metric() {
    use gonio::tradeoff::cells::{table_score, validation_set};
    let r = runs();
    let truth = Material::preset("red-plastic").unwrap();
    let validation = validation_set(&Planner::new(&r.config), 8192);
    let samples = cell_samples(&r.eight);
    let (binned, _) = gonio::export::merl_from_samples(&samples, Default::default());
    let (resampled, fill) = gonio::export::merl_resampled(&samples, Default::default());
    let (b, s) =
        (table_score(&binned, &truth, &validation), table_score(&resampled, &truth, &validation));
    let covered: Vec<gonio::pose::Pose> = validation
        .iter()
        .filter(|p| binned.lookup_interpolated(p.wi(), p.wo()).is_some())
        .cloned()
        .collect();
    let (bc, sc) =
        (table_score(&binned, &truth, &covered), table_score(&resampled, &truth, &covered));
    println!("binned {b:?}\nresampled {s:?} ({fill:?})");
    println!("on the {} poses binned covers: binned {bc:?}\nresampled {sc:?}", covered.len());
    assert!(s.covered > b.covered && s.error < b.error, "{b:?} {s:?}");
    assert!(covered.len() >= 10, "{}", covered.len());
    assert!(sc.covered_error < bc.covered_error, "{bc:?} {sc:?}");
}
