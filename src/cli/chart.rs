//! `gonio chart RUN|TABLE [--fit fit.json] --out DIR`: the PNG charts (in-plane slices, polar
//! plot, and residuals against θh when a fit is given) of a run or of a table (MERL, ASTM,
//! gonio CSV, RGL `.bsdf`) into DIR. Thin: arguments in, `chart` does the drawing.

use std::path::PathBuf;

use anyhow::Context;

use gonio::chart;
use gonio::export::Data;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run file, or a table: a MERL .binary, an ASTM E1392 file, a gonio CSV or an RGL
    /// .bsdf (detected from the content).
    #[arg(value_name = "RUN|TABLE")]
    pub run: PathBuf,
    /// A fitted material (`gonio fit`'s fit.json, or any material file) to draw beside the data.
    #[arg(long)]
    pub fit: Option<PathBuf>,
    /// Directory for the PNGs (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    // A table is thinned to at most 20,000 entries (a MERL table has ~1.4 million).
    let data = Data::open(&args.run, Some(20_000))?;
    let samples = data.samples()?;
    let fit = match &args.fit {
        Some(p) => Some(
            gonio_brdf::Material::from_path(p)
                .with_context(|| format!("reading the fitted material {}", p.display()))?,
        ),
        None => None,
    };
    // A run's lamp-drift sentinels (drift.png); a table has none.
    let sentinels = match &data {
        Data::Run(store) => store.sentinels()?,
        _ => Vec::new(),
    };
    let fit = fit.as_ref().map(|m| m as &dyn gonio_brdf::Brdf);
    let made = chart::run_charts(&samples, &sentinels, fit, &args.out)?;
    for p in &made.written {
        println!("wrote {}", p.display());
    }
    for (name, why) in &made.skipped {
        println!("skipped {name}: {why}");
    }
    if made.written.is_empty() {
        anyhow::bail!("{}: no chart could be drawn from these data", args.run.display());
    }
    Ok(())
}
