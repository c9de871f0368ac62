//! `gonio daemon`: run the daemon that owns the rig and serves the HTTP API (issue 7). Thin:
//! parses arguments, opens the rig through `daemon::runner`, and calls `daemon::serve` until
//! SIGINT/SIGTERM; prints the address and the dashboard's one-time login URL.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;

use gonio::config::RigConfig;
use gonio::daemon::runner::SimClock;
use gonio::daemon::{self, Options};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig config (TOML); the default simulated rig when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Address to listen on. Anything but loopback is warned about: the token is the only
    /// guard of the rig.
    #[arg(long, default_value = daemon::DEFAULT_LISTEN)]
    pub listen: SocketAddr,
    /// State directory (jobs.db, runs/, token) [default: $GONIO_STATE, $XDG_STATE_HOME/gonio or
    /// ~/.local/state/gonio].
    #[arg(long)]
    pub state: Option<PathBuf>,
    /// Token file [default: STATE/token]; created (mode 0600, random) if missing.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Simulated rig only: run the simulator's clock this many times real time.
    #[arg(long, default_value_t = 1.0, conflicts_with = "virtual_clock")]
    pub time_scale: f64,
    /// Simulated rig only: a virtual clock — captures run as fast as the CPU allows, with rig
    /// time exact and unaffected by load (CI, demos, studies).
    #[arg(long)]
    pub virtual_clock: bool,
    /// Connections served in full at once; past them a reserve serves only the e-stop and the
    /// status (both shrink to fit the descriptor limit).
    #[arg(long, default_value_t = daemon::DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// Connections past --max-connections that may reach `POST /v1/estop` and `GET /v1/status`.
    #[arg(long, default_value_t = daemon::DEFAULT_RESERVED_CONNECTIONS)]
    pub reserved_connections: usize,
    /// Close a connection that has not sent a complete request head this many seconds after it
    /// opened or after its last answer (the idle timeout too).
    #[arg(long, default_value_t = daemon::DEFAULT_HEADER_TIMEOUT.as_secs_f64())]
    pub header_timeout_s: f64,
    /// A request body must arrive within this many seconds of its head (else 408).
    #[arg(long, default_value_t = daemon::DEFAULT_BODY_TIMEOUT.as_secs_f64())]
    pub body_timeout_s: f64,
    /// Most jobs waiting in the queue (else 429).
    #[arg(long, default_value_t = daemon::DEFAULT_MAX_QUEUED)]
    pub max_queued: usize,
    /// Longest job label in bytes (else 422).
    #[arg(long, default_value_t = daemon::DEFAULT_MAX_LABEL_BYTES)]
    pub max_label_bytes: usize,
    /// An origin the dashboard is opened under besides the listen address, e.g.
    /// `http://lab-pc:7878` with `--listen 0.0.0.0:7878` (repeatable; the first makes the
    /// printed login URL). Browsers elsewhere are refused.
    #[arg(long, value_name = "URL")]
    pub dashboard_origin: Vec<String>,
    /// Hours a dashboard session (and an unused login link) lasts.
    #[arg(long, default_value_t = daemon::session::DEFAULT_SESSION_TTL.as_secs_f64() / 3600.0)]
    pub session_ttl_h: f64,
}

/// A positive, finite number of seconds from the command line.
fn seconds(flag: &str, s: f64) -> anyhow::Result<std::time::Duration> {
    if !(s.is_finite() && s > 0.0 && s <= 86_400.0) {
        anyhow::bail!("--{flag} must be a number of seconds in (0, 86400], got {s}");
    }
    Ok(std::time::Duration::from_secs_f64(s))
}

/// The daemon's limits from the flags.
fn limits(args: &Args) -> anyhow::Result<daemon::Limits> {
    for (flag, n) in [
        ("max-connections", args.max_connections),
        ("reserved-connections", args.reserved_connections),
        ("max-queued", args.max_queued),
        ("max-label-bytes", args.max_label_bytes),
    ] {
        if n == 0 {
            anyhow::bail!("--{flag} must be at least 1");
        }
    }
    Ok(daemon::Limits {
        connections: daemon::listener::ConnLimits {
            max_connections: args.max_connections,
            reserved: args.reserved_connections,
            header_timeout: seconds("header-timeout-s", args.header_timeout_s)?,
        },
        body_timeout: seconds("body-timeout-s", args.body_timeout_s)?,
        max_label_bytes: args.max_label_bytes,
        max_queued: args.max_queued,
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = RigConfig::load_or_default(args.config.as_deref())?;
    let lim = limits(&args)?;
    let state_dir = match args.state {
        Some(s) => s,
        None => daemon::default_state_dir()
            .context("no state directory: pass --state DIR (or set $GONIO_STATE)")?,
    };
    if !(args.time_scale.is_finite() && args.time_scale > 0.0) {
        anyhow::bail!("--time-scale must be a positive number, got {}", args.time_scale);
    }
    let clock =
        if args.virtual_clock { SimClock::Virtual } else { SimClock::Scaled(args.time_scale) };
    let mut opts = Options::new(args.listen, state_dir);
    opts.limits = lim;
    opts.token_file = args.token_file;
    let ttl_h = args.session_ttl_h;
    if !(ttl_h.is_finite() && ttl_h > 0.0 && ttl_h <= 720.0) {
        anyhow::bail!("--session-ttl-h must be a number of hours in (0, 720], got {ttl_h}");
    }
    opts.session_ttl = std::time::Duration::from_secs_f64(ttl_h * 3600.0);
    for o in &args.dashboard_origin {
        let host = o.strip_prefix("http://").unwrap_or_default().trim_end_matches('/');
        if host.is_empty() || host.contains('/') {
            anyhow::bail!("--dashboard-origin must be http://HOST:PORT, got {o:?}");
        }
    }
    opts.dashboard_origins = args.dashboard_origin;
    let token_path = opts.token_path();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async move {
        let backend = daemon::runner::EngineBackend::open(config, clock).await?;
        let ready = |r: daemon::Ready| {
            println!(
                "gonio daemon listening on http://{} (token: {})",
                r.addr,
                token_path.display()
            );
            println!("dashboard: open {} (a one-time login link)", r.login_url);
        };
        daemon::serve_with(opts, Arc::new(backend), daemon::signals::terminate(), ready).await?;
        anyhow::Ok(())
    })?;
    // Runtime tasks still blocked on the rig are not waited for: the job is recorded already.
    rt.shutdown_timeout(std::time::Duration::from_millis(100));
    Ok(())
}
