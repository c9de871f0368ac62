//! The gonio daemon (DESIGN §6, issue 7): owns the rig through a `Backend`, queues capture
//! jobs (one running), serves the bearer-token HTTP/JSON API with server-sent events, keeps job
//! records in `<state>/jobs.db` so a restart lists interrupted jobs (which resume only when
//! asked), and on SIGINT/SIGTERM stops motion and exits within 2 s. What it accepts is bounded
//! (`Limits`: connections, header and body time, label and queue sizes; `listener`, `api`).
//! Serves the live dashboard at `/` (`dashboard`) with browser sessions (`session`).
//! Owns no capture internals.

pub mod api;
pub mod auth;
pub mod backend;
pub mod dashboard;
pub mod hub;
pub mod jobs;
pub mod listener;
pub mod rig_thread;
pub mod runner;
pub mod session;
pub mod signals;
pub mod sse;
pub mod state;
#[cfg(test)]
mod tests;
pub mod worker;

use std::future::Future;
use std::net::SocketAddr;
use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

pub use backend::Backend;
pub use jobs::{JobRequest, JobState, JobView};

/// Default listen address: loopback only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:7878";
/// Largest request body accepted (a plan of many thousands of poses fits).
pub const DEFAULT_BODY_LIMIT: usize = 8 * 1024 * 1024;
/// Connections served in full at once (more are served only the e-stop and the status).
pub const DEFAULT_MAX_CONNECTIONS: usize = 128;
/// Connections past the cap that reach `POST /v1/estop` and `GET /v1/status`.
pub const DEFAULT_RESERVED_CONNECTIONS: usize = 16;
/// A connection silent this long before a complete request head (or after its last answer) is
/// closed.
pub const DEFAULT_HEADER_TIMEOUT: Duration = Duration::from_secs(10);
/// A request body must have arrived this long after its head.
pub const DEFAULT_BODY_TIMEOUT: Duration = Duration::from_secs(30);
/// Longest job label, bytes (it is stored in every run and job record).
pub const DEFAULT_MAX_LABEL_BYTES: usize = 256;
/// Most jobs waiting in the queue (the running one not counted).
pub const DEFAULT_MAX_QUEUED: usize = 100;
/// Token file name inside the state directory.
pub const TOKEN_FILE: &str = "token";

/// From a signal to returning: under the 2 s the issue allows, with room for process exit.
const EXIT_BUDGET: Duration = Duration::from_millis(1800);
/// The last part of the budget kept for stopping motion (and reading it back) and closing.
const MOTION_STOP_SHARE: Duration = Duration::from_millis(700);
/// The last part of the budget kept for closing connections.
const CLOSE_SHARE: Duration = Duration::from_millis(150);

/// How the daemon is started.
#[derive(Clone, Debug)]
pub struct Options {
    pub listen: SocketAddr,
    /// Holds `jobs.db`, `runs/` and (by default) the token file.
    pub state_dir: PathBuf,
    /// The token file; default `<state_dir>/token`.
    pub token_file: Option<PathBuf>,
    pub body_limit: usize,
    pub limits: Limits,
    /// How long a dashboard session (and an unused login link) lasts.
    pub session_ttl: Duration,
    /// Origins the dashboard is reached under besides the bound address (`http://host:port`,
    /// e.g. the lab PC's name when listening beyond loopback); the first makes the login URL.
    pub dashboard_origins: Vec<String>,
}

/// What the daemon accepts from clients, so that none can starve it (issue 14).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Connections, and how long a silent one is kept (shrunk to the descriptor limit).
    pub connections: listener::ConnLimits,
    /// A request body must arrive within this of its head (else 408).
    pub body_timeout: Duration,
    /// Longest `label` of a job, bytes (else 422).
    pub max_label_bytes: usize,
    /// Most queued jobs (else 429).
    pub max_queued: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            connections: listener::ConnLimits {
                max_connections: DEFAULT_MAX_CONNECTIONS,
                reserved: DEFAULT_RESERVED_CONNECTIONS,
                header_timeout: DEFAULT_HEADER_TIMEOUT,
            },
            body_timeout: DEFAULT_BODY_TIMEOUT,
            max_label_bytes: DEFAULT_MAX_LABEL_BYTES,
            max_queued: DEFAULT_MAX_QUEUED,
        }
    }
}

