//! Malformed configs and plans given to `gonio capture` (the real binary) and to the engine
//! (the library, in-process simulator): each is refused with an error that names the problem,
//! and nothing moves. Independent truth: the process's exit status and stderr, the file system
//! (no run file appears; an existing file is left byte for byte) and the simulated servos'
//! own move counters and torque registers.

use std::path::{Path, PathBuf};
use std::process::Command;

use gonio::config::{default_config_toml, RigConfig};
use gonio::engine::{capture, CaptureJob, JobControl};
use gonio::plan::Plan;
use gonio::pose::Pose;
use gonio::rig::Rig;

const GOOD_PLAN: &str = r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30, "phi_o_deg": 180},
 {"theta_i_deg": 45, "phi_i_deg": 0, "theta_o_deg": 20, "phi_o_deg": 0}]"#;

/// The default config with `from` replaced by `to` (which must occur).
fn config_with(from: &str, to: &str) -> String {
    let text = default_config_toml();
    assert!(text.contains(from), "the default config has no `{from}`");
    text.replacen(from, to, 1)
}

struct Case {
    name: &'static str,
    config: Option<String>,
    plan: &'static str,
    /// Every one of these must appear in stderr.
    expect: &'static [&'static str],
}

fn run_cli(dir: &Path, case: &Case) -> (bool, String, PathBuf) {
    let out = dir.join(format!("{}.gonio", case.name));
    let plan = dir.join(format!("{}.json", case.name));
    std::fs::write(&plan, case.plan).unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gonio"));
    cmd.arg("capture").arg("--plan").arg(&plan).arg("--out").arg(&out).arg("--quiet");
    if let Some(text) = &case.config {
        let path = dir.join(format!("{}.toml", case.name));
        std::fs::write(&path, text).unwrap();
        cmd.arg("--config").arg(path);
    }
    let o = cmd.output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned(), out)
}

#[test]
fn the_binary_refuses_bad_configs_and_plans_naming_the_problem_and_creates_no_run() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        Case {
            name: "wrong-type",
            config: Some(config_with("baud = 1000000 ", "baud = \"fast\" ")),
            plan: GOOD_PLAN,
            expect: &["bus.baud", "invalid type", ":16:"],
        },
        Case {
            name: "unknown-field",
            config: Some(config_with("retries = 3 ", "retries = 3\ncolour = 1 ")),
            plan: GOOD_PLAN,
            expect: &["bus.colour", "unknown field"],
        },
        Case {
            name: "nan-limit",
            config: Some(config_with("soft_min_deg = -85.0", "soft_min_deg = nan")),
            plan: GOOD_PLAN,
            expect: &["axis[0].soft_min_deg", "finite"],
        },
        Case {
            name: "limit-beyond-servo",
            config: Some(config_with(
                "soft_max_deg = 85.0          # motor 1024 … 3925: fits one turn",
                "soft_max_deg = 110.0",
            )),
            plan: GOOD_PLAN,
            expect: &["axis[1].soft_max_deg", "outside the servo's position-mode range 0…4095"],
        },
        Case {
            name: "bad-fault-spec",
            config: Some(config_with("faults = \"\"", "faults = \"flip=2\"")),
            plan: GOOD_PLAN,
            expect: &["sim.faults", "flip=2", "probability"],
        },
        Case {
            name: "unknown-material",
            config: Some(config_with("material = \"red-plastic\"", "material = \"unobtainium\"")),
            plan: GOOD_PLAN,
            expect: &["sim.material", "unobtainium"],
        },
        Case {
            name: "not-a-plan",
            config: None,
            plan: r#"{"version": 1, "hello": 2}"#,
            expect: &["unknown field `hello`", ":1:"],
        },
        Case {
            name: "plan-wrong-type",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "theta_o_deg": "NaN"}]"#,
            expect: &["invalid type: string \"NaN\", expected f64"],
        },
        Case {
            name: "plan-unknown-field",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "theta_o": 35}]"#,
            expect: &["unknown field `theta_o`"],
        },
        Case {
            name: "plan-not-json-number",
            config: None,
            plan: r#"[{"theta_i_deg": 1e999, "theta_o_deg": 35}]"#,
            expect: &["number out of range"],
        },
        Case {
            name: "unreachable-grazing",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 20, "phi_o_deg": 180},
                      {"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 85, "phi_o_deg": 0}]"#,
            expect: &["pose 1", "grazing limit", "nothing moved"],
        },
        Case {
            name: "unreachable-separation",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 35, "phi_o_deg": 0}]"#,
            expect: &["pose 0", "closer than min_separation_deg", "nothing moved"],
        },
        Case {
            name: "unreachable-no-axis",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "phi_i_deg": 40, "theta_o_deg": 35, "phi_o_deg": 0}]"#,
            expect: &["pose 0", "needs an axis the rig does not have"],
        },
        Case { name: "empty-plan", config: None, plan: "[]", expect: &["no poses"] },
        // Issue 14: a pose without an azimuth was measured at 0°; it is an error now.
        Case {
            name: "plan-missing-azimuth",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30}]"#,
            expect: &["missing field `phi_o_deg`"],
        },
        // Issue 14: φo = 3.6e17 is φo = 0° after normalization, the camera on the light; it
        // passed the separation check. Angles beyond ±720° are refused by name.
        Case {
            name: "plan-huge-azimuth",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30, "phi_o_deg": 3.6e17}]"#,
            expect: &["pose 0", "phi_o_deg", "outside ±720°"],
        },
        // Within ±720° the pose is judged normalized: φo = 720° is φo = 0°, on the light.
        Case {
            name: "plan-two-turns-azimuth",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30, "phi_o_deg": 720}]"#,
            expect: &["pose 0", "closer than min_separation_deg", "nothing moved"],
        },
        // Issue 14: duplicate poses were measured twice without a word.
        Case {
            name: "plan-duplicate",
            config: None,
            plan: r#"[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30, "phi_o_deg": 180},
                      {"theta_i_deg": 45, "phi_i_deg": 0, "theta_o_deg": 20, "phi_o_deg": 0},
                      {"theta_i_deg": -30, "phi_i_deg": 180, "theta_o_deg": 30, "phi_o_deg": -180}]"#,
            expect: &["pose 2", "same directions as pose 0"],
        },
    ];
    for case in &cases {
        let (ok, stderr, out) = run_cli(dir.path(), case);
        assert!(!ok, "{}: exit status 0; stderr: {stderr}", case.name);
        for e in case.expect {
            assert!(stderr.contains(e), "{}: stderr lacks {e:?}: {stderr}", case.name);
        }
        assert!(!stderr.contains("panicked"), "{}: {stderr}", case.name);
        assert!(!out.exists(), "{}: a run file was created", case.name);
    }
}

