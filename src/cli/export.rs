//! `gonio export RUN --format csv|merl|json --out FILE [--from-fit fit.json]`: writes a run out
//! as CSV (+ `<FILE>.json` metadata), a MERL binary table (from the samples, or from a fitted
//! material) or one JSON document with everything. Thin: arguments in, `export` does the work.

use std::path::PathBuf;

use anyhow::{bail, Context};

use gonio::export::{self, MerlBinning};
use gonio::store::RunStore;

/// Output format of `gonio export`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// One header row and one row per measured pose, plus a `<FILE>.json` metadata sidecar.
    Csv,
    /// MERL binary BRDF table (90 θh × 90 θd × 180 φd, −1 = no data), plus a sidecar.
    Merl,
    /// Everything in the run: header, config, calibration, plan, samples, events.
    Json,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run file (written by `gonio capture` or the daemon).
    pub run: PathBuf,
    /// What to write.
    #[arg(long, value_enum)]
    pub format: FormatArg,
    /// The output file.
    #[arg(long)]
    pub out: PathBuf,
    /// MERL only: fill the table from this fitted material (`gonio fit`'s fit.json, or any
    /// material file) instead of the measured samples.
    #[arg(long, value_name = "FIT")]
    pub from_fit: Option<PathBuf>,
    /// MERL from samples only: an empty bin within this many bin steps (in each of θh, θd, φd)
    /// of a measured bin takes the nearest measured bins' mean; 0 = only measured bins.
    #[arg(long, default_value_t = 0, value_name = "BINS")]
    pub merl_radius: u32,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.from_fit.is_some() && args.format != FormatArg::Merl {
        bail!("--from-fit applies to --format merl only");
    }
    if args.merl_radius != 0 && (args.format != FormatArg::Merl || args.from_fit.is_some()) {
        bail!("--merl-radius applies to --format merl from samples only");
    }
    let store = RunStore::open(&args.run)?;
    if let Some(why) = export::incomplete(&store)? {
        eprintln!(
            "warning: {}: {why}; the export holds only what was measured",
            args.run.display()
        );
    }
    let out = &args.out;
    match args.format {
        FormatArg::Csv => {
            let side = export::write_csv(&store, out)?;
            let n = store.measured_count()?;
            println!("wrote {} ({n} rows) and {}", out.display(), side.display());
        }
        FormatArg::Json => {
            export::write_json(&store, out)?;
            println!("wrote {}", out.display());
        }
        FormatArg::Merl => match &args.from_fit {
            Some(fit) => {
                let material = gonio_brdf::Material::from_path(fit)
                    .with_context(|| format!("reading the fitted material {}", fit.display()))?;
                export::write_merl_from_material(&material, Some(&store), Some(fit), out)?;
                println!(
                    "wrote {} (MERL, every bin from the fitted {} material) and {}",
                    out.display(),
                    material.model_name(),
                    export::sidecar_path(out).display()
                );
            }
            None => {
                let fill = export::write_merl_from_samples(
                    &store,
                    out,
                    MerlBinning { radius: args.merl_radius },
                )?;
                println!(
                    "wrote {} (MERL from {} samples: {} bins measured, {} from neighbours, \
                     the rest -1) and {}",
                    out.display(),
                    fill.samples_used,
                    fill.bins_with_samples,
                    fill.bins_from_neighbours,
                    export::sidecar_path(out).display()
                );
            }
        },
    }
    Ok(())
}
