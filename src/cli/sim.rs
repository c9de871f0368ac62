//! `gonio sim`: serves the simulated rig on a pseudo-terminal (and its camera on a Unix socket)
//! until SIGINT/SIGTERM. Thin: argument handling and printing; the rig is gonio-sim's, the
//! config → spec mapping `sim_spec`'s.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};
use gonio_sim::{FaultSpec, RigSpec, SimRig};

/// Serve the simulated rig on a pseudo-terminal, for the ROBOTIS SDK or any serial tool.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig config (TOML) to simulate; default: the built-in default rig.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Material to mount: a preset name or a material file (overrides `[sim] material`).
    #[arg(long, value_name = "PRESET|FILE")]
    pub material: Option<String>,
    /// Fault injection, e.g. `flip=0.02,drop=0.02,echo,overload=camera-turntable@50`
    /// (overrides `[sim] faults`; grammar in sim/README.md).
    #[arg(long, value_name = "SPEC")]
    pub faults: Option<String>,
    /// Rig seconds per real second (motion, exposures, bus timing).
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    pub time_scale: f64,
    /// Also make a symlink to the pty's slave path here (replaced if it exists).
    #[arg(long, value_name = "PATH")]
    pub link: Option<PathBuf>,
    /// Unix socket for the camera (default: gonio-sim-PID.sock in the temp directory).
    #[arg(long, value_name = "PATH")]
    pub camera_socket: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.time_scale.is_finite() && args.time_scale > 0.0) {
        bail!("--time-scale: {} is not a positive number", args.time_scale);
    }
    let (mut spec, what) = match &args.config {
        Some(path) => {
            let config = gonio::config::RigConfig::load(path)?;
            let spec = gonio::sim_spec::sim_spec(&config)
                .with_context(|| format!("rig config {}", path.display()))?;
            (spec, format!("the rig of {}", path.display()))
        }
        None => (RigSpec::default_rig(), "the default rig".to_string()),
    };
    let mut material = format!("{} (default)", gonio_sim::spec::DEFAULT_MATERIAL);
    if let Some(m) = &args.material {
        spec.material = gonio_brdf::Material::resolve(m).context("--material")?;
        material = m.clone();
    } else if let Some(path) = &args.config {
        material = format!("[sim] material of {}", path.display());
    }
    if let Some(f) = &args.faults {
        spec.faults = f.parse::<FaultSpec>().context("--faults")?;
    }
    let socket = args.camera_socket.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("gonio-sim-{}.sock", std::process::id()))
    });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async move {
        let faults = spec.faults.to_string();
        let sim = SimRig::start_scaled(spec, args.time_scale)?;
        let pty = sim.serve_pty(args.link.as_deref())?;
        let camera = gonio_sim::serve::serve_camera(&sim, &socket)?;
        let mut out = std::io::stdout().lock();
        writeln!(
            out,
            "gonio sim: serving {what}; material {material}; faults {faults}; time scale {}",
            args.time_scale
        )?;
        writeln!(out, "pty: {}", pty.path.display())?;
        if let Some(l) = &pty.link {
            writeln!(out, "link: {} -> {}", l.display(), pty.path.display())?;
        }
        writeln!(out, "camera: {}", socket.display())?;
        writeln!(out, "(Ctrl-C or SIGTERM to stop)")?;
        out.flush()?;
        drop(out);
        wait_for_signal().await?;
        sim.shutdown();
        let _ = camera.await;
        drop(pty);
        let _ = std::fs::remove_file(&socket);
        println!("gonio sim: stopped after {:.1} s of rig time", sim.rig_time_s());
        Ok(())
    })
}

async fn wait_for_signal() -> anyhow::Result<()> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
    Ok(())
}
