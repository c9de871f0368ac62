//! Issue 14, point 1: every number from outside is bounded before it is used. The cases of the
//! issue (a 1e-9° grid step aborting the daemon, 1e-300 panicking `gonio plan`, 1e-7 taking
//! 6 GB) and property runs over the strategy parameters, plan documents and pose lists: no
//! panic, a clear error naming the parameter, and a plan never larger than `MAX_POSES`.
//! Independent truth: the closed-form grid count (θi = 0 / θo = 0 taken once), the process's
//! exit status and stderr, and the daemon still answering after the request.

use gonio::config::RigConfig;
use gonio::plan::bounds::{MAX_ADAPTIVE_BUDGET, MAX_POSES};
use gonio::plan::{
    grid, AdaptiveSpec, GridSpec, Plan, PlanError, Planner, RusinkiewiczSpec, StrategySpec,
};
use gonio::pose::Pose;
use proptest::prelude::*;
use serde_json::json;

use crate::daemon_support::{raw, Daemon};

/// The default rig's planner, made once (its exposure forecast is not free).
fn planner() -> &'static Planner {
    static P: std::sync::OnceLock<Planner> = std::sync::OnceLock::new();
    P.get_or_init(|| Planner::new(&RigConfig::default_rig()))
}

/// The error of a plan that must be refused (a plan that was made is reported by its size, not
/// printed).
fn refusal(r: Result<Plan, PlanError>) -> PlanError {
    match r {
        Ok(plan) => panic!("a plan of {} poses was made", plan.poses.len()),
        Err(e) => e,
    }
}

fn grid_spec(ti: f64, to: f64, pd: f64, in_plane: bool) -> StrategySpec {
    StrategySpec::Grid(GridSpec {
        theta_i_step_deg: ti,
        theta_o_step_deg: to,
        phi_d_step_deg: pd,
        in_plane,
        theta_max_deg: None,
        phi_i_step_deg: None,
    })
}

