//! `gonio tradeoff`: the speed-against-accuracy study on the in-process simulator — rig time
//! against fit error per strategy and budget, and the error-against-roughness failure sweep;
//! `--cells` and `--anisotropy` run the cells study and the anisotropy sweep instead.
//! Thin: parses arguments, prints progress and the tables; the study is `gonio::tradeoff`.

use std::path::PathBuf;

use anyhow::Context;

use gonio::config::RigConfig;
use gonio::fit::ModelChoice;
use gonio::tradeoff::report::{ProgressLine, RoughnessTable, TradeoffTable};
use gonio::tradeoff::{self, StrategyKind, Study};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The truth the simulator mounts: a material preset or a material file.
    #[arg(long, default_value = "red-plastic")]
    pub material: String,
    /// Strategies to compare (comma-separated): grid, rusinkiewicz, adaptive.
    #[arg(long, value_delimiter = ',', default_value = "grid,rusinkiewicz,adaptive")]
    pub strategies: Vec<StrategyKind>,
    /// Sample budgets in poses (comma-separated); in the cells study, those of every cells
    /// count --cells-budgets does not name.
    #[arg(long, value_delimiter = ',', default_value = "50,100,200,500,1000,2000")]
    pub budgets: Vec<u32>,
    /// Captures per strategy and budget, each with its own simulator seed.
    #[arg(long, default_value_t = 1)]
    pub repeats: u32,
    /// Directory for tradeoff.csv/png, roughness.csv/png and the runs.
    #[arg(long)]
    pub out: PathBuf,
    /// Beckmann m of the failure sweep (comma-separated; "none" to skip it).
    #[arg(long, value_delimiter = ',', default_value = "0.02,0.05,0.1,0.2,0.4,0.8")]
    pub roughness: Vec<String>,
    /// Budget of every strategy in the roughness sweep.
    #[arg(long, default_value_t = 200)]
    pub roughness_budget: u32,
    /// Model to fit: lambert, cook-torrance, cook-torrance-walter, auto [the truth's family].
    #[arg(long)]
    pub model: Option<ModelChoice>,
    /// Error whose rig time is reported, percent.
    #[arg(long, default_value_t = 5.0)]
    pub target_percent: f64,
    /// Size of the charts, pixels (WIDTHxHEIGHT).
    #[arg(long, default_value = "1000x700", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Rig config (TOML) of a simulated rig (bus.port = "sim"); the default rig when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run the cells study instead (`[measure] cells` as a dimension, comma-separated cells
    /// per side, e.g. 1,4,8): the measured table's error, no fit (`gonio::tradeoff::cells`).
    #[arg(long, value_delimiter = ',')]
    pub cells: Vec<u32>,
    /// The cells study's budgets of one cells count, [STRATEGY:]CELLS=BUDGET,BUDGET,… (repeat
    /// the flag for each count, e.g. --cells-budgets 1=10000,30000,100000 --cells-budgets
    /// 8=300,1000 --cells-budgets adaptive:1=10000,20000); a strategy's own entry wins, a
    /// count not named takes --budgets. A study re-run into the same --out rescores each
    /// kept run file that holds the same complete capture instead of capturing it again.
    #[arg(long)]
    pub cells_budgets: Vec<tradeoff::cells::CellsBudgets>,
    /// The cells study's materials (presets, files, or `glossy`: red-plastic at m = 0.1).
    #[arg(long, value_delimiter = ',', default_value = "glossy,red-plastic")]
    pub cells_materials: Vec<String>,
    /// The cells study's strategies.
    #[arg(long, value_delimiter = ',', default_value = "grid,adaptive")]
    pub cells_strategies: Vec<StrategyKind>,
    /// The cells study's target table error, percent.
    #[arg(long, default_value_t = 1.0)]
    pub cells_target_percent: f64,
    /// The cells study's patch edges, mm (comma-separated; the config's `sample.size_mm` when
    /// omitted). Every pair with --cells-camera-mm is a rig of the study.
    #[arg(long, value_delimiter = ',')]
    pub cells_sample_mm: Vec<f64>,
    /// The cells study's camera distances, mm (comma-separated; the config's
    /// `camera.distance_mm` when omitted).
    #[arg(long, value_delimiter = ',')]
    pub cells_camera_mm: Vec<f64>,
    /// Remove each capture's run file once its table is scored (a 3,000-pose run at 8 cells
    /// is about 100 MB); kept under DIR/runs by default.
    #[arg(long)]
    pub cells_drop_runs: bool,
    /// The cells study's tables of each capture (comma-separated): binned (each bin the mean
    /// of its samples) and/or resampled (each bin the value at its centre from the samples
    /// near it); each is scored, a row per capture and table.
    #[arg(long, value_delimiter = ',', default_value = "binned,resampled")]
    pub cells_table: Vec<tradeoff::cells::TableKind>,
    /// Run the anisotropy sweep instead (comma-separated m_y/m_x, e.g. 1,2,4,8): a three-axis
    /// isotropic capture + fit against a four-axis capture + anisotropic fit
    /// (`gonio::tradeoff::aniso`); the error target is --target-percent.
    #[arg(long, value_delimiter = ',')]
    pub anisotropy: Vec<f64>,
    /// The anisotropy sweep's truth family (a preset or file; its roughness is replaced).
    #[arg(long, default_value = "satin-plastic")]
    pub anisotropy_material: String,
    /// The anisotropy sweep's fixed m_x.
    #[arg(long, default_value_t = 0.08)]
    pub anisotropy_mx: f64,
    /// The anisotropy sweep's budgets in poses (comma-separated), each capture's.
    #[arg(long, value_delimiter = ',', default_value = "300")]
    pub anisotropy_budgets: Vec<u32>,
    /// The anisotropy sweep's strategy: rusinkiewicz or grid.
    #[arg(long, default_value = "rusinkiewicz")]
    pub anisotropy_strategy: StrategyKind,
}

