//! `gonio chart RUN [--fit fit.json] --out DIR`: the run's PNG charts (in-plane slices, polar
//! plot, and residuals against θh when a fit is given) into DIR. Thin: arguments in, `chart`
//! does the drawing.

use std::path::PathBuf;

use anyhow::Context;

use gonio::chart;
use gonio::store::RunStore;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run file.
    pub run: PathBuf,
    /// A fitted material (`gonio fit`'s fit.json, or any material file) to draw beside the data.
    #[arg(long)]
    pub fit: Option<PathBuf>,
    /// Directory for the PNGs (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let store = RunStore::open(&args.run)?;
    let samples = store.samples()?;
    let fit = match &args.fit {
        Some(p) => Some(
            gonio_brdf::Material::from_path(p)
                .with_context(|| format!("reading the fitted material {}", p.display()))?,
        ),
        None => None,
    };
    let sentinels = store.sentinels()?;
    let fit = fit.as_ref().map(|m| m as &dyn gonio_brdf::Brdf);
    let made = chart::run_charts(&samples, &sentinels, fit, &args.out)?;
    for p in &made.written {
        println!("wrote {}", p.display());
    }
    for (name, why) in &made.skipped {
        println!("skipped {name}: {why}");
    }
    if made.written.is_empty() {
        anyhow::bail!("{}: no chart could be drawn from this run", args.run.display());
    }
    Ok(())
}