/// A step as a hostile user types it: tiny, huge, zero, negative, not a number, or ordinary.
fn any_step() -> impl Strategy<Value = f64> {
    prop_oneof![
        (-300.0..3.0f64).prop_map(|e| 10f64.powf(e)),
        0.5..200.0f64,
        Just(0.0),
        Just(-1.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
    ]
}

#[test]
fn the_issue_steps_are_refused_with_the_number_they_would_have_made() {
    let p = planner();
    for step in [1e-9, 1e-300, 1e-7, 1e-3] {
        let e = refusal(p.plan(&grid_spec(step, 10.0, 30.0, false)));
        let msg = e.to_string();
        assert!(matches!(e, PlanError::BadSpec { .. }), "{step}: {msg}");
        assert!(msg.contains("would make") && msg.contains("1000000"), "{step}: {msg}");
    }
    // Each axis small enough, the product not: the number is the closed form, 8001 θi values
    // (0.01° over 0…80°), 801 θo (0.1°), 7 φd (30°), θi = 0 or θo = 0 taken once.
    let g = GridSpec {
        theta_i_step_deg: 0.01,
        theta_o_step_deg: 0.1,
        phi_d_step_deg: 30.0,
        in_plane: false,
        theta_max_deg: None,
        phi_i_step_deg: None,
    };
    let e = refusal(p.plan(&StrategySpec::Grid(g.clone()))).to_string();
    let n = 8000.0 * 800.0 * 7.0 + 8001.0 + 801.0 - 1.0;
    assert_eq!(grid::pose_count(&g, 80.0), n);
    assert!(e.contains(&format!("{n:.0} poses")), "{e}");
    // Found by the property run: one θi value (a step past θmax) and a φd step of 7e-56°:
    // the φd axis alone is refused before it is allocated.
    let e = refusal(p.plan(&grid_spec(81.7, 0.5, 7.18e-56, false))).to_string();
    assert!(e.contains("phi_d_step_deg") && e.contains("would make"), "{e}");
    // Rusinkiewicz: bins past 360, and a product past the limit.
    let r = |h, d, f| {
        StrategySpec::Rusinkiewicz(RusinkiewiczSpec {
            theta_h_bins: h,
            theta_d_bins: d,
            phi_d_bins: f,
            phi_h_bins: None,
        })
    };
    assert!(refusal(p.plan(&r(u32::MAX, 1, 1))).to_string().contains("theta_h_bins"));
    let e = refusal(p.plan(&r(360, 360, 360))).to_string();
    assert!(e.contains("46656000 poses"), "{e}");
    // Adaptive: budget and passes in range.
    let a = |budget, passes| {
        StrategySpec::Adaptive(AdaptiveSpec { budget, passes, ..AdaptiveSpec::default() })
    };
    let e = refusal(p.plan(&a(u32::MAX, 4))).to_string();
    assert!(e.contains("budget") && e.contains(&MAX_ADAPTIVE_BUDGET.to_string()), "{e}");
    assert!(refusal(p.plan(&a(500, 0))).to_string().contains("passes"));
    assert!(refusal(p.plan(&a(500, u32::MAX))).to_string().contains("passes"));
}

#[test]
fn gonio_plan_refuses_tiny_steps_without_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    for step in ["1e-300", "1e-9", "1e-7", "0", "-5", "NaN"] {
        let out = dir.path().join("p.json");
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
            .args(["plan", "--strategy", "grid", &format!("--theta-i-step-deg={step}"), "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{step}: {err}");
        assert!(err.contains("theta_i_step_deg") || err.contains("grid"), "{step}: {err}");
        assert!(!err.contains("panicked"), "{step}: {err}");
        assert!(!out.exists(), "{step}: a plan was written");
    }
}

#[test]
fn the_daemon_answers_a_bad_strategy_with_422_and_keeps_serving() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(&dir.path().join("state"), &["--virtual-clock"]);
    let t = d.token();
    let post = |v: serde_json::Value| {
        raw(
            &d.url,
            "POST",
            "/v1/jobs",
            Some(&t),
            Some(("application/json", &v.to_string().into_bytes())),
        )
    };
    let steps =
        |ti: f64| json!({"theta_i_step_deg": ti, "theta_o_step_deg": 10, "phi_d_step_deg": 30});
    let grid = |ti: f64| {
        let mut g = steps(ti);
        g["kind"] = json!("grid");
        g
    };
    for (k, body) in [
        json!({"name": "a", "strategy": grid(1e-9)}),
        json!({"name": "b", "strategy": grid(1e-300)}),
        json!({"name": "c", "strategy": {"kind": "rusinkiewicz", "theta_h_bins": 360, "theta_d_bins": 360, "phi_d_bins": 360}}),
        json!({"name": "d", "strategy": {"kind": "adaptive", "coarse": steps(20.0), "passes": 4, "budget": 4_000_000_000u64}}),
        json!({"name": "e", "plan": [{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30, "phi_o_deg": 3.6e17}]}),
        json!({"name": "f", "plan": [{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30}]}),
    ]
    .into_iter()
    .enumerate()
    {
        let (status, v) = post(body.clone());
        let err = v["error"].as_str().unwrap_or_default().to_string();
        assert!(status == 422 || status == 400, "case {k}: {status} {v}");
        let named = ["would make", "budget", "±720", "missing field"];
        assert!(named.iter().any(|n| err.contains(n)), "case {k}: {err}");
        let (status, _) = raw(&d.url, "GET", "/v1/status", Some(&t), None);
        assert_eq!(status, 200, "case {k}: the daemon stopped answering");
    }
    let (status, _) = d.terminate();
    assert!(status.success(), "the daemon did not exit cleanly: {status}");
}

fn any_grid() -> impl Strategy<Value = GridSpec> {
    (any_step(), any_step(), any_step(), any::<bool>(), prop::option::of(-10.0..120.0f64)).prop_map(
        |(ti, to, pd, in_plane, tm)| GridSpec {
            theta_i_step_deg: ti,
            theta_o_step_deg: to,
            phi_d_step_deg: pd,
            in_plane,
            theta_max_deg: tm,
            phi_i_step_deg: None,
        },
    )
}

fn any_bins() -> impl Strategy<Value = u32> {
    prop_oneof![0..400u32, any::<u32>()]
}

/// A strategy as a client may post it, from arbitrary numbers.
fn any_strategy() -> impl Strategy<Value = StrategySpec> {
    prop_oneof![
        any_grid().prop_map(StrategySpec::Grid),
        (any_bins(), any_bins(), any_bins()).prop_map(|(h, d, f)| {
            StrategySpec::Rusinkiewicz(RusinkiewiczSpec {
                theta_h_bins: h,
                theta_d_bins: d,
                phi_d_bins: f,
                phi_h_bins: None,
            })
        }),
        (any_grid(), any::<u32>(), prop_oneof![0..30_000u32, any::<u32>()]).prop_map(
            |(coarse, passes, budget)| StrategySpec::Adaptive(AdaptiveSpec {
                coarse,
                passes,
                budget
            })
        ),
    ]
}

