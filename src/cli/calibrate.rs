//! `gonio calibrate`: measures the white reference (the operator mounts it when asked, on the
//! terminal; the simulated rig mounts through its API) and writes a calibration file for
//! `gonio capture --calibration` and a daemon job's `calibration`. Thin: the step is
//! `gonio::engine::calibrate`, the file format `gonio::engine::CalibrationFile`.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;

use gonio::config::RigConfig;
use gonio::engine::{self, CalibrationFile, JobControl};
use gonio::rig::Rig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig config (TOML); the default (simulated) rig when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Calibration file to write (JSON); refused if it exists, unless --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing --out file.
    #[arg(long)]
    pub force: bool,
    /// Ask for the operator steps on the terminal even on the simulated rig (a rehearsal).
    #[arg(long)]
    pub ask_operator: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = RigConfig::load_or_default(args.config.as_deref())?;
    if args.out.exists() && !args.force {
        anyhow::bail!("{} already exists; pass --force to replace it", args.out.display());
    }
    let rt = super::capture::runtime(&config, args.ask_operator)?;
    let result = rt.block_on(async {
        let mut rig = Rig::open(&config).await?;
        let mut op = super::capture::operator(&rig, args.ask_operator);
        let control = JobControl::new();
        let stopper = control.clone();
        let signals = tokio::spawn(async move {
            gonio::daemon::signals::terminate().await;
            eprintln!("\ngonio: stopping (motion stopped)…");
            stopper.abort();
        });
        let (tx, _rx) = tokio::sync::broadcast::channel(64);
        let r = engine::calibrate(&mut rig, op.as_mut(), &control, &tx).await;
        signals.abort();
        anyhow::Ok(r?)
    });
    rt.shutdown_background();
    let calibration = result.context("calibration failed; nothing was written")?;
    let file = CalibrationFile::new(calibration, &config);
    write_atomically(&args.out, &file.to_json())?;
    let k = file.calibration.rig_constant;
    let e = file.calibration.rig_constant_std;
    println!("calibration: {}", args.out.display());
    println!(
        "rig const:   [{:.4e} ± {:.1e}, {:.4e} ± {:.1e}, {:.4e} ± {:.1e}] DN·sr/s",
        k[0], e[0], k[1], e[1], k[2], e[2]
    );
    println!("fingerprint: {} (camera, light, sample of the config)", file.fingerprint.hash);
    println!(
        "valid for:   {} h ([sample] calibration_max_age_h)",
        config.sample.calibration_max_age_h
    );
    Ok(())
}

/// Writes `text` beside `path` and renames it into place, so a reader never sees half a file.
fn write_atomically(path: &std::path::Path, text: &str) -> anyhow::Result<()> {
    let name = path.file_name().map_or_else(|| "calibration".into(), |n| n.to_string_lossy());
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write()
        .inspect_err(|_| {
            let _ = std::fs::remove_file(&tmp);
        })
        .with_context(|| format!("writing {}", path.display()))
}
