//! `gonio capture`: capture a plan into a run file in the foreground, with a progress bar.
//! Ctrl-C (or SIGTERM) stops motion and leaves the run resumable (`--resume`); operator steps
//! are asked on the terminal (the simulated rig mounts through its API). Thin: the work is
//! `gonio::engine::capture_with`; this file parses arguments, shows progress and reports.

pub use gonio::timefmt::hms;
use std::path::PathBuf;

use anyhow::Context;

use gonio::config::RigConfig;
use gonio::engine::{
    self, CaptureJob, Event, JobControl, Outcome, Setup, StoredCalibration, Summary,
};
use gonio::operator::{Operator, Terminal};
use gonio::plan::{Plan, Planner};
use gonio::rig::Rig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig config (TOML); the default (simulated) rig when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Plan file (from `gonio plan`, or a JSON list of poses).
    #[arg(long)]
    pub plan: PathBuf,
    /// Run file to write (SQLite).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run file at --out from its first unmeasured pose.
    #[arg(long)]
    pub resume: bool,
    /// Material label stored with the run [the simulator's material, or "sample"].
    #[arg(long)]
    pub label: Option<String>,
    /// No progress bar (for logs and scripts); a line per 10 % instead.
    #[arg(long)]
    pub quiet: bool,
    /// A stored calibration (`gonio calibrate --out FILE`) to use instead of measuring the
    /// white reference; refused when the config's fingerprint differs or it is too old.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Ask for the operator steps on the terminal even on the simulated rig (a rehearsal of
    /// the hardware procedure); the simulator then mounts nothing itself.
    #[arg(long)]
    pub ask_operator: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = RigConfig::load_or_default(args.config.as_deref())?;
    let plan = if args.resume && !args.plan.exists() {
        Plan::from_poses(Vec::new()) // the run file's own plan is used on resume
    } else {
        Plan::load(&args.plan).with_context(|| format!("reading plan {}", args.plan.display()))?
    };
    if !args.resume {
        Planner::new(&config)
            .check(&plan)
            .context("the plan cannot run on this rig; nothing moved")?;
    }
    let label = args.label.clone().unwrap_or_else(|| {
        if config.bus.port == "sim" {
            config.sim.material.clone()
        } else {
            "sample".into()
        }
    });
    let estimate = plan.estimate.clone();
    let adaptive = matches!(plan.strategy, gonio::plan::StrategySpec::Adaptive(_));
    let calibration = match &args.calibration {
        Some(p) => Some(StoredCalibration::load(p)?),
        None => None,
    };
    let job = CaptureJob {
        plan,
        out: args.out.clone(),
        label,
        resume: args.resume,
        durability: gonio::store::Durability::PowerLoss,
    };
    let how = How { calibration: calibration.as_ref(), ask_operator: args.ask_operator };
    let summary = run_job(&config, &job, &how, args.quiet)?;
    print_summary(&summary, &args.out);
    // The plan's estimate is of a fresh, whole run of its poses: compare only that.
    let whole = !args.resume && !adaptive && summary.outcome == Outcome::Completed;
    if let (Some(e), true) = (estimate, whole && summary.measured_now == summary.total) {
        println!(
            "estimate:   {} in the plan ({:+.2} % against the rig time)",
            hms(e.total_s),
            100.0 * (e.total_s - summary.rig_time_s) / summary.rig_time_s.max(1e-9)
        );
    }
    match summary.outcome {
        Outcome::Completed => Ok(()),
        other => anyhow::bail!(
            "capture {other}: {}/{} poses measured; continue with `gonio capture --resume --out {}`",
            summary.done,
            summary.total,
            args.out.display()
        ),
    }
}

/// Where a capture's calibration comes from and who does its operator steps.
#[derive(Default)]
pub struct How<'a> {
    pub calibration: Option<&'a StoredCalibration>,
    /// Ask at the terminal even on the simulated rig.
    pub ask_operator: bool,
}

/// The runtime a capture on `config` runs on: on the simulated rig a paused clock, so rig time
/// runs as fast as the machine allows (deterministic) — unless a person is asked, whose Enter
/// comes in real time.
pub fn runtime(config: &RigConfig, ask_operator: bool) -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(if config.bus.port == "sim" && !ask_operator {
        tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build()?
    } else {
        tokio::runtime::Builder::new_multi_thread().enable_all().build()?
    })
}

