//! A daemon that cannot be starved (issue 14 point 4), against the real `gonio daemon` binary,
//! loopback only and bounded: 150 idle connections with the descriptor limit at 100 (the
//! issue's case) leave the e-stop and the status served; a connection that never finishes its
//! headers, one that never sends anything and a body that never arrives are closed or answered
//! after their configured timeouts (each test deadline is 20 × the timeout); a 5 MB label is a
//! 422 naming `label`; a full queue is a 429.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::time::{Duration, Instant};

use crate::daemon_support::{in_plane_grid, raw, submit_strategy, wait_job, Daemon};
use gonio::daemon::JobState;
use serde_json::json;

/// The host:port of a daemon URL.
fn addr(url: &str) -> String {
    url.trim_start_matches("http://").trim_end_matches('/').to_owned()
}

/// Reads until the peer closes (Ok: what it sent before closing) or `deadline` passes (Err).
fn read_until_closed(s: &mut TcpStream, deadline: Duration) -> Result<String, String> {
    s.set_read_timeout(Some(deadline)).unwrap();
    let t0 = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return Ok(String::from_utf8_lossy(&got).into_owned()),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => {
                return Ok(String::from_utf8_lossy(&got).into_owned())
            }
            Err(e) => return Err(format!("still open after {:?}: {e}", t0.elapsed())),
        }
        if t0.elapsed() > deadline {
            return Err(format!("still open after {:?}", t0.elapsed()));
        }
    }
}

#[test]
fn idle_connections_at_the_descriptor_limit_do_not_lock_out_the_estop_or_status() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start_cmd(&dir.path().join("state"), &["--header-timeout-s", "60"], |cmd| {
        // SAFETY: setrlimit in the child between fork and exec; it touches no memory of ours.
        unsafe {
            cmd.pre_exec(|| {
                let lim = libc::rlimit { rlim_cur: 100, rlim_max: 100 };
                if libc::setrlimit(libc::RLIMIT_NOFILE, &lim) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    });
    let c = d.client();
    let a = addr(&d.url);
    // 150 connections, half silent, half stuck inside their headers; held until the test ends
    // (then closed), each also closed by the daemon after its header timeout.
    let idle: Vec<TcpStream> = (0..150)
        .map(|k| {
            let mut s = TcpStream::connect(&a).expect("loopback connect");
            if k % 2 == 1 {
                s.write_all(b"GET /v1/status HTTP/1.1\r\nHost: x\r\n").unwrap();
            }
            s
        })
        .collect();
    std::thread::sleep(Duration::from_millis(500));

    let status = c.status().expect("status answered with 150 idle connections");
    assert!(status["rig"]["axes"].is_array(), "{status}");
    let stop = c.estop().expect("e-stop answered with 150 idle connections");
    assert_eq!(stop["motion"]["stopped"]["still"], true, "{stop}");
    assert_eq!(stop["motion"]["stopped"]["axes"].as_array().map(Vec::len), Some(3), "{stop}");
    // And again: the reserve makes room every time.
    c.estop().expect("a second e-stop");
    let log = d.log_text();
    assert!(
        log.contains("descriptor limit allows"),
        "the cap was fitted to 100 descriptors: {log}"
    );
    drop(idle);
    // Once they are gone, everything is served again — when the daemon has seen the 150 closes,
    // which a loaded machine may take a moment to deliver (10 s: far above the need).
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let jobs = loop {
        match c.jobs() {
            Ok(j) => break Ok(j),
            Err(e) if std::time::Instant::now() > deadline => break Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    };
    assert!(jobs.is_ok(), "not served after the idle connections closed: {jobs:?}");
}

#[test]
fn silent_connections_unfinished_headers_and_missing_bodies_time_out() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(
        &dir.path().join("state"),
        &["--header-timeout-s", "0.5", "--body-timeout-s", "0.5"],
    );
    let a = addr(&d.url);
    let deadline = Duration::from_secs(10); // 20 × the configured timeouts

    let mut silent = TcpStream::connect(&a).unwrap();
    read_until_closed(&mut silent, deadline).expect("a silent connection is closed");

    let mut partial = TcpStream::connect(&a).unwrap();
    partial.write_all(b"POST /v1/estop HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer ").unwrap();
    read_until_closed(&mut partial, deadline).expect("unfinished headers are closed");

    // A complete request, then the connection idles on keep-alive: closed as well.
    let mut kept = TcpStream::connect(&a).unwrap();
    let req =
        format!("GET /v1/jobs HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {}\r\n\r\n", d.token());
    kept.write_all(req.as_bytes()).unwrap();
    let got = read_until_closed(&mut kept, deadline).expect("an idle keep-alive is closed");
    assert!(got.starts_with("HTTP/1.1 200"), "{got}");

    // A body announced and never sent: 408, named.
    let mut slow = TcpStream::connect(&a).unwrap();
    let req = format!(
        "POST /v1/jobs HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {}\r\n\
         Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"name\"",
        d.token()
    );
    slow.write_all(req.as_bytes()).unwrap();
    let got = read_until_closed(&mut slow, deadline).expect("a missing body is answered");
    assert!(got.starts_with("HTTP/1.1 408") && got.contains("did not arrive"), "{got}");

    // The daemon still serves.
    assert!(d.client().status().is_ok());
}

#[test]
fn a_5_mb_label_is_422_and_a_full_queue_is_429() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(&dir.path().join("state"), &["--max-queued", "2"]);
    let c = d.client();
    let tok = d.token();
    let body = json!({
        "name": "big",
        "label": "x".repeat(5_000_000),
        "strategy": in_plane_grid(20.0, 60.0),
    })
    .to_string();
    let (status, v) =
        raw(&d.url, "POST", "/v1/jobs", Some(&tok), Some(("application/json", body.as_bytes())));
    assert_eq!(status, 422, "{v}");
    let msg = v["error"].as_str().unwrap_or_default();
    assert!(msg.contains("`label`") && msg.contains("5000000") && msg.contains("256"), "{msg}");
    assert!(c.jobs().unwrap().is_empty(), "nothing stored");

    // One runs (real-time clock: for minutes), two wait, the next is refused.
    let first = submit_strategy(&c, "a", in_plane_grid(5.0, 75.0));
    wait_job(&c, &first.id, "running", |j| j.state == JobState::Running);
    submit_strategy(&c, "b", in_plane_grid(20.0, 60.0));
    submit_strategy(&c, "q", in_plane_grid(20.0, 60.0));
    let body = json!({"name": "d", "strategy": in_plane_grid(20.0, 60.0)}).to_string();
    let (status, v) =
        raw(&d.url, "POST", "/v1/jobs", Some(&tok), Some(("application/json", body.as_bytes())));
    assert_eq!(status, 429, "{v}");
    assert!(v["error"].as_str().unwrap_or_default().contains("queue is full"), "{v}");
    assert_eq!(c.jobs().unwrap().len(), 3);
    c.estop().unwrap();
}
