//! A `gonio sim` process on a pseudo-terminal, for the tests of the hardware path (the SDK
//! conformance, the serial bus client, `gonio scan`): the real binary with `--link` and
//! `--camera-socket` in a temp dir, ready once it printed its pty and made the socket;
//! SIGTERM on [`SimProcess::stop`] (exit status returned) or on drop.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long `gonio sim` may take to come up or to stop (it needs well under a second).
const PATIENCE: Duration = Duration::from_secs(60);

pub struct SimProcess {
    child: Option<Child>,
    /// The `--link` symlink to the pty (what a client opens, like `/dev/ttyUSB0`).
    pub link: PathBuf,
    /// The pty's own path, as printed.
    pub pty: PathBuf,
    /// The camera socket.
    pub socket: PathBuf,
    _dir: tempfile::TempDir,
}

impl SimProcess {
    /// Starts `gonio sim --link … --camera-socket …` plus `extra` arguments.
    pub fn start<S: AsRef<OsStr>>(extra: &[S]) -> SimProcess {
        let dir = tempfile::tempdir().expect("a temp dir");
        let link = dir.path().join("rig");
        let socket = dir.path().join("camera.sock");
        let mut child = Command::new(env!("CARGO_BIN_EXE_gonio"))
            .arg("sim")
            .args(extra)
            .arg("--link")
            .arg(&link)
            .arg("--camera-socket")
            .arg(&socket)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start gonio sim");
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut lines = Vec::new();
        let t0 = Instant::now();
        let pty = loop {
            match rx.recv_timeout(PATIENCE) {
                Ok(l) => {
                    lines.push(l.clone());
                    if let Some(p) = l.strip_prefix("pty: ") {
                        break PathBuf::from(p);
                    }
                }
                Err(_) => {
                    let _ = child.kill();
                    panic!("gonio sim printed no pty path in {:?}: {lines:?}", t0.elapsed());
                }
            }
        };
        while !socket.exists() && t0.elapsed() < PATIENCE {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(socket.exists(), "gonio sim made no camera socket in {PATIENCE:?}");
        SimProcess { child: Some(child), link, pty, socket, _dir: dir }
    }

    /// The process id (to read its CPU time in /proc).
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// SIGTERM, then the exit status (killed and a panic if it does not stop in time). The
    /// temp dir stays until `self` drops, so what the process left behind can be checked.
    pub fn stop(&mut self) -> ExitStatus {
        let mut child = self.child.take().expect("running");
        terminate(&mut child)
            .unwrap_or_else(|| panic!("gonio sim did not stop within {PATIENCE:?} of SIGTERM"))
    }
}

fn terminate(child: &mut Child) -> Option<ExitStatus> {
    // SAFETY: signalling our own child by its pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + PATIENCE;
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Drop for SimProcess {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            terminate(&mut c);
        }
    }
}

/// CPU time (user + system) process `pid` used so far, from /proc/PID/stat.
pub fn cpu_time(pid: u32) -> Duration {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("read /proc/PID/stat");
    // Fields after the command name (which may hold spaces) start after the last ')'.
    let rest = &stat[stat.rfind(')').expect("a stat line") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f[11].parse::<u64>().expect("utime") + f[12].parse::<u64>().expect("stime");
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    Duration::from_millis(ticks * 1000 / hz)
}