impl Options {
    pub fn new(listen: SocketAddr, state_dir: PathBuf) -> Self {
        Self {
            listen,
            state_dir,
            token_file: None,
            body_limit: DEFAULT_BODY_LIMIT,
            limits: Limits::default(),
            session_ttl: session::DEFAULT_SESSION_TTL,
            dashboard_origins: Vec::new(),
        }
    }

    /// The token file in use.
    pub fn token_path(&self) -> PathBuf {
        self.token_file.clone().unwrap_or_else(|| self.state_dir.join(TOKEN_FILE))
    }
}

/// Why the daemon could not start or serve.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("state directory {path}: {source}")]
    StateDir { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Token(#[from] auth::TokenError),
    #[error(transparent)]
    Jobs(#[from] state::JobError),
    #[error("cannot listen on {addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("serving HTTP: {0}")]
    Serve(std::io::Error),
}

/// The default state directory: `$GONIO_STATE`, else `$XDG_STATE_HOME/gonio`, else
/// `~/.local/state/gonio`.
pub fn default_state_dir() -> Option<PathBuf> {
    let nonempty = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    nonempty("GONIO_STATE")
        .or_else(|| nonempty("XDG_STATE_HOME").map(|p| p.join("gonio")))
        .or_else(|| nonempty("HOME").map(|p| p.join(".local/state/gonio")))
}

fn create_private_dir(path: &Path) -> Result<(), DaemonError> {
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(path)
        .map_err(|source| DaemonError::StateDir { path: path.to_owned(), source })
}

/// Where the daemon records how it left the rig when it stopped (`<state>/last-stop.json`):
/// the reason and each axis's goal and present position read back from the devices.
pub const LAST_STOP_FILE: &str = "last-stop.json";

fn record_stop(state_dir: &Path, reason: &str, stopped: serde_json::Value) {
    if let Some(e) = stopped.get("error") {
        tracing::error!("{e}");
    }
    let doc = serde_json::json!({"reason": reason, "unix_s": jobs::unix_now(), "motion": stopped});
    let path = state_dir.join(LAST_STOP_FILE);
    let tmp = state_dir.join(format!("{LAST_STOP_FILE}.tmp"));
    let written =
        std::fs::write(&tmp, format!("{doc:#}\n")).and_then(|()| std::fs::rename(&tmp, &path));
    if let Err(e) = written {
        tracing::error!("writing {}: {e}", path.display());
    }
}

/// What a started daemon tells its caller.
#[derive(Clone, Debug)]
pub struct Ready {
    /// The bound address.
    pub addr: SocketAddr,
    /// The dashboard's one-time login URL (`http://ADDR/login#SECRET`): opening it gives a
    /// browser a session; it is spent on first use.
    pub login_url: String,
}

/// Runs the daemon until `shutdown` resolves (with the reason, e.g. "SIGTERM"): binds, calls
/// `on_ready` with the bound address, serves, then stops motion, records the running job as
/// interrupted and returns within about 2 s of the signal.
pub async fn serve(
    opts: Options,
    backend: Arc<dyn Backend>,
    shutdown: impl Future<Output = String> + Send,
    on_ready: impl FnOnce(SocketAddr),
) -> Result<(), DaemonError> {
    serve_with(opts, backend, shutdown, |r: Ready| on_ready(r.addr)).await
}

/// [`serve`], telling `on_ready` the dashboard's one-time login URL too.
pub async fn serve_with(
    opts: Options,
    backend: Arc<dyn Backend>,
    shutdown: impl Future<Output = String> + Send,
    on_ready: impl FnOnce(Ready),
) -> Result<(), DaemonError> {
    create_private_dir(&opts.state_dir)?;
    create_private_dir(&opts.state_dir.join("runs"))?;
    let token = auth::Token::load_or_create(&opts.token_path())?;
    let listener = tokio::net::TcpListener::bind(opts.listen)
        .await
        .map_err(|source| DaemonError::Bind { addr: opts.listen, source })?;
    let addr =
        listener.local_addr().map_err(|source| DaemonError::Bind { addr: opts.listen, source })?;
    if !opts.listen.ip().is_loopback() {
        tracing::warn!(
            "listening on {} — not loopback: anyone who can reach it and has the token can move the rig",
            addr
        );
    }
    let info = serde_json::json!({
        "version": env!("CARGO_PKG_VERSION"),
        "listen": addr.to_string(),
        "state_dir": opts.state_dir.display().to_string(),
    });
    let app = state::App::open(&opts.state_dir, backend, info)?;
    let access = session::Access {
        token,
        sessions: Arc::new(session::Sessions::new(opts.session_ttl)),
        origins: session::Origins::of(addr, &opts.dashboard_origins),
    };
    let login_url = access.origins.login_url(&access.sessions.mint_link()?);
    let dash = dashboard::Dash {
        app: app.clone(),
        snapshots: dashboard::Snapshots::start(app.clone()),
        access: access.clone(),
    };
    let router = api::router(dash, opts.body_limit, opts.limits);
    let reserved = api::reserved_router(app.clone(), access, opts.limits);
    let conns = opts.limits.connections.fit(listener::nofile_limit());
    if conns != opts.limits.connections {
        tracing::warn!(
            "the descriptor limit allows {} connections (+{} for the e-stop and status only)",
            conns.max_connections,
            conns.reserved
        );
    }
    let server = listener::serve(listener, router, reserved, conns, app.shutdown_signal());
    let mut server = tokio::spawn(server);
    let mut worker = tokio::spawn(worker::run(app.clone()));
    on_ready(Ready { addr, login_url });

    let reason = tokio::select! {
        r = shutdown => r,
        r = &mut server => {
            // The server ended on its own: an I/O error. Stop the rig the same way.
            app.begin_shutdown("the HTTP server stopped");
            let _ = tokio::time::timeout(EXIT_BUDGET, &mut worker).await;
            return match r {
                Ok(Ok(())) => Ok(()),
                Ok(Err(e)) => Err(DaemonError::Serve(e)),
                Err(e) => Err(DaemonError::Serve(std::io::Error::other(e))),
            };
        }
    };
    tracing::warn!("{reason}: stopping motion and shutting down");
    let deadline = tokio::time::Instant::now() + EXIT_BUDGET;
    app.begin_shutdown(&format!("daemon stopped by {reason}"));
    if tokio::time::timeout_at(deadline - MOTION_STOP_SHARE, &mut worker).await.is_err() {
        tracing::error!("the running capture did not stop in time; recorded as interrupted");
        app.interrupt_running_now(&format!(
            "daemon stopped by {reason} (capture did not stop in time)"
        ));
        worker.abort();
    } else {
        tracing::info!("capture stopped; stopping motion");
        let stop_by = deadline - CLOSE_SHARE;
        // Leave the rig thread a margin to answer before the deadline.
        let settle = stop_by
            .saturating_duration_since(tokio::time::Instant::now())
            .saturating_sub(CLOSE_SHARE);
        let stopped = match tokio::time::timeout_at(stop_by, app.backend.stop_motion(settle)).await
        {
            Ok(Ok(axes)) => axes,
            Ok(Err(e)) => serde_json::json!({"error": format!("stopping motion: {e}")}),
            Err(_) => serde_json::json!({"error": "stopping motion timed out"}),
        };
        record_stop(&opts.state_dir, &reason, stopped);
    }
    tracing::info!("closing connections");
    if tokio::time::timeout_at(deadline, &mut server).await.is_err() {
        server.abort();
    }
    tracing::info!("stopped");
    Ok(())
}
