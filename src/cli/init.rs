//! `gonio init [PATH] [--axes 3|4]`: write the commented default rig config — three axes, or
//! four with a sample rotation stage — refusing to overwrite an existing file unless `--force`,
//! and say what was written. Thin: the text is `config`'s.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;

use gonio::config::{default_config_toml_axes, RigConfig, DEFAULT_AXES};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where to write the config.
    #[arg(default_value = "rig.toml")]
    pub path: PathBuf,
    /// Overwrite the file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Servo axes of the rig: 3 (light arm, camera arm, camera turntable) or 4 (and a sample
    /// rotation stage on ID 4, for anisotropic samples).
    #[arg(long, default_value_t = 3, value_parser = parse_axes)]
    pub axes: u8,
}

fn parse_axes(s: &str) -> Result<u8, String> {
    s.parse::<u8>().ok().filter(|a| DEFAULT_AXES.contains(a)).ok_or_else(|| {
        format!("`{s}` axes: the default rigs have 3 (light arm, camera arm, camera turntable) or 4 (and a sample rotation stage)")
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let text = default_config_toml_axes(args.axes)
        .with_context(|| format!("no default rig with {} axes", args.axes))?;
    let mut file = if args.force {
        std::fs::File::create(&args.path)
    } else {
        std::fs::OpenOptions::new().write(true).create_new(true).open(&args.path)
    }
    .map_err(|e| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            anyhow::anyhow!("{} already exists; pass --force to overwrite it", args.path.display())
        } else {
            anyhow::Error::new(e).context(format!("cannot create {}", args.path.display()))
        }
    })?;
    file.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {}", args.path.display()))?;
    let rig =
        if args.axes == 4 { RigConfig::default_rig_four_axes() } else { RigConfig::default_rig() };
    println!(
        "wrote the default rig config to {} ({} lines):",
        args.path.display(),
        text.lines().count()
    );
    println!("  bus: {} at {} baud", rig.bus.port, rig.bus.baud);
    for a in &rig.axes {
        println!(
            "  axis `{}`: ID {}, {} {}°…{}°, {:?} mode, {:.2} ticks/°",
            a.name, a.id, a.coordinate, a.soft_min_deg, a.soft_max_deg, a.mode, a.ticks_per_deg
        );
    }
    println!(
        "  light: ID {}; camera: {:?}; sim material: {}",
        rig.light.id, rig.camera.backend, rig.sim.material
    );
    println!(
        "edit it, then: gonio plan --config {} --strategy grid --out plan.json",
        args.path.display()
    );
    Ok(())
}