#[test]
fn missing_files_and_foreign_run_files_are_named_and_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_gonio");
    let plan = dir.path().join("plan.json");
    std::fs::write(&plan, GOOD_PLAN).unwrap();
    let out = dir.path().join("run.gonio");
    let stderr = |o: std::process::Output| {
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };

    let e = stderr(
        Command::new(bin)
            .args(["capture", "--plan", "nope.json", "--out"])
            .arg(&out)
            .output()
            .unwrap(),
    );
    assert!(e.contains("nope.json") && e.contains("No such file"), "{e}");
    let e = stderr(
        Command::new(bin)
            .args(["capture", "--config", "nope.toml", "--plan"])
            .arg(&plan)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap(),
    );
    assert!(e.contains("nope.toml") && e.contains("No such file"), "{e}");
    assert!(!out.exists());

    // --resume of a run that does not exist.
    let e = stderr(
        Command::new(bin)
            .args(["capture", "--resume", "--plan"])
            .arg(&plan)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap(),
    );
    assert!(e.contains("run.gonio") && e.contains("no such run file"), "{e}");
    assert!(!out.exists());

    // A file that is not a run: neither overwritten nor resumed into.
    let foreign = dir.path().join("notes.gonio");
    std::fs::write(&foreign, "my notes, not a run\n").unwrap();
    for resume in [false, true] {
        let mut cmd = Command::new(bin);
        cmd.args(["capture", "--plan"]).arg(&plan).arg("--out").arg(&foreign);
        if resume {
            cmd.arg("--resume");
        }
        let e = stderr(cmd.output().unwrap());
        let named = if resume { "not a gonio run file" } else { "already exists" };
        assert!(e.contains("notes.gonio") && e.contains(named), "{e}");
        assert_eq!(std::fs::read_to_string(&foreign).unwrap(), "my notes, not a run\n");
    }
}

/// Captures `plan` on a fresh simulated rig and returns the error; asserts nothing moved,
/// torque never came on and no run file was created.
async fn refused(plan: Plan) -> String {
    let dir = tempfile::tempdir().unwrap();
    let config = RigConfig::default_rig();
    let mut rig = Rig::open(&config).await.unwrap();
    let out = dir.path().join("run.gonio");
    let job = CaptureJob {
        plan,
        out: out.clone(),
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(64);
    let err = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap_err().to_string();
    tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    for s in rig.sim().unwrap().servos() {
        assert_eq!(s.moves, 0, "{err}: {s:?}");
        assert!(!s.torque_enabled, "{err}: {s:?}");
    }
    assert!(!out.exists(), "{err}: run file created");
    err
}

#[tokio::test(start_paused = true)]
async fn the_engine_checks_the_whole_plan_before_anything_moves() {
    let ok = |t: f64| Pose::new(t, 0.0, 30.0, 180.0);
    // NaN (a plan built in code: JSON has no NaN).
    let e = refused(Plan::from_poses(vec![ok(10.0), Pose::new(f64::NAN, 0.0, 30.0, 0.0)])).await;
    assert!(e.contains("pose 1") && e.contains("not a finite number"), "{e}");
    // The last pose unreachable: the first must not be measured either.
    let mut poses: Vec<Pose> = (0..6).map(|k| ok(5.0 * k as f64)).collect();
    poses.push(Pose::new(30.0, 0.0, 82.0, 0.0));
    let e = refused(Plan::from_poses(poses)).await;
    assert!(e.contains("pose 6") && e.contains("grazing"), "{e}");
    let e = refused(Plan::from_poses(vec![ok(20.0), Pose::new(40.0, 0.0, 45.0, 0.0)])).await;
    assert!(e.contains("pose 1") && e.contains("min_separation_deg"), "{e}");
    let e = refused(Plan::from_poses(Vec::new())).await;
    assert!(e.contains("no poses"), "{e}");
    // A plan built in code skips the file checks; the engine's own check normalizes first.
    let e = refused(Plan::from_poses(vec![ok(20.0), Pose::new(30.0, 0.0, 30.0, 3.6e17)])).await;
    assert!(e.contains("pose 1") && e.contains("outside ±720°"), "{e}");
    let e = refused(Plan::from_poses(vec![ok(20.0), Pose::new(-30.0, 0.0, 30.0, 540.0)])).await;
    assert!(e.contains("pose 1") && e.contains("min_separation_deg"), "{e}");
}
