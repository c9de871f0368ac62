//! The cells study's kept run files (`gonio::tradeoff::cells::kept`): a re-run into the same
//! `--out` rescores a kept run that is the same complete capture, and captures afresh one of
//! another config, plan, material (its recorded parameters, not its label) or measurement code
//! revision, saying why. Owns those re-run checks; the cells themselves are `cells`'.

use gonio::store::RunStore;

/// The run files of `dir`'s study (`runs/*.gonio`) by name, with their modification times.
fn run_files(dir: &std::path::Path) -> Vec<(std::path::PathBuf, std::time::SystemTime)> {
    let mut v: Vec<_> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "gonio"))
        .map(|p| {
            let t = std::fs::metadata(&p).unwrap().modified().unwrap();
            (p, t)
        })
        .collect();
    v.sort();
    v
}

/// A row as a re-run must give it again: all but the wall time and where its run came from.
fn scored(r: &gonio::tradeoff::cells::CellsRow) -> gonio::tradeoff::cells::CellsRow {
    gonio::tradeoff::cells::CellsRow { wall_s: 0.0, run: Default::default(), ..r.clone() }
}

/// The cells study re-run into the same directory (a long study resumes after a kill, a new
/// table rule rescores without capturing): each kept run file holding the same complete
/// capture is rescored, not captured again — its rows equal the first run's and the file is
/// untouched — while one of another config (the simulator's seed) or an incomplete one is
/// captured afresh, saying why. Budgets per cells count (`--cells-budgets`) give each count its
/// own captures; a count the study does not run is refused by name.
#[test]
fn a_rerun_rescores_kept_runs_and_captures_changed_or_incomplete_ones_afresh() {
    use gonio::store::RunStatus;
    use gonio::tradeoff::cells::{self, CellsStudy, RunSource};
    use gonio::tradeoff::StrategyKind;
    let dir = tempfile::tempdir().unwrap();
    let mut study = one_cell_study(dir.path(), "red-plastic");
    study.cells = vec![1, 2];
    study.cells_budgets = vec!["1=30,60".parse().unwrap()];
    let mut sources = Vec::new();
    let mut run = |s: &CellsStudy| {
        sources.clear();
        let o = cells::run(s, &mut |_, _, r| sources.push(r.run.clone())).unwrap();
        assert_eq!(sources, o.rows.iter().map(|r| r.run.clone()).collect::<Vec<_>>());
        o.rows
    };
    let first = run(&study);
    let keys: Vec<(u32, u32)> = first.iter().map(|r| (r.cells, r.budget)).collect();
    assert_eq!(keys, [(1, 30), (2, 30), (1, 60)]);
    assert!(first.iter().all(|r| r.status == "ok" && r.run == RunSource::Captured), "{first:?}");
    assert!(first[2].poses > first[0].poses, "{first:?}");
    let files = run_files(dir.path());
    assert_eq!(files.len(), 3, "{files:?}");

    // The same study again: every run kept, the same rows, no file written.
    let second = run(&study);
    assert!(second.iter().all(|r| r.run == RunSource::Kept), "{second:?}");
    assert_eq!(
        second.iter().map(scored).collect::<Vec<_>>(),
        first.iter().map(scored).collect::<Vec<_>>()
    );
    assert_eq!(run_files(dir.path()), files);

    // Another simulator seed: the same file names, another capture each, and the reason.
    let mut other = study.clone();
    other.config.sim.seed += 1;
    let third = run(&other);
    for r in &third {
        assert!(
            matches!(&r.run, RunSource::Replaced(why) if why.contains("sim.seed")),
            "{:?}",
            r.run
        );
    }
    assert!(first.iter().zip(&third).all(|(a, b)| a.median_error != b.median_error));
    let after = run_files(dir.path());
    assert!(after.iter().zip(&files).all(|(a, b)| a.0 == b.0 && a.1 > b.1), "{after:?}");

    // An interrupted run is captured again; the complete ones are kept.
    let stored = gonio::store::RunStore::open(&after[0].0).unwrap();
    stored.set_status(RunStatus::Interrupted).unwrap();
    drop(stored);
    let fourth = run(&other);
    let interrupted = fourth
        .iter()
        .filter(|r| matches!(&r.run, RunSource::Replaced(why) if why.contains("incomplete")));
    assert_eq!(interrupted.count(), 1, "{fourth:?}");
    assert_eq!(fourth.iter().filter(|r| r.run == RunSource::Kept).count(), 2, "{fourth:?}");
    for (a, b) in third.iter().zip(&fourth).filter(|(_, b)| b.run == RunSource::Kept) {
        assert_eq!(scored(a), scored(b));
    }

    // A strategy's own budgets win over its cells count's, which win over the study's.
    let mut both = study.clone();
    both.strategies = vec![StrategyKind::Grid, StrategyKind::Adaptive];
    both.cells_budgets.push("adaptive:1=10".parse().unwrap());
    assert_eq!(both.budgets_of(StrategyKind::Grid, 1), [30, 60]);
    assert_eq!(both.budgets_of(StrategyKind::Adaptive, 1), [10]);
    assert_eq!(both.budgets_of(StrategyKind::Adaptive, 2), [30]);

    // Budgets for a count the study does not run, or twice for one, are refused by name.
    let mut bad = study.clone();
    bad.cells_budgets = vec!["8=300".parse().unwrap()];
    let e = cells::run(&bad, &mut |_, _, _| {}).unwrap_err().to_string();
    assert!(e.contains("--cells-budgets") && e.contains("8 cells"), "{e}");
    bad.cells_budgets = vec!["grid:1=30".parse().unwrap(), "grid:1=60".parse().unwrap()];
    let e = cells::run(&bad, &mut |_, _, _| {}).unwrap_err().to_string();
    assert!(e.contains("grid:1 cells is named twice"), "{e}");
    bad.cells_budgets = vec!["adaptive:1=30".parse().unwrap()];
    let e = cells::run(&bad, &mut |_, _, _| {}).unwrap_err().to_string();
    assert!(e.contains("adaptive is not one of"), "{e}");
    for (entry, why) in [
        ("8", "is not [STRATEGY:]CELLS="),
        ("x=3", "`x` is not a cells count"),
        ("8=3,y", "`y` is not a budget"),
        ("spiral:8=3", "unknown strategy"),
    ] {
        let e = entry.parse::<cells::CellsBudgets>().unwrap_err();
        assert!(e.contains(why) && e.contains(entry), "{entry}: {e}");
    }
}

