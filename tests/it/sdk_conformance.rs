//! Conformance with the official ROBOTIS DynamixelSDK: starts the `gonio sim` binary on a
//! pseudo-terminal and runs tests/sdk/conformance.py through `dynamixel_sdk` (pip
//! `dynamixel-sdk==4.1.0`): ping, model numbers, torque, a goal polled to arrival,
//! GroupSyncWrite/GroupSyncRead over all axes, GroupBulkRead, Fast Sync Read. Then SIGTERM:
//! `gonio sim` must exit 0. Skips (with a reason) only where python3 is missing.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn python_ok() -> bool {
    Command::new("python3").arg("--version").output().is_ok_and(|o| o.status.success())
}

#[test]
fn the_official_sdk_drives_gonio_sim() {
    if !python_ok() {
        println!(
            "SKIPPED sdk_conformance: python3 is not installed, so the ROBOTIS SDK cannot run"
        );
        return;
    }
    let probe = Command::new("python3").args(["-c", "import dynamixel_sdk"]).output().unwrap();
    assert!(
        probe.status.success(),
        "python3 is present but the ROBOTIS SDK is not: run `python3 -m pip install dynamixel-sdk==4.1.0` \
         (README's test command does). {}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("rig");
    let socket = dir.path().join("camera.sock");
    let mut sim = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["sim", "--time-scale", "1", "--link"])
        .arg(&link)
        .arg("--camera-socket")
        .arg(&socket)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start gonio sim");
    let stdout = sim.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut lines = Vec::new();
    let t0 = Instant::now();
    let pty = loop {
        match rx.recv_timeout(Duration::from_secs(30)) {
            Ok(l) => {
                lines.push(l.clone());
                if let Some(p) = l.strip_prefix("pty: ") {
                    break PathBuf::from(p);
                }
            }
            Err(_) => {
                let _ = sim.kill();
                panic!("gonio sim printed no pty path in {:?}: {lines:?}", t0.elapsed());
            }
        }
    };
    assert!(pty.starts_with("/dev/pts") || pty.exists(), "{}", pty.display());
    while !socket.exists() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(std::fs::read_link(&link).unwrap(), pty, "--link points at the pty");

    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/sdk/conformance.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg("--port")
        .arg(&link)
        .args(["--baud", "1000000"])
        .output()
        .expect("run python3");
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}{}", String::from_utf8_lossy(&out.stderr));

    // SIGTERM: gonio sim stops and exits 0.
    // SAFETY: signalling our own child by its pid.
    unsafe { libc::kill(sim.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(s) = sim.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            let _ = sim.kill();
            panic!("gonio sim did not stop within 10 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(out.status.success() && text.lines().last() == Some("PASS"), "SDK conformance failed");
    assert!(status.success(), "gonio sim exit status after SIGTERM: {status}");
    assert!(!link.exists(), "the link is removed on exit");
}
