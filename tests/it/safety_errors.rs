//! Issue 14, point 6: an error is said once. Errors that show their cause in their own text and
//! expose it as `source()` too made `gonio` print a bus error 3–4 times in one line. The case of
//! the issue: a bus whose every reply is corrupted (the simulator's `flip=1` fault).

use std::process::Command;

#[test]
fn a_bus_error_is_said_once() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("rig.toml");
    let text =
        gonio::config::default_config_toml().replacen("faults = \"\"", "faults = \"flip=1\"", 1);
    assert!(text.contains("flip=1"), "the default config has no `faults = \"\"`");
    std::fs::write(&config, text).unwrap();
    let plan = dir.path().join("p.json");
    std::fs::write(
        &plan,
        r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30, "phi_o_deg": 180}]"#,
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["capture", "--quiet", "--config"])
        .arg(&config)
        .arg("--plan")
        .arg(&plan)
        .arg("--out")
        .arg(dir.path().join("r.gonio"))
        .env("GONIO_LOG", "off")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    let line = err.lines().find(|l| l.starts_with("gonio: error:")).expect("an error line");
    assert_eq!(line.matches("CRC mismatch").count(), 1, "{line}");
    assert_eq!(line.matches("corrupted reply").count(), 1, "{line}");
    // A missing config: the I/O error once too.
    let o = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["capture", "--config", "nope.toml", "--plan"])
        .arg(&plan)
        .arg("--out")
        .arg(dir.path().join("r2.gonio"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
}
