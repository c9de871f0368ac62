//! Conformance with the official ROBOTIS DynamixelSDK: starts the `gonio sim` binary on a
//! pseudo-terminal and runs tests/sdk/conformance.py through `dynamixel_sdk` (pip
//! `dynamixel-sdk==4.1.0`): ping, model numbers, torque, a goal polled to arrival,
//! GroupSyncWrite/GroupSyncRead over all axes, GroupBulkRead, Fast Sync Read. Then SIGTERM:
//! `gonio sim` must exit 0. Without python3 or the SDK it FAILS with the install hint.

use crate::sim_process::SimProcess;
use std::path::PathBuf;
use std::process::Command;

const INSTALL_HINT: &str = "install it with `python3 -m pip install dynamixel-sdk==4.1.0` \
                            (tests/setup.sh, in README's test command, does)";

/// Fails (never skips) when the outside tool is missing: this test is the proof that the
/// official client drives the simulator.
fn require_the_sdk() {
    let python = Command::new("python3").arg("--version").output();
    assert!(
        python.as_ref().is_ok_and(|o| o.status.success()),
        "sdk_conformance needs python3 and the ROBOTIS SDK: python3 is not installed \
         (e.g. `apt-get install python3 python3-pip`), then {INSTALL_HINT}. ({python:?})"
    );
    let probe = Command::new("python3").args(["-c", "import dynamixel_sdk"]).output();
    let probe = probe.expect("python3 ran a moment ago");
    assert!(
        probe.status.success(),
        "python3 is present but the ROBOTIS SDK is not: {INSTALL_HINT}. {}",
        String::from_utf8_lossy(&probe.stderr)
    );
}

#[test]
fn the_official_sdk_drives_gonio_sim() {
    require_the_sdk();
    let mut sim = SimProcess::start(&["--time-scale", "1"]);
    assert!(sim.pty.starts_with("/dev/pts") || sim.pty.exists(), "{}", sim.pty.display());
    assert_eq!(std::fs::read_link(&sim.link).unwrap(), sim.pty, "--link points at the pty");

    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/sdk/conformance.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg("--port")
        .arg(&sim.link)
        .args(["--baud", "1000000"])
        .output()
        .expect("run python3");
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}{}", String::from_utf8_lossy(&out.stderr));

    // SIGTERM: gonio sim stops and exits 0, removing its link.
    let status = sim.stop();
    assert!(out.status.success() && text.lines().last() == Some("PASS"), "SDK conformance failed");
    assert!(status.success(), "gonio sim exit status after SIGTERM: {status}");
    assert!(std::fs::symlink_metadata(&sim.link).is_err(), "the link is removed on exit");
}
