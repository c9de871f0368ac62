//! `gonio coverage`: do the reported standard errors cover the truth? Captures the issue-15
//! materials on the in-process simulator and prints, per case, the share within 3σ, the spread
//! of the normalized errors, the worst unflagged one and the fit's σ-distance. Thin: the study
//! is `gonio::tradeoff::coverage`.

use std::path::PathBuf;

use anyhow::Context;

use gonio::config::RigConfig;
use gonio::tradeoff::coverage::{self, CoverageStudy, CoverageTable};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory for the runs and the material files.
    #[arg(long)]
    pub out: PathBuf,
    /// Captures per case (simulator seeds sim.seed, sim.seed + 1, …).
    #[arg(long, default_value_t = 1)]
    pub seeds: u32,
    /// A small subset: the plastic and a Lambert grey on the grid.
    #[arg(long)]
    pub quick: bool,
    /// Only the cases whose label ("material / plan / patch") contains this text
    /// (repeatable: any of them).
    #[arg(long = "case", value_name = "TEXT")]
    pub cases: Vec<String>,
    /// Skip the fits.
    #[arg(long)]
    pub no_fit: bool,
    /// Print the rows as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Backlash set on every axis of the simulated rig, degrees (full play; 0: none).
    #[arg(long, default_value_t = coverage::DEFAULT_BACKLASH_DEG)]
    pub backlash_deg: f64,
    /// Repeatability set on every axis (1σ the encoder does not see), degrees (0: none).
    #[arg(long, default_value_t = coverage::DEFAULT_REPEATABILITY_DEG)]
    pub repeatability_deg: f64,
    /// Rig config (TOML) of a simulated rig (bus.port = "sim"); the default rig when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(p) => RigConfig::load(p)?,
        None => RigConfig::default_rig(),
    };
    let study = CoverageStudy {
        config,
        cases: coverage::select(coverage::cases(args.quick), &args.cases),
        seeds: args.seeds,
        fit: !args.no_fit,
        out: args.out.clone(),
        backlash_deg: args.backlash_deg,
        repeatability_deg: args.repeatability_deg,
    };
    let total = study.cases.len();
    let mut done = 0;
    let mut progress = |r: &coverage::CoverageRow| {
        done += 1;
        if !args.json {
            eprintln!("[{done:>2}/{total}] {}", r.case);
        }
    };
    let rows = coverage::run(&study, &mut progress).context("gonio coverage")?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "Coverage of the reported σ (z = (v − t)/σ at the measured angles, {} seed(s)):",
            args.seeds
        );
        println!();
        print!("{}", CoverageTable(&rows));
    }
    Ok(())
}