/// A study of a user's material file (its label is the file's path): re-run, the kept run is
/// rescored; with the file edited under the same path (roughness 0.2 → 0.3), the run is
/// captured afresh, the reason naming the parameter, its old and its new value — the file's
/// path, the label and the config being the same — and that capture is kept in turn. A run
/// without the material record (an earlier gonio's) is kept only while the file is older.
#[test]
fn a_rerun_captures_afresh_when_a_material_file_was_edited_under_the_same_path() {
    use gonio::tradeoff::cells::{self, CellsStudy, RunSource};
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sample.toml");
    let material = |m: f64| {
        let text = format!(
            "model = \"cook-torrance\"\nkd = [0.5, 0.05, 0.04]\nks = [0.5, 0.5, 0.5]\nroughness = {m}\nior = 1.5\n"
        );
        std::fs::write(&file, text).unwrap();
    };
    material(0.2);
    let study = one_cell_study(dir.path(), &file.display().to_string());
    let run = |s: &CellsStudy| cells::run(s, &mut |_, _, _| {}).unwrap().rows;
    let first = run(&study);
    assert_eq!(first.len(), 1, "{first:?}");
    assert!(first[0].status == "ok" && first[0].run == RunSource::Captured, "{first:?}");
    // The run is named after the path, inside the study's `runs`.
    let files = run_files(dir.path());
    assert_eq!(files.len(), 1, "{files:?}");
    let again = run(&study);
    assert_eq!(again[0].run, RunSource::Kept, "{again:?}");
    assert_eq!(run_files(dir.path()), files);

    material(0.3);
    let edited = run(&study);
    let why = match &edited[0].run {
        RunSource::Replaced(why) => why.clone(),
        other => panic!("the edited material's run was not captured afresh: {other:?}"),
    };
    assert!(why.contains("of another material") && why.contains("roughness 0.2 → 0.3"), "{why}");
    assert!(why.contains(&file.display().to_string()), "{why}");
    assert!(!why.contains("config") && !why.contains("label"), "{why}");
    assert_ne!(edited[0].median_error, first[0].median_error);
    let after = run_files(dir.path());
    assert!(after[0].0 == files[0].0 && after[0].1 > files[0].1, "{after:?}");
    let kept = run(&study);
    assert_eq!(kept[0].run, RunSource::Kept, "{kept:?}");
    assert_eq!(scored(&kept[0]), scored(&edited[0]));

    // A run of an earlier gonio records no material: kept while its file is older than the
    // run file, captured afresh once the file is written again.
    let db = rusqlite::Connection::open(&files[0].0).unwrap();
    db.execute("DELETE FROM events WHERE kind = 'material'", []).unwrap();
    drop(db);
    let legacy = run(&study);
    assert_eq!(legacy[0].run, RunSource::Kept, "{legacy:?}");
    material(0.3);
    let rewritten = run(&study);
    assert!(
        matches!(&rewritten[0].run, RunSource::Replaced(why)
            if why.contains("without a record of its material's parameters")
                && why.contains("written since")),
        "{:?}",
        rewritten[0].run
    );
}