/// `gonio tradeoff --anisotropy …`: the anisotropy sweep.
fn run_anisotropy(args: &Args) -> anyhow::Result<()> {
    let mut study = tradeoff::aniso::AnisoStudy::new(&args.out);
    if let Some(p) = &args.config {
        study.config = RigConfig::load(p)?;
    }
    study.material = args.anisotropy_material.clone();
    study.m_x = args.anisotropy_mx;
    study.ratios = args.anisotropy.clone();
    study.budgets = args.anisotropy_budgets.clone();
    study.strategy = args.anisotropy_strategy;
    study.target_error = args.target_percent / 100.0;
    study.chart_size = args.size;
    let mut report = |i: usize, n: usize, r: &tradeoff::aniso::AnisoRow| {
        println!("[{i:>3}/{n}] m_y/m_x {} {}", r.ratio, ProgressLine(&r.row));
    };
    let outcome =
        tradeoff::aniso::run(&study, &mut report).context("gonio tradeoff --anisotropy")?;
    println!();
    print!("{}", tradeoff::aniso::report::SummaryText { study: &study, outcome: &outcome });
    println!();
    println!("wrote:");
    for p in &outcome.written {
        println!("  {}", p.display());
    }
    Ok(())
}

/// `gonio tradeoff --cells …`: the cells study.
fn run_cells(args: &Args) -> anyhow::Result<()> {
    let mut study = tradeoff::cells::CellsStudy::new(&args.out);
    if let Some(p) = &args.config {
        study.config = RigConfig::load(p)?;
    }
    study.materials = args.cells_materials.clone();
    study.strategies = args.cells_strategies.clone();
    study.cells = args.cells.clone();
    study.budgets = args.budgets.clone();
    study.cells_budgets = args.cells_budgets.clone();
    study.target_error = args.cells_target_percent / 100.0;
    study.sample_mm = args.cells_sample_mm.clone();
    study.camera_mm = args.cells_camera_mm.clone();
    study.keep_runs = !args.cells_drop_runs;
    study.tables = args.cells_table.clone();
    study.chart_size = args.size;
    let mut report = |i: usize, n: usize, r: &tradeoff::cells::CellsRow| {
        if i == 1 {
            println!("{:10}{}", "", tradeoff::cells::header_text());
        }
        println!("[{i:>3}/{n}] {}  [{}]", tradeoff::cells::row_text(r), r.run.text());
    };
    let outcome = tradeoff::cells::run(&study, &mut report).context("gonio tradeoff --cells")?;
    println!();
    print!("{}", tradeoff::cells::summary_text(&study, &outcome));
    println!();
    println!("wrote:");
    for p in &outcome.written {
        println!("  {}", p.display());
    }
    Ok(())
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("`{s}` is not WIDTHxHEIGHT in pixels (e.g. 1000x700)");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    Ok((w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?))
}

