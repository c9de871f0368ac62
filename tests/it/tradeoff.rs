//! `gonio tradeoff` end to end on the in-process simulator: a small study (grid and
//! rusinkiewicz × two budgets on red-plastic, plus a two-point roughness sweep) writes its CSVs
//! with the documented headers and PNGs of the requested size; its errors are measured against
//! the simulator's ground truth (the mounted material), so they must be small where the data
//! determine the fit, fall with the grid's budget, and blow up when the specular peak is
//! narrower than the grid's step. A cell whose fit cannot work is a row saying why.

use std::collections::HashMap;
use std::path::Path;

use gonio::store::RunStore;
use gonio::tradeoff::{self, StrategyKind, Study, ROUGHNESS_HEADER, TRADEOFF_HEADER};

const TRADEOFF_COLUMNS: [&str; 15] = [
    "strategy",
    "budget",
    "repeat",
    "poses",
    "rig_s",
    "wall_s",
    "rms_error",
    "sample_rms_error",
    "kd_error",
    "ks_error",
    "m_error",
    "n_error",
    "fit_model",
    "status",
    "fit_status",
];

type Row = HashMap<String, String>;

fn read_csv(path: &Path) -> (Vec<String>, Vec<Row>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            header.iter().cloned().zip(rec.iter().map(String::from)).collect()
        })
        .collect();
    (header, rows)
}

fn num(row: &Row, col: &str) -> f64 {
    row[col].parse().unwrap_or_else(|_| panic!("{col} = {:?} in {row:?}", row[col]))
}

fn find<'a>(rows: &'a [Row], strategy: &str, key: &str, value: &str) -> &'a Row {
    rows.iter()
        .find(|r| r["strategy"] == strategy && r[key] == value)
        .unwrap_or_else(|| panic!("no row {strategy} {key}={value}"))
}

fn png_size(path: &Path) -> (u32, u32) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (img.width(), img.height())
}