/// A plan document as text: poses with angles from ordinary to absurd, fields left out,
/// duplicated or misnamed.
fn any_plan_text() -> impl Strategy<Value = String> {
    let angle = prop_oneof![
        -720.0..720.0f64,
        (-20.0..20.0f64).prop_map(|e| 10f64.powf(e)),
        (-20.0..20.0f64).prop_map(|e| -(10f64.powf(e))),
        Just(3.6e17),
        Just(0.0),
    ];
    let field = (angle, 0..12u8).prop_map(|(a, k)| match k {
        0 => None,                      // left out
        1 => Some("\"x\"".to_string()), // wrong type
        2 => Some("1e999".to_string()), // not a JSON number
        _ => Some(format!("{a:e}")),
    });
    let pose = prop::collection::vec(field, 4).prop_map(|f| {
        let names = ["theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg"];
        let parts: Vec<String> = names
            .iter()
            .zip(&f)
            .filter_map(|(n, v)| v.as_ref().map(|v| format!("\"{n}\": {v}")))
            .collect();
        format!("{{{}}}", parts.join(", "))
    });
    (prop::collection::vec(pose, 0..12), any::<bool>(), any::<bool>()).prop_map(
        |(poses, dup, document)| {
            let mut poses = poses;
            if dup && !poses.is_empty() {
                poses.push(poses[0].clone());
            }
            let list = format!("[{}]", poses.join(", "));
            if document {
                format!(
                    "{{\"version\": 1, \"strategy\": {{\"kind\": \"poses\"}}, \"poses\": {list}}}"
                )
            } else {
                list
            }
        },
    )
}

// Cases: proptest's default (256), or PROPTEST_CASES (the measurement used 10,000).
proptest! {
    /// Any strategy: an error naming a parameter, or candidates no more than the limit whose
    /// number (grids) is the closed form.
    #[test]
    fn any_strategy_is_bounded_or_refused(spec in any_strategy()) {
        let p = planner();
        match p.candidates(&spec) {
            Ok((poses, _)) => {
                prop_assert!(poses.len() <= MAX_POSES);
                if let StrategySpec::Grid(g) = &spec {
                    let tm = g.theta_max_deg.unwrap_or(80.0);
                    prop_assert_eq!(poses.len() as f64, grid::pose_count(g, tm));
                }
                prop_assert!(poses.iter().all(|q| gonio::pose::pose_problem(q).is_none()));
                // Small ones go through the whole planner: filtered, ordered, estimated.
                if poses.len() <= 40 {
                    match p.plan(&spec) {
                        Ok(plan) => {
                            prop_assert!(plan.poses.len() <= poses.len());
                            prop_assert!(p.check(&plan).is_ok());
                        }
                        Err(e) => prop_assert!(matches!(e, PlanError::BadSpec { .. }), "{e}"),
                    }
                }
            }
            Err(e) => prop_assert!(matches!(e, PlanError::BadSpec { .. }), "{e}"),
        }
    }

    /// Any plan text: a named error, or poses within ±720°, none twice — and the planner's
    /// check judges each without a panic.
    #[test]
    fn any_plan_file_is_refused_by_name_or_sane(text in any_plan_text()) {
        match Plan::from_json_str(&text, "fuzz.json") {
            Ok(plan) => {
                prop_assert!(plan.poses.iter().all(|q| gonio::pose::pose_problem(q).is_none()));
                prop_assert!(gonio::plan::bounds::first_duplicate(&plan.poses).is_none());
                let _ = planner().check(&plan);
            }
            Err(e) => prop_assert!(e.to_string().starts_with("fuzz.json"), "{e}"),
        }
    }

    /// Any pose list (CSV): a named error with its line, or sane poses.
    #[test]
    fn any_pose_list_is_refused_by_name_or_sane(rows in prop::collection::vec(
        (any::<f64>(), -1e4..1e4f64, -800.0..800.0f64, prop_oneof![Just(3.6e17), -800.0..800.0f64]), 0..10)) {
        let mut text = String::from("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n");
        for (a, b, c, d) in &rows {
            text.push_str(&format!("{a},{b},{c},{d}\n"));
        }
        match gonio::plan::list::parse(&text, "fuzz.csv") {
            Ok(poses) => {
                prop_assert_eq!(poses.len(), rows.len());
                prop_assert!(poses.iter().all(|q| gonio::pose::pose_problem(q).is_none()));
            }
            Err(e) => prop_assert!(e.to_string().starts_with("fuzz.csv:"), "{e}"),
        }
    }
}