/// The operator of a capture or calibration: the terminal, or the simulator's API.
pub fn operator(rig: &Rig, ask_operator: bool) -> Box<dyn Operator> {
    if rig.sim().is_some() && !ask_operator {
        engine::default_operator(rig)
    } else {
        Box::new(Terminal)
    }
}

/// Runs one capture job with a progress display and Ctrl-C handling (which aborts, also while
/// the operator is asked).
pub fn run_job(
    config: &RigConfig,
    job: &CaptureJob,
    how: &How<'_>,
    quiet: bool,
) -> anyhow::Result<Summary> {
    let rt = runtime(config, how.ask_operator)?;
    let result = rt.block_on(async {
        let mut rig = Rig::open(config).await?;
        let mut op = operator(&rig, how.ask_operator);
        let control = JobControl::new();
        let (tx, rx) = tokio::sync::broadcast::channel(1024);
        let progress = tokio::spawn(show_progress(rx, quiet));
        let stopper = control.clone();
        let signals = tokio::spawn(async move {
            gonio::daemon::signals::terminate().await;
            eprintln!("\ngonio: stopping (motion stopped, the run stays resumable)…");
            stopper.abort();
        });
        let setup = Setup { operator: op.as_mut(), calibration: how.calibration };
        let result = engine::capture_with(&mut rig, job, setup, &control, &tx).await;
        signals.abort();
        drop(tx);
        let _ = progress.await;
        Ok(result?)
    });
    // A terminal read still waiting for Enter (after Ctrl-C) must not hold the exit.
    rt.shutdown_background();
    result
}

/// Draws the progress bar from the engine's events until the job finishes.
async fn show_progress(mut rx: tokio::sync::broadcast::Receiver<Event>, quiet: bool) {
    use indicatif::{ProgressBar, ProgressStyle};
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(0) };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} poses  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut last_decile = 0;
    loop {
        match rx.recv().await {
            Ok(Event::Started { done, total, .. }) => {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            }
            Ok(Event::Progress { done, total, rig_time_s, eta_rig_s, .. }) => {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
                bar.set_message(format!("rig {}  ETA {}", hms(rig_time_s), hms(eta_rig_s)));
                let decile = done * 10 / total.max(1);
                if quiet && decile > last_decile {
                    last_decile = decile;
                    eprintln!("gonio: {done}/{total} poses, rig time {}", hms(rig_time_s));
                }
            }
            Ok(Event::Warning { message }) => bar.println(format!("warning: {message}")),
            Ok(Event::Calibrated { source, .. }) => {
                if let Some(name) = source.get("name").and_then(serde_json::Value::as_str) {
                    bar.println(format!("calibration: stored, from {name}"));
                }
            }
            Ok(Event::Finished { .. }) => break,
            Ok(_) => {}
            Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
            Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
        }
    }
    bar.finish_and_clear();
}

fn print_summary(s: &Summary, out: &std::path::Path) {
    println!("run:        {}", out.display());
    println!("outcome:    {}", s.outcome);
    println!("poses:      {}/{} ({} measured now)", s.done, s.total, s.measured_now);
    println!("rig time:   {} ({:.1} s)", hms(s.rig_time_s), s.rig_time_s);
    println!(
        "wall time:  {:.2} s ({:.0}× real time)",
        s.wall_time_s,
        s.rig_time_s / s.wall_time_s.max(1e-9)
    );
    println!(
        "rig use:    moving {:.1} s, measuring {:.1} s (shutter open {:.1} s, {} frames)",
        s.motion_s, s.measure_s, s.exposure_s, s.frames
    );
    println!("bus:        {} retries, {} timeouts", s.retries, s.timeouts);
    println!("{}", s.drift_line());
    if let Some(c) = &s.calibration {
        let k = c.rig_constant;
        let from = s.calibration_source.get("name").and_then(serde_json::Value::as_str);
        let from = from.map(|n| format!(" (stored: {n})")).unwrap_or_default();
        println!("rig const:  [{:.4e}, {:.4e}, {:.4e}] DN·sr/s{from}", k[0], k[1], k[2]);
    }
}