#[test]
fn a_small_study_writes_its_files_and_its_errors_behave() {
    let dir = tempfile::tempdir().unwrap();
    let mut study = Study::new("red-plastic", dir.path());
    study.strategies = vec![StrategyKind::Grid, StrategyKind::Rusinkiewicz];
    study.budgets = vec![30, 150];
    study.roughness = vec![0.02, 0.4];
    study.roughness_budget = 100;
    study.chart_size = (640, 480);
    let mut seen = Vec::new();
    let outcome = tradeoff::run(&study, &mut |p| seen.push((p.index, p.total))).unwrap();
    assert_eq!(seen, (1..=8).map(|i| (i, 8)).collect::<Vec<_>>());

    // tradeoff.csv: the documented header, one row per strategy × budget.
    let (header, rows) = read_csv(&dir.path().join("tradeoff.csv"));
    assert_eq!(header, TRADEOFF_COLUMNS);
    assert_eq!(TRADEOFF_HEADER, TRADEOFF_COLUMNS);
    assert_eq!(rows.len(), 4);
    for r in &rows {
        assert_eq!((r["status"].as_str(), r["fit_status"].as_str()), ("ok", "ok"), "{r:?}");
        assert_eq!(r["fit_model"], "cook-torrance");
        // Poses as the run file holds them, near the budget.
        let run = dir.path().join(format!("runs/{}-b{}-r0.gonio", r["strategy"], r["budget"]));
        let samples = RunStore::open(&run).unwrap().samples().unwrap();
        assert_eq!(samples.len() as f64, num(r, "poses"));
        let ratio = num(r, "poses") / num(r, "budget");
        assert!((0.7..=1.3).contains(&ratio), "{r:?}");
        // Rig time covers every committed sample's clock.
        let last = samples.iter().map(|s| s.rig_time_s).fold(0.0, f64::max);
        assert!(num(r, "rig_s") >= last && last > 0.0, "{r:?}");
        // The right model family on noise-level data: the fit is within 1 % of the truth.
        assert!(num(r, "rms_error") < 0.01, "{r:?}");
        assert!(num(r, "m_error") < 0.01 && num(r, "kd_error") < 0.02, "{r:?}");
    }
    // Error falls with budget for the grid, over 6 draws (this study's seed and 5 more). One
    // draw is too few: from 30 to 150 poses the errors fall only 1.3× (RMS), 1.6× (m) and
    // 1.9× (n) in RMS over 20 seeds, and a single draw's error is noise-driven, so one seed
    // alone failed some `fell` 13 times in 20 (10 with overlapped exposure and 10 without,
    // the same distributions). The geometric mean over the three of the RMS over 6 draws at
    // 30 against that at 150, resampled from those 20 seeds, is ≤ 1 in 0.8 % of draws.
    let (small, large) =
        (find(&rows, "grid", "budget", "30"), find(&rows, "grid", "budget", "150"));
    let more_dir = tempfile::tempdir().unwrap();
    let mut more = Study::new("red-plastic", more_dir.path());
    more.config.sim.seed = study.config.sim.seed + 1;
    more.strategies = vec![StrategyKind::Grid];
    more.budgets = vec![30, 150];
    more.repeats = 5;
    more.roughness = Vec::new();
    more.chart_size = (320, 240);
    tradeoff::run(&more, &mut |_| {}).unwrap();
    let (_, more_rows) = read_csv(&more_dir.path().join("tradeoff.csv"));
    let rms_over = |budget: &str, col: &str| {
        let draws: Vec<f64> = std::iter::once(if budget == "30" { small } else { large })
            .chain(more_rows.iter().filter(|r| r["budget"] == budget))
            .map(|r| num(r, col))
            .collect();
        assert_eq!(draws.len(), 6, "{budget}");
        (draws.iter().map(|e| e * e).sum::<f64>() / 6.0).sqrt()
    };
    let fell: Vec<f64> = ["rms_error", "m_error", "n_error"]
        .iter()
        .map(|col| rms_over("30", col) / rms_over("150", col))
        .collect();
    let geometric_mean = fell.iter().map(|x| x.ln()).sum::<f64>().exp().cbrt();
    assert!(geometric_mean > 1.0, "30 → 150 poses, RMS error over 6 draws fell by {fell:?}");
    assert!(num(large, "rig_s") > num(small, "rig_s"));

    // roughness.csv: the sweep's header; the grid fails where the peak is narrower than its
    // step (m = 0.02: the lobe is ~1° wide, the grid's step ~15°) and not at m = 0.4.
    let (header, rrows) = read_csv(&dir.path().join("roughness.csv"));
    assert_eq!(header, ROUGHNESS_HEADER);
    assert_eq!(header[..3], ["strategy", "budget", "roughness"]);
    assert_eq!(rrows.len(), 4);
    let broad = find(&rrows, "grid", "roughness", "0.4");
    let narrow = find(&rrows, "grid", "roughness", "0.02");
    assert_eq!(broad["fit_status"], "ok");
    assert!(num(broad, "rms_error") < 0.01, "{broad:?}");
    // A failed fit is the worst outcome; else the error must be far larger.
    if narrow["fit_status"] == "ok" {
        assert!(num(narrow, "rms_error") > 10.0 * num(broad, "rms_error"), "{narrow:?}");
    } else {
        assert!(narrow["fit_status"].starts_with("fit failed: "), "{narrow:?}");
        assert_eq!((narrow["status"].as_str(), narrow["rms_error"].as_str()), ("fit_failed", ""));
    }

    // Charts: valid PNGs of the requested size.
    for name in ["tradeoff.png", "roughness.png"] {
        assert_eq!(png_size(&dir.path().join(name)), (640, 480), "{name}");
    }
    assert_eq!(outcome.summary.len(), 4);

    // The 5 % figures: every fit here is under 1 %, so each strategy reaches the target at its
    // smallest budget, and the grid's sweep holds at m = 0.4 (and fails at 0.02 if it failed).
    assert_eq!(outcome.reach.len(), 2);
    for (name, reach) in &outcome.reach {
        let first = find(&rows, name, "budget", "30");
        let want = tradeoff::Reach::Reached {
            budget: 30,
            rig_s: num(first, "rig_s"),
            error: num(first, "rms_error"),
            at_smallest: true,
            above_again: None,
        };
        assert_eq!(reach.budget, want, "{name}");
        let (budget, crossing) = reach.roughness.as_ref().unwrap();
        assert_eq!(*budget, 100);
        let narrow = find(&rrows, name, "roughness", "0.02");
        let narrow_ok = narrow["fit_status"] == "ok" && num(narrow, "rms_error") <= 0.05;
        let want = if narrow_ok {
            tradeoff::RoughnessReach::Holds { down_to: 0.02 }
        } else {
            tradeoff::RoughnessReach::FailsBelow {
                holds_to: 0.4,
                fails_at: 0.02,
                error_there: narrow["rms_error"].parse().ok(),
                ok_again_below: None,
            }
        };
        assert_eq!(*crossing, want, "{name}");
    }
    // summary.txt holds the same figures as the printed report.
    let text = std::fs::read_to_string(dir.path().join("summary.txt")).unwrap();
    assert!(text.contains("Rig time to reach 5 % RMS error"), "{text}");
    for (name, reach) in &outcome.reach {
        assert!(text.contains(&format!("{name:<13} {reach}")), "{name}: {text}");
    }
    assert!(outcome.written.contains(&dir.path().join("summary.txt")));
}

