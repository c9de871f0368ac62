//! The pseudo-terminal transport in real time: a client opening the slave (through the
//! symlink) gets byte-exact replies, and the rig survives clients opening and closing.

use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

use gonio_protocol::{encode, StatusError};
use gonio_sim::{RigSpec, SimRig};

/// Sends `req` and reads until `want` bytes came (or 2 s passed), like a serial client.
fn exchange(path: &Path, req: &[u8], want: usize) -> Vec<u8> {
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .unwrap();
    f.write_all(req).unwrap();
    let mut got = Vec::new();
    let t0 = Instant::now();
    let mut b = [0u8; 256];
    while got.len() < want && t0.elapsed() < Duration::from_secs(2) {
        match f.read(&mut b) {
            Ok(n) => got.extend_from_slice(&b[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(1))
            }
            Err(e) => panic!("read: {e}"),
        }
    }
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_come_and_go_and_get_byte_exact_replies() {
    let sim = SimRig::start(RigSpec::default_rig()).unwrap();
    let link = std::env::temp_dir().join(format!("gonio-sim-pty-test-{}", std::process::id()));
    let server = sim.serve_pty(Some(&link)).unwrap();
    assert_eq!(std::fs::read_link(&link).unwrap(), server.path);
    let mut ping = [0u8; 16];
    let n = encode::ping(&mut ping, 1).unwrap();
    let mut want = [0u8; 32];
    let m = encode::status(&mut want, 1, StatusError::OK, &[0xFC, 0x03, 38]).unwrap();
    for round in 0..4 {
        let (l, req, w) = (link.clone(), ping[..n].to_vec(), m);
        let got = tokio::task::spawn_blocking(move || exchange(&l, &req, w)).await.unwrap();
        assert_eq!(got, &want[..m], "round {round}");
        // Nobody holds the slave between rounds; the server must wait, not fail.
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    assert!(sim.stats().instructions >= 4);
    drop(server);
    assert!(std::fs::symlink_metadata(&link).is_err(), "the link goes with the server");
}
