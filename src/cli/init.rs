//! `gonio init [PATH]`: write the commented default rig config (refusing to overwrite an
//! existing file unless `--force`) and say what was written. Thin: the text is `config`'s.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;

use gonio::config::{default_config_toml, RigConfig};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where to write the config.
    #[arg(default_value = "rig.toml")]
    pub path: PathBuf,
    /// Overwrite the file if it exists.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let text = default_config_toml();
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
    let rig = RigConfig::default_rig();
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
