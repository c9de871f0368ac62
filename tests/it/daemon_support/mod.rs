//! Shared by tests/daemon_*.rs: start the real `gonio daemon` binary on a free loopback port
//! with a temporary state directory, talk to it as an external client (raw HTTP and
//! `gonio::client`), and stop it with SIGTERM or SIGKILL. Every wait is bounded.
#![allow(dead_code)] // each test file uses a different part

pub mod browser;
pub mod webdriver;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use gonio::client::Client;
use gonio::daemon::{JobRequest, JobView};
use serde_json::{json, Value};

/// A running daemon process.
pub struct Daemon {
    pub child: Child,
    pub url: String,
    pub state: PathBuf,
    pub log: PathBuf,
    /// Later URLs the daemon printed (the dashboard's login link).
    printed: std::sync::mpsc::Receiver<String>,
}

impl Daemon {
    /// Starts `gonio daemon --state STATE --listen 127.0.0.1:0 EXTRA…` and waits (≤ 60 s) for
    /// the line that names the bound address.
    pub fn start(state: &Path, extra: &[&str]) -> Daemon {
        Self::start_cmd(state, extra, |_| {})
    }

    /// As [`Daemon::start`], `prepare` adjusting the command first (e.g. a resource limit).
    pub fn start_cmd(state: &Path, extra: &[&str], prepare: impl FnOnce(&mut Command)) -> Daemon {
        let log = state.with_extension("log");
        let err = std::fs::OpenOptions::new().create(true).append(true).open(&log).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_gonio"));
        prepare(&mut cmd);
        let mut child = cmd
            .args(["daemon", "--listen", "127.0.0.1:0", "--state"])
            .arg(state)
            .args(extra)
            .env("GONIO_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(err)
            .spawn()
            .expect("spawn gonio daemon");
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(i) = line.find("http://") {
                    let url: String =
                        line[i..].split_whitespace().next().unwrap_or_default().into();
                    let _ = tx.send(url);
                }
            }
        });
        let url = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(u) => u,
            Err(_) => {
                let _ = child.kill();
                panic!(
                    "daemon did not start; log:\n{}",
                    std::fs::read_to_string(&log).unwrap_or_default()
                )
            }
        };
        Daemon { child, url, state: state.to_owned(), log, printed: rx }
    }

    /// The one-time dashboard login URL the daemon printed at start (≤ 10 s after the address).
    pub fn printed_login_url(&self) -> String {
        let url = self.printed.recv_timeout(Duration::from_secs(10)).expect("a printed login URL");
        assert!(url.starts_with(&format!("{}/login#", self.url)), "{url}");
        url
    }

    pub fn token(&self) -> String {
        std::fs::read_to_string(self.state.join("token")).unwrap().trim().to_owned()
    }

    pub fn client(&self) -> Client {
        Client::new(&self.url, &self.token())
    }

    /// SIGKILL: the daemon gets no chance to clean up.
    pub fn kill(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// SIGTERM, then waits (≤ 20 s, a hang guard, not a timing assertion) for the exit.
    /// Returns the status and the wall time to exit (reported by tests, never asserted).
    pub fn terminate(mut self) -> (ExitStatus, Duration) {
        let t0 = Instant::now();
        // SAFETY: kill(2) on our own child's pid; no memory is touched.
        let rc = unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        assert_eq!(rc, 0, "kill(SIGTERM)");
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return (status, t0.elapsed());
            }
            if t0.elapsed() > Duration::from_secs(20) {
                let _ = self.child.kill();
                panic!("daemon did not exit after SIGTERM; log:\n{}", self.log_text());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A raw HTTP exchange: (status, JSON body). Every daemon answer must be JSON.
pub fn raw(
    url: &str,
    method: &str,
    path: &str,
    token: Option<&str>,
    body: Option<(&str, &[u8])>,
) -> (u16, Value) {
    let agent: ureq::Agent =
        ureq::Agent::config_builder().http_status_as_error(false).build().new_agent();
    let mut req = ureq::http::Request::builder().method(method).uri(format!("{url}{path}"));
    if let Some(t) = token {
        req = req.header("Authorization", format!("Bearer {t}"));
    }
    let (ct, bytes) = body.unwrap_or(("application/json", b""));
    req = req.header("Content-Type", ct);
    let mut resp = agent.run(req.body(bytes.to_vec()).unwrap()).unwrap();
    let status = resp.status().as_u16();
    let text = resp.body_mut().read_to_string().unwrap();
    let v = serde_json::from_str(&text)
        .unwrap_or_else(|_| panic!("{method} {path} → {status}: body is not JSON: {text:?}"));
    (status, v)
}

/// An in-plane grid strategy spec: θi, θo steps `step_deg`, φd ∈ {0°, 180°}.
pub fn in_plane_grid(step_deg: f64, theta_max_deg: f64) -> Value {
    json!({
        "kind": "grid",
        "theta_i_step_deg": step_deg,
        "theta_o_step_deg": step_deg,
        "phi_d_step_deg": 180.0,
        "in_plane": true,
        "theta_max_deg": theta_max_deg,
    })
}

pub fn submit_strategy(c: &Client, name: &str, spec: Value) -> JobView {
    c.submit(&JobRequest {
        name: name.into(),
        label: Some("red-plastic".into()),
        plan: None,
        strategy: Some(spec),
        calibration: None,
    })
    .unwrap()
}

/// Everything one event stream delivered, until the daemon closed it.
#[derive(Debug, Default)]
pub struct Followed {
    pub kinds: Vec<String>,
    pub ids: Vec<u64>,
    pub samples: Vec<Value>,
    pub started: Vec<Value>,
    pub finished: Vec<Value>,
    pub last_state: Option<JobView>,
    pub lagged: u64,
}

/// Follows a job's events to the end (bounded to `max_events`); `stop_when` may end it early.
pub fn follow_until(
    c: &Client,
    id: &str,
    max_events: usize,
    mut stop_when: impl FnMut(&Followed) -> bool,
) -> Followed {
    let mut f = Followed::default();
    for ev in c.events(id).unwrap().take(max_events) {
        let ev = ev.unwrap();
        if let Some(i) = ev.id {
            f.ids.push(i);
        }
        match ev.event.as_str() {
            "state" => f.last_state = Some(serde_json::from_value(ev.data["job"].clone()).unwrap()),
            "sample" => f.samples.push(ev.data.clone()),
            "started" => f.started.push(ev.data.clone()),
            "finished" => f.finished.push(ev.data.clone()),
            "lagged" => f.lagged += ev.data["skipped"].as_u64().unwrap_or(0),
            _ => {}
        }
        f.kinds.push(ev.event);
        if stop_when(&f) {
            break;
        }
    }
    f
}

pub fn follow(c: &Client, id: &str) -> Followed {
    follow_until(c, id, 1_000_000, |_| false)
}

/// Polls the job until `pred` holds (≤ 60 s).
pub fn wait_job(c: &Client, id: &str, what: &str, pred: impl Fn(&JobView) -> bool) -> JobView {
    wait_job_within(c, id, what, Duration::from_secs(60), pred)
}

/// [`wait_job`] with a longer patience (real-time rigs: the hardware path).
pub fn wait_job_within(
    c: &Client,
    id: &str,
    what: &str,
    limit: Duration,
    pred: impl Fn(&JobView) -> bool,
) -> JobView {
    let t0 = Instant::now();
    loop {
        let j = c.job(id).unwrap();
        if pred(&j) {
            return j;
        }
        assert!(t0.elapsed() < limit, "job {id} never {what}: {j:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

pub fn is_final(j: &JobView) -> bool {
    j.state.is_final()
}
