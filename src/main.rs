//! The `gonio` binary: parses the command line and dispatches to `cli`, one module per verb
//! (the CLI lives here, above the library; the library knows nothing of it).

use clap::{Parser, Subcommand};
mod cli;

/// Controller for gonioreflectometers: drives light and camera arms on a Dynamixel
/// Protocol 2.0 bus (or the built-in simulated rig) and measures BRDF tables.
#[derive(Parser)]
#[command(name = "gonio", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write the default rig config (commented TOML).
    Init(cli::init::Args),
    /// Broadcast-ping a bus and list every device.
    Scan(cli::scan::Args),
    /// Evaluate a material's BRDF at directions from a CSV.
    Eval(cli::eval::Args),
    /// Serve the simulated rig on a pseudo-terminal.
    Sim(cli::sim::Args),
    /// Make a sampling plan, or show one.
    Plan(cli::plan::Args),
    /// Capture a plan into a run file, in the foreground.
    Capture(cli::capture::Args),
    /// Measure the white reference into a calibration file (for capture --calibration).
    Calibrate(cli::calibrate::Args),
    /// Run the daemon that owns the rig and serves the HTTP API.
    Daemon(cli::daemon::Args),
    /// Queue a capture job on the daemon (a plan file or a strategy).
    Submit(cli::remote::SubmitArgs),
    /// List the daemon's jobs.
    Jobs(cli::remote::JobsArgs),
    /// Follow a daemon job with a progress bar until it ends.
    Watch(cli::remote::JobArgs),
    /// Pause a running daemon job after its current pose.
    Pause(cli::remote::JobArgs),
    /// Resume a paused job, or continue an interrupted one from its run.
    Resume(cli::remote::JobArgs),
    /// Abort a daemon job (motion stopped; the run stays resumable).
    Abort(cli::remote::JobArgs),
    /// Tell a daemon job waiting for the operator that the step is done.
    Continue(cli::remote::JobArgs),
    /// Stop all motion on the daemon's rig now.
    Estop(cli::remote::EstopArgs),
    /// Run the whole pipeline on the built-in simulated rig.
    Demo(cli::demo::Args),
    /// Export a run as CSV, MERL or JSON.
    Export(cli::export::Args),
    /// Fit a material to a run.
    Fit(cli::fit::Args),
    /// Draw PNG charts of a run.
    Chart(cli::chart::Args),
    /// Chart rig time against accuracy for sampling strategies.
    Tradeoff(cli::tradeoff::Args),
    /// Check that the reported standard errors cover the truth (simulated rig).
    Coverage(cli::coverage::Args),
}

impl Command {
    /// Verbs that only read files or a daemon and print: a closed stdout (`gonio plan … | head`)
    /// may end them as it ends any Unix filter. Verbs that drive a rig or serve (capture, demo,
    /// daemon, sim, and the daemon's job verbs) keep SIGPIPE ignored: a vanished reader must not
    /// kill a process mid-move or mid-commit; they see the write error instead.
    fn moves_nothing_and_owns_no_socket(&self) -> bool {
        matches!(
            self,
            Command::Init(_)
                | Command::Scan(_)
                | Command::Eval(_)
                | Command::Plan(_)
                | Command::Jobs(_)
                | Command::Export(_)
                | Command::Fit(_)
                | Command::Chart(_)
        )
    }
}

/// Restores the default action of SIGPIPE (Rust ignores it, so `println!` to a closed pipe
/// panics): the process ends quietly, like `cat`, when its reader goes away.
fn quiet_broken_pipe() {
    #[cfg(unix)]
    // SAFETY: signal(2) with SIG_DFL installs no handler; called before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Logs go to stderr, at `warn` unless `GONIO_LOG` says otherwise (`info`, `gonio=debug,warn`:
/// tracing's target list; no regular expressions, so the build needs no regex engine).
fn init_logging() {
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::prelude::*;
    let default = || Targets::new().with_default(LevelFilter::WARN);
    let filter = match std::env::var("GONIO_LOG") {
        Err(_) => default(),
        Ok(spec) => spec.parse::<Targets>().unwrap_or_else(|e| {
            eprintln!("gonio: GONIO_LOG={spec:?} is not a log filter ({e}); logging warnings");
            default()
        }),
    };
    let stderr = tracing_subscriber::fmt::layer().with_writer(std::io::stderr);
    tracing_subscriber::registry().with(stderr).with(filter).init();
}

fn main() -> std::process::ExitCode {
    init_logging();
    let cli = Cli::parse();
    if cli.command.moves_nothing_and_owns_no_socket() {
        quiet_broken_pipe();
    }
    let result = match cli.command {
        Command::Init(a) => cli::init::run(a),
        Command::Scan(a) => cli::scan::run(a),
        Command::Eval(a) => cli::eval::run(a),
        Command::Sim(a) => cli::sim::run(a),
        Command::Plan(a) => cli::plan::run(a),
        Command::Capture(a) => cli::capture::run(a),
        Command::Calibrate(a) => cli::calibrate::run(a),
        Command::Daemon(a) => cli::daemon::run(a),
        Command::Submit(a) => cli::remote::submit(a),
        Command::Jobs(a) => cli::remote::jobs(a),
        Command::Watch(a) => cli::remote::watch(a),
        Command::Pause(a) => cli::remote::pause(a),
        Command::Resume(a) => cli::remote::resume(a),
        Command::Abort(a) => cli::remote::abort(a),
        Command::Continue(a) => cli::remote::continue_job(a),
        Command::Estop(a) => cli::remote::estop(a),
        Command::Demo(a) => cli::demo::run(a),
        Command::Export(a) => cli::export::run(a),
        Command::Fit(a) => cli::fit::run(a),
        Command::Chart(a) => cli::chart::run(a),
        Command::Tradeoff(a) => cli::tradeoff::run(a),
        Command::Coverage(a) => cli::coverage::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gonio: error: {}", error_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each cause only when its text is not already part of
/// what was said: many errors display their source inside their own message (`{source}`) and
/// expose it as `source()` too, so `{:#}` said a bus error 3–4 times.
fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
    }
    line
}