#[test]
fn a_cell_that_cannot_be_fitted_is_a_row_saying_why() {
    let dir = tempfile::tempdir().unwrap();
    let mut study = Study::new("red-plastic", dir.path());
    study.strategies = vec![StrategyKind::Grid];
    study.budgets = vec![5];
    study.roughness = Vec::new();
    let outcome = tradeoff::run(&study, &mut |_| {}).unwrap();
    let (_, rows) = read_csv(&dir.path().join("tradeoff.csv"));
    assert_eq!(rows.len(), 1);
    let status = &rows[0]["fit_status"];
    // Cook–Torrance has 6 parameters; the fitter asks for at least 12 samples.
    assert!(status.starts_with("fit failed: ") && status.contains("12"), "{status}");
    assert_eq!(rows[0]["rms_error"], "");
    assert!(num(&rows[0], "poses") < 12.0);
    assert_eq!(rows[0]["status"], "fit_failed");
    // No "reached" claim; the cell is on the chart as a cross (it has a rig time) and listed
    // in summary.txt.
    assert_eq!(outcome.reach[0].1.budget, tradeoff::Reach::NotReached { best: None });
    assert_eq!(png_size(&dir.path().join("tradeoff.png")), gonio::chart::STUDY_CHART_SIZE);
    assert!(num(&rows[0], "rig_s") > 0.0);
    let text = std::fs::read_to_string(dir.path().join("summary.txt")).unwrap();
    assert!(text.contains("not reached (no fit succeeded)"), "{text}");
    assert!(text.contains("grid budget 5 repeat 0: fit_failed: fit failed: "), "{text}");
}

#[test]
fn a_study_needs_the_simulated_rig_and_sane_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let mut study = Study::new("red-plastic", dir.path());
    study.config.bus.port = "/dev/ttyUSB0".into();
    let e = tradeoff::run(&study, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("bus.port") && e.contains("/dev/ttyUSB0"), "{e}");

    let mut study = Study::new("red-plastic", dir.path());
    study.roughness = vec![0.0];
    let e = tradeoff::run(&study, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("--roughness") && e.contains("0.001"), "{e}");

    let study = Study::new("no-such-material", dir.path());
    let e = tradeoff::run(&study, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("no-such-material"), "{e}");
    // Nothing was captured for a refused study.
    assert!(!dir.path().join("tradeoff.csv").exists());
}