/// A small cells study of `material` into `out`: the grid strategy, 1 cell, one budget of 30
/// poses, the binned table (the kept-run tests' study).
fn one_cell_study(out: &std::path::Path, material: &str) -> gonio::tradeoff::cells::CellsStudy {
    use gonio::tradeoff::cells::{CellsStudy, TableKind};
    let mut study = CellsStudy::new(out);
    study.materials = vec![material.into()];
    study.strategies = vec![gonio::tradeoff::StrategyKind::Grid];
    study.cells = vec![1];
    study.budgets = vec![30];
    study.validation_poses = 500;
    study.chart_size = (320, 240);
    study.tables = vec![TableKind::Binned];
    study
}

/// The measurement code's revision (`measure::REVISION`) a study capture records in its run:
/// a kept run recorded by another revision holds samples today's code would not make, so a
/// re-run captures it afresh, the reason naming both revisions — and keeps that capture in
/// turn; a run with no record (captured by gonio before the record existed) is kept, its row's
/// source (the CSV's `run`) saying its revision is not recorded.
#[test]
fn a_rerun_captures_afresh_a_run_of_another_measurement_revision() {
    use gonio::measure::REVISION;
    use gonio::tradeoff::cells::{self, CellsStudy, RunSource};
    let dir = tempfile::tempdir().unwrap();
    let study = one_cell_study(dir.path(), "red-plastic");
    let run = |s: &CellsStudy| cells::run(s, &mut |_, _, _| {}).unwrap().rows;
    let first = run(&study);
    assert!(first.len() == 1 && first[0].run == RunSource::Captured, "{first:?}");
    let files = run_files(dir.path());
    assert_eq!(files.len(), 1, "{files:?}");
    let recorded = |path: &std::path::Path| -> Vec<serde_json::Value> {
        let events = RunStore::open(path).unwrap().events().unwrap();
        events.into_iter().filter(|e| e.kind == "measure_revision").map(|e| e.data).collect()
    };
    assert_eq!(recorded(&files[0].0), [serde_json::json!({ "revision": REVISION })]);

    // The run as an earlier revision would have recorded it: captured afresh, saying why.
    let db = rusqlite::Connection::open(&files[0].0).unwrap();
    let older = serde_json::json!({ "revision": REVISION - 1 }).to_string();
    let edited = db
        .execute("UPDATE events SET data_json = ?1 WHERE kind = 'measure_revision'", [older])
        .unwrap();
    assert_eq!(edited, 1);
    drop(db);
    let stale = run(&study);
    let why = match &stale[0].run {
        RunSource::Replaced(why) => why.clone(),
        other => panic!("the other revision's run was not captured afresh: {other:?}"),
    };
    let change = format!("measure::REVISION {} → {REVISION}", REVISION - 1);
    assert!(why.contains("another revision of the measurement code") && why.contains(&change));
    assert!(!why.contains("config") && !why.contains("material"), "{why}");
    let after = run_files(dir.path());
    assert!(after[0].0 == files[0].0 && after[0].1 > files[0].1, "{after:?}");
    assert_eq!(recorded(&after[0].0), [serde_json::json!({ "revision": REVISION })]);
    let kept = run(&study);
    assert_eq!(kept[0].run, RunSource::Kept, "{kept:?}");
    assert_eq!(scored(&kept[0]), scored(&stale[0]));

    // A run without the record: kept, untouched, with the caveat in its source.
    let db = rusqlite::Connection::open(&after[0].0).unwrap();
    db.execute("DELETE FROM events WHERE kind = 'measure_revision'", []).unwrap();
    drop(db);
    let unrecorded_files = run_files(dir.path());
    let unrecorded = run(&study);
    assert_eq!(unrecorded[0].run, RunSource::KeptRevisionUnknown, "{unrecorded:?}");
    assert_eq!(unrecorded[0].run.text(), "kept (revision not recorded)");
    assert_eq!(scored(&unrecorded[0]), scored(&stale[0]));
    assert_eq!(run_files(dir.path()), unrecorded_files);
    let csv = std::fs::read_to_string(dir.path().join("cells.csv")).unwrap();
    assert!(csv.contains("kept (revision not recorded)"), "{csv}");
}