#[test]
fn a_pose_list_names_the_row_of_a_duplicate_and_of_a_huge_angle() {
    // φo = 540° is φo = 180°: the pose of line 2 again.
    let text = "theta_i_deg,theta_o_deg,phi_o_deg\n30,40,180\n20,40,0\n30,40,540\n";
    let e = gonio::plan::list::parse(text, "l.csv").unwrap_err().to_string();
    assert!(e.starts_with("l.csv:4:") && e.contains("line 2"), "{e}");
    let text = "theta_i_deg,theta_o_deg,phi_o_deg\n30,40,3.6e17\n";
    let e = gonio::plan::list::parse(text, "l.csv").unwrap_err().to_string();
    assert!(e.starts_with("l.csv:2:") && e.contains("phi_o_deg") && e.contains("±720"), "{e}");
}

#[test]
fn a_plan_document_names_a_pose_written_twice() {
    let p = |ti: f64, pi: f64, to: f64, po: f64| json!({"theta_i_deg": ti, "phi_i_deg": pi, "theta_o_deg": to, "phi_o_deg": po});
    // θi = 0: its azimuth does not matter; φ beyond a turn is the same azimuth.
    let text = json!([p(0.0, 0.0, 40.0, 10.0), p(20.0, 0.0, 40.0, 0.0), p(0.0, 90.0, 40.0, 370.0)]);
    let e = Plan::from_json_str(&text.to_string(), "d.json").unwrap_err().to_string();
    assert!(e.contains("pose 2") && e.contains("pose 0"), "{e}");
    let ok = Plan::from_json_str(&json!([p(0.0, 0.0, 40.0, 10.0)]).to_string(), "d.json").unwrap();
    assert_eq!(ok.poses, vec![Pose::new(0.0, 0.0, 40.0, 10.0)]);
}

/// The HTTP job body, fuzzed against one real daemon: strategies and plan documents from the
/// generators above, as the body of `POST /v1/jobs`. Every answer is a 2xx/4xx with a JSON
/// body (never a 5xx, never a dropped connection); accepted jobs are aborted at once; the
/// daemon answers `/v1/status` at the end and exits cleanly. Cases: proptest's default or
/// PROPTEST_CASES.
#[test]
fn the_http_job_body_fuzzed_never_brings_the_daemon_down() {
    use proptest::test_runner::{TestCaseError, TestRunner};
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(&dir.path().join("state"), &["--virtual-clock"]);
    let t = d.token();
    let bodies = prop_oneof![
        // Refused ones and small ones: a strategy near the 10⁶-pose limit is legal and takes
        // minutes to order in a debug build (the in-process property run covers those).
        any_strategy()
            .prop_filter("small enough to plan at once", |s| {
                planner().candidates(s).map_or(true, |(p, _)| p.len() <= 5_000)
            })
            .prop_map(|s| format!(
                r#"{{"name": "NAME", "strategy": {}}}"#,
                serde_json::to_string(&s).unwrap()
            )),
        any_plan_text().prop_map(|p| format!(r#"{{"name": "NAME", "plan": {p}}}"#)),
    ];
    let n = std::sync::atomic::AtomicUsize::new(0);
    let (accepted, refused) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    let mut runner = TestRunner::new(ProptestConfig::default());
    runner
        .run(&bodies, |body| {
            let k = n.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            let body = body.replacen("NAME", &format!("fuzz-{k}"), 1);
            let (status, v) = raw(
                &d.url,
                "POST",
                "/v1/jobs",
                Some(&t),
                Some(("application/json", body.as_bytes())),
            );
            if status == 202 || status == 201 {
                accepted.set(accepted.get() + 1);
                let id = v["id"].as_str().unwrap_or_default().to_string();
                let (s, _) = raw(&d.url, "POST", &format!("/v1/jobs/{id}/abort"), Some(&t), None);
                if !(200..500).contains(&s) {
                    return Err(TestCaseError::fail(format!("abort {id}: {s}")));
                }
            } else if [400, 409, 413, 422].contains(&status) {
                refused.set(refused.get() + 1);
                if v["error"].as_str().is_none_or(str::is_empty) {
                    return Err(TestCaseError::fail(format!("{status} without a reason: {v}")));
                }
            } else {
                return Err(TestCaseError::fail(format!("{status} for {body}: {v}")));
            }
            Ok(())
        })
        .unwrap();
    eprintln!("{} bodies: {} accepted, {} refused", n.into_inner(), accepted.get(), refused.get());
    let (status, _) = raw(&d.url, "GET", "/v1/status", Some(&t), None);
    assert_eq!(status, 200);
    let (status, _) = d.terminate();
    assert!(status.success(), "{status}");
}