/// The cells study (`gonio tradeoff --cells`), small: red-plastic on two grids with 1 and 4
/// cells per side, on the default 20 mm patch and on a 40 mm one. The same plan with 4 cells
/// costs the same rig time and fills more MERL bins, so its table covers more of the
/// validation set and its error (a hole counts 1) is lower; the larger patch spans more
/// angles, so its cells fill more bins again; the score's parts agree with each other and
/// with the files.
#[test]
fn the_cells_study_scores_each_table_and_more_cells_cover_more() {
    use gonio::tradeoff::cells::{self, CellsStudy};
    let dir = tempfile::tempdir().unwrap();
    let mut study = CellsStudy::new(dir.path());
    study.materials = vec!["red-plastic".into()];
    study.strategies = vec![StrategyKind::Grid];
    study.cells = vec![1, 4];
    study.budgets = vec![30, 100];
    study.sample_mm = vec![20.0, 40.0];
    study.keep_runs = false;
    study.validation_poses = 1500;
    study.chart_size = (640, 480);
    // The binned table's study (the resampled one: tests/it/resample.rs, cells.rs).
    study.tables = vec![cells::TableKind::Binned];
    let outcome = cells::run(&study, &mut |_, _, _| {}).unwrap();
    assert_eq!(outcome.rows.len(), 8);
    for pair in outcome.rows.chunks(2) {
        let (one, four) = (&pair[0], &pair[1]);
        assert_eq!((one.cells, four.cells, one.budget), (1, 4, four.budget));
        assert_eq!((one.status.as_str(), four.status.as_str()), ("ok", "ok"));
        assert_eq!((one.poses, four.samples), (four.poses, 16 * four.poses));
        assert!((four.rig_s / one.rig_s - 1.0).abs() < 1e-9, "{one:?} {four:?}");
        assert!(four.bins > 4 * one.bins, "{one:?} {four:?}");
        assert!(four.score.covered > one.score.covered, "{one:?} {four:?}");
        assert!(four.table_error < one.table_error, "{one:?} {four:?}");
        for r in pair {
            // A hole counts 1 in each channel: e² = c·e_c² + (1 − c), c the coverage.
            let s = r.score;
            assert_eq!(s.poses, 1500);
            let c = s.coverage();
            let covered = if s.covered == 0 { 0.0 } else { c * s.covered_error.powi(2) };
            let want = (covered + (1.0 - c)).sqrt();
            assert!((s.error - want).abs() < 1e-9, "{r:?}");
            assert_eq!(r.table_error, Some(s.error));
        }
    }
    // The samples cover their truth as the cells test asks (on the default patch), pooled over
    // the default rig's captures: one capture of 105 poses holds ~300 values whose errors share
    // its white calibration's scale error, too few for a 99 % share on its own.
    let default_rig = outcome.rows.iter().filter(|r| r.rig.sample_mm <= 20.0);
    let (within, n) = default_rig.fold((0.0, 0.0), |(w, n), r| {
        (w + r.within_3_sigma * r.samples as f64, n + r.samples as f64)
    });
    assert!(within / n >= 0.99, "{:.2} % within 3σ: {:?}", 100.0 * within / n, outcome.rows);
    // The 40 mm patch: the same poses, and 4 cells fill more bins than on the 20 mm one.
    let (small, large) = outcome.rows.split_at(4);
    for (a, b) in small.iter().zip(large) {
        assert_eq!((a.rig.sample_mm, b.rig.sample_mm), (20.0, 40.0));
        assert_eq!((a.poses, a.cells), (b.poses, b.cells));
        if a.cells == 4 {
            assert!(b.bins as f64 > 1.3 * a.bins as f64, "{a:?} {b:?}");
        }
    }
    // Every capture was scored, and its run removed.
    assert_eq!(std::fs::read_dir(dir.path().join("runs")).unwrap().count(), 0);
    let (header, rows) = read_csv(&dir.path().join("cells.csv"));
    assert_eq!(header[..4], ["material", "strategy", "cells", "budget"]);
    assert_eq!(rows.len(), 8);
    for (row, r) in rows.iter().zip(&outcome.rows) {
        assert_eq!(num(row, "table_rms_error"), r.score.error);
        assert_eq!(num(row, "covered_poses"), r.score.covered as f64);
        assert_eq!(num(row, "sample_mm"), r.rig.sample_mm);
        assert_eq!(num(row, "camera_mm"), 400.0);
    }
    for tag in ["s20-c400", "s40-c400"] {
        assert_eq!(png_size(&dir.path().join(format!("cells-{tag}.png"))), (640, 480));
    }
    let text = std::fs::read_to_string(dir.path().join("cells.txt")).unwrap();
    assert!(text.contains("counted as 1") && text.contains("×4"), "{text}");
    // The text table is the rows' own lines, then the floor and the bounds.
    for r in &outcome.rows {
        assert!(text.contains(&cells::row_text(r)), "{text}");
    }
    assert!(text.contains("Resolution floor") && text.contains("no hole"), "{text}");
    assert_eq!(outcome.floors.len(), 1);
    assert_eq!(outcome.bounds.len(), 4);

    // A patch larger than the rig allows is refused before anything is captured.
    let mut bad = CellsStudy::new(dir.path().join("bad"));
    bad.sample_mm = vec![800.0];
    let e = cells::run(&bad, &mut |_, _, _| {}).unwrap_err().to_string();
    assert!(e.contains("800 mm") && e.contains("patch"), "{e}");
    assert!(!dir.path().join("bad").exists());
}