fn parse_roughness(values: &[String]) -> anyhow::Result<Vec<f64>> {
    if values.iter().all(|v| v.trim().eq_ignore_ascii_case("none") || v.trim().is_empty()) {
        return Ok(Vec::new());
    }
    values
        .iter()
        .map(|v| {
            v.trim().parse::<f64>().with_context(|| format!("--roughness: `{v}` is not a number"))
        })
        .collect()
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !args.cells.is_empty() {
        return run_cells(&args);
    }
    if !args.anisotropy.is_empty() {
        return run_anisotropy(&args);
    }
    let mut study = Study::new(&args.material, &args.out);
    if let Some(p) = &args.config {
        study.config = RigConfig::load(p)?;
    }
    study.strategies = args.strategies.clone();
    study.budgets = args.budgets.clone();
    study.repeats = args.repeats;
    study.roughness = parse_roughness(&args.roughness)?;
    study.roughness_budget = args.roughness_budget;
    study.model = args.model;
    study.target_error = args.target_percent / 100.0;
    study.chart_size = args.size;

    let mut report = |p: &tradeoff::Progress<'_>| {
        println!("[{:>3}/{}] {}", p.index, p.total, ProgressLine(p.row));
    };
    let outcome = tradeoff::run(&study, &mut report).context("gonio tradeoff")?;

    println!();
    println!("Trade-off on {} (fit error: RMS relative error of f·cos θi on a {}° validation set; median over {} repeat(s)):", args.material, study.validation_step_deg, study.repeats);
    println!();
    print!("{}", TradeoffTable(&outcome.summary));
    println!();
    println!("Rig time to reach {} % RMS error:", args.target_percent);
    for (name, reach) in &outcome.reach {
        println!("  {name:<13} {reach}");
    }
    if !outcome.roughness.is_empty() {
        println!();
        println!(
            "Where strategies fail (error against roughness m, budget {}):",
            study.roughness_budget
        );
        println!();
        print!("{}", RoughnessTable(&outcome.roughness));
    }
    let uncharted: Vec<String> = outcome
        .tradeoff
        .iter()
        .chain(&outcome.roughness)
        .filter(|r| r.rms_error.is_none())
        .map(|r| match r.roughness {
            Some(m) => format!("  {} m={m} budget {}: {}", r.strategy, r.budget, r.fit_status),
            None => format!(
                "  {} budget {} repeat {}: {}",
                r.strategy, r.budget, r.repeat, r.fit_status
            ),
        })
        .collect();
    if !uncharted.is_empty() {
        println!();
        println!("Cells with no error (crosses on the charts' top edge, or listed under them):");
        for line in &uncharted {
            println!("{line}");
        }
    }
    if let Some(why) = &outcome.roughness_skipped {
        println!();
        println!("roughness sweep skipped: {why}");
    }
    println!();
    println!("wrote:");
    for p in &outcome.written {
        println!("  {}", p.display());
    }
    Ok(())
}
