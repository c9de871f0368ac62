//! `gonio capture`: capture a plan into a run file in the foreground, with a progress bar.
//! Ctrl-C (or SIGTERM) stops motion and leaves the run resumable (`--resume`). Thin: the work is
//! `gonio::engine::capture`; this file parses arguments, shows progress and reports.

use std::path::PathBuf;

use anyhow::Context;

use gonio::config::RigConfig;
use gonio::engine::{self, CaptureJob, Event, JobControl, Summary};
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
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(p) => RigConfig::load(p)?,
        None => RigConfig::default_rig(),
    };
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
    let job = CaptureJob { plan, out: args.out.clone(), label, resume: args.resume };
    let summary = run_job(&config, &job, args.quiet)?;
    print_summary(&summary, &args.out);
    // The plan's estimate is of a fresh, whole run of its poses: compare only that.
    let whole = !args.resume && !adaptive && summary.outcome == "completed";
    if let (Some(e), true) = (estimate, whole && summary.measured_now == summary.total) {
        println!(
            "estimate:   {} in the plan ({:+.2} % against the rig time)",
            hms(e.total_s),
            100.0 * (e.total_s - summary.rig_time_s) / summary.rig_time_s.max(1e-9)
        );
    }
    match summary.outcome.as_str() {
        "completed" => Ok(()),
        other => anyhow::bail!(
            "capture {other}: {}/{} poses measured; continue with `gonio capture --resume --out {}`",
            summary.done,
            summary.total,
            args.out.display()
        ),
    }
}

/// Runs one capture job with a progress display and Ctrl-C handling. On the simulated rig the
/// runtime's clock is paused, so rig time runs as fast as the machine allows (deterministic).
pub fn run_job(config: &RigConfig, job: &CaptureJob, quiet: bool) -> anyhow::Result<Summary> {
    let simulated = config.bus.port == "sim";
    let rt = if simulated {
        tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build()?
    } else {
        tokio::runtime::Builder::new_multi_thread().enable_all().build()?
    };
    rt.block_on(async {
        let mut rig = Rig::open(config).await?;
        let control = JobControl::new();
        let (tx, rx) = tokio::sync::broadcast::channel(1024);
        let progress = tokio::spawn(show_progress(rx, quiet));
        let stopper = control.clone();
        let signals = tokio::spawn(async move {
            gonio::daemon::signals::terminate().await;
            eprintln!("\ngonio: stopping (motion stopped, the run stays resumable)…");
            stopper.abort();
        });
        let result = engine::capture(&mut rig, job, &control, &tx).await;
        signals.abort();
        drop(tx);
        let _ = progress.await;
        Ok(result?)
    })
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
            Ok(Event::Finished { .. }) => break,
            Ok(_) => {}
            Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
            Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
        }
    }
    bar.finish_and_clear();
}

/// `h:mm:ss` of seconds.
pub fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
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
    if let Some(c) = &s.calibration {
        let k = c.rig_constant;
        println!("rig const:  [{:.4e}, {:.4e}, {:.4e}] DN·sr/s", k[0], k[1], k[2]);
    }
}
