//! The daemon's HTTP API end to end: the real `gonio daemon` binary on the in-process simulated
//! rig (virtual clock, so captures take well under a second of wall time), driven as an external
//! client. Truth: the run file read directly with `RunStore`, the CSV parsed back with the csv
//! crate, the file system's permission bits, and the HTTP status codes the issue prescribes.

use crate::daemon_support;

use std::os::unix::fs::PermissionsExt;

use daemon_support::*;
use gonio::client::{Client, ClientError};
use gonio::daemon::JobState;
use gonio::store::RunStore;
use serde_json::json;

const CSV_HEADER: [&str; 19] = [
    "plan_index",
    "theta_i_deg",
    "phi_i_deg",
    "theta_o_deg",
    "phi_o_deg",
    "theta_i_meas_deg",
    "phi_i_meas_deg",
    "theta_o_meas_deg",
    "phi_o_meas_deg",
    "brdf_r",
    "brdf_g",
    "brdf_b",
    "std_r",
    "std_g",
    "std_b",
    "flags",
    "std_total_r",
    "std_total_g",
    "std_total_b",
];

#[test]
fn submit_follow_events_to_completion_export_csv_and_a_second_job_queues() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(&dir.path().join("state"), &["--virtual-clock"]);
    let c = d.client();
    let first = submit_strategy(&c, "first", in_plane_grid(5.0, 70.0));
    let second = submit_strategy(&c, "second", in_plane_grid(35.0, 70.0));
    assert!(first.total > 100, "{first:?}");
    assert_eq!(second.state, JobState::Queued, "a second job queues behind the first");

    let f = follow(&c, &first.id);
    let last = f.last_state.clone().unwrap();
    assert_eq!(last.state, JobState::Completed, "{last:?}");
    assert_eq!((last.done, last.total), (first.total, first.total));
    assert!(
        f.kinds.contains(&"started".into()) && f.kinds.contains(&"calibrated".into()),
        "{:?}",
        &f.kinds[..8]
    );
    assert!(f.ids.windows(2).all(|w| w[0] < w[1]), "event ids strictly increase");
    // The simulator mounts the white reference itself: nobody is waited for.
    assert!(!f.kinds.contains(&"waiting_for_operator".into()), "{:?}", f.kinds);
    let fin = &f.finished[0];
    assert_eq!(fin["outcome"], "completed");
    assert_eq!(fin["done"], first.total);

    // The run file the daemon wrote: one sample per plan index.
    let run = d.state.join("runs/first.gonio");
    let store = RunStore::open(&run).unwrap();
    let samples = store.samples().unwrap();
    let mut idx: Vec<u32> = samples.iter().map(|s| s.plan_index).collect();
    idx.sort();
    assert_eq!(idx, (0..first.total as u32).collect::<Vec<_>>());
    // The last sample events the stream carried are the store's samples.
    for ev in f.samples.iter().rev().take(20) {
        let i = ev["plan_index"].as_u64().unwrap() as u32;
        let s = samples.iter().find(|s| s.plan_index == i).unwrap();
        assert_eq!(ev["brdf"][0].as_f64().unwrap(), s.brdf[0]);
    }

    // Export: CSV parses with the csv crate to the store's values exactly.
    let bytes = c.export("first", "csv").unwrap();
    let mut rdr = csv::Reader::from_reader(bytes.as_slice());
    assert_eq!(rdr.headers().unwrap().iter().collect::<Vec<_>>(), CSV_HEADER);
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), samples.len());
    for row in &rows {
        let i: u32 = row[0].parse().unwrap();
        let s = samples.iter().find(|s| s.plan_index == i).unwrap();
        assert_eq!(row[1].parse::<f64>().unwrap(), s.nominal.theta_i_deg);
        assert_eq!(row[9].parse::<f64>().unwrap(), s.brdf[0]);
        assert_eq!(row[14].parse::<f64>().unwrap(), s.std[2]);
    }
    let json_export: serde_json::Value =
        serde_json::from_slice(&c.export("first", "json").unwrap()).unwrap();
    assert!(json_export.is_object());

    // The queued job ran after the first, to completion.
    let s2 = follow(&c, &second.id);
    assert_eq!(s2.last_state.unwrap().state, JobState::Completed);
    let jobs = c.jobs().unwrap();
    assert_eq!(
        jobs.iter().map(|j| (j.name.as_str(), j.state)).collect::<Vec<_>>(),
        [("first", JobState::Completed), ("second", JobState::Completed)]
    );
    let status = c.status().unwrap();
    assert!(status["job"].is_null() && status["queued"] == 0, "{status}");
    assert_eq!(status["rig"]["axes"].as_array().unwrap().len(), 3, "{status}");
}

#[test]
fn auth_no_token_and_wrong_token_are_401_and_the_token_file_is_0600() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let d = Daemon::start(&state, &[]);
    let token_path = state.join("token");
    let mode = std::fs::metadata(&token_path).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "token file mode {mode:o}");
    let token = d.token();
    assert_eq!(token.len(), 64);
    assert!(token.bytes().all(|b| b.is_ascii_hexdigit()));
    for (path, method) in [
        ("/v1/status", "GET"),
        ("/v1/jobs", "GET"),
        ("/v1/estop", "POST"),
        ("/v1/jobs/1/events", "GET"),
    ] {
        let (s, v) = raw(&d.url, method, path, None, None);
        assert_eq!(s, 401, "{method} {path} without a token: {v}");
        assert!(v["error"].as_str().unwrap().contains("Authorization"), "{v}");
        let (s, v) = raw(&d.url, method, path, Some(&"0".repeat(64)), None);
        assert_eq!(s, 401, "{method} {path} with a wrong token: {v}");
        let (s, _) = raw(&d.url, method, path, Some(&token[..63]), None);
        assert_eq!(s, 401, "a prefix of the token is wrong");
    }
    let (s, v) = raw(&d.url, "GET", "/v1/status", Some(&token), None);
    assert_eq!(s, 200, "{v}");
    assert!(matches!(
        Client::new(&d.url, "nope").jobs(),
        Err(ClientError::Api { status: 401, .. })
    ));
    drop(d);

    // --token-file names another file: created 0600 there, and it is the one that counts.
    let other = dir.path().join("elsewhere/secret");
    let state2 = dir.path().join("state2");
    let d2 = Daemon::start(&state2, &["--token-file", other.to_str().unwrap()]);
    assert_eq!(std::fs::metadata(&other).unwrap().permissions().mode() & 0o777, 0o600);
    assert!(!state2.join("token").exists());
    let t2 = std::fs::read_to_string(&other).unwrap().trim().to_owned();
    assert_ne!(t2, token, "each token is random");
    assert_eq!(raw(&d2.url, "GET", "/v1/status", Some(&t2), None).0, 200);
    assert_eq!(raw(&d2.url, "GET", "/v1/status", Some(&token), None).0, 401);
}

/// Sends only the head of a POST with `Expect: 100-continue` and a declared length, and reads
/// the answer (the daemon must answer 413 without waiting for the body).
fn oversized(url: &str, token: &str, len: usize) -> (u16, serde_json::Value) {
    use std::io::{Read, Write};
    let addr = url.trim_start_matches("http://");
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(std::time::Duration::from_secs(20))).unwrap();
    write!(
        s,
        "POST /v1/jobs HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\
         Content-Type: application/json\r\nContent-Length: {len}\r\nExpect: 100-continue\r\n\r\n"
    )
    .unwrap();
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    while !String::from_utf8_lossy(&buf).trim_end().ends_with('}') {
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => break,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    }
    let text = String::from_utf8_lossy(&buf).into_owned();
    let status = text.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = text.split("\r\n\r\n").nth(1).unwrap_or_default();
    (status, serde_json::from_str(body).unwrap_or_else(|_| panic!("answer {text:?}")))
}

#[test]
fn bad_requests_get_a_4xx_json_error_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(&dir.path().join("state"), &["--virtual-clock"]);
    let t = d.token();
    let tok = Some(t.as_str());
    let pose = |ti: f64, to: f64, po: f64| json!({"theta_i_deg": ti, "phi_i_deg": 0, "theta_o_deg": to, "phi_o_deg": po});
    let ok_plan = json!([pose(30.0, 30.0, 180.0)]);
    submit_strategy(&d.client(), "taken", in_plane_grid(40.0, 60.0));
    let body = |v: serde_json::Value| v.to_string().into_bytes();
    let cases: Vec<(&str, &str, Vec<u8>, u16, &str)> = vec![
        ("POST", "/v1/jobs", b"{\"name\": \"x\", \"plan\": [".to_vec(), 400, "malformed JSON"),
        ("POST", "/v1/jobs", b"[1, 2]".to_vec(), 422, "invalid job request"),
        (
            "POST",
            "/v1/jobs",
            body(json!({"name": "x", "plan": ok_plan, "priority": 1})),
            422,
            "unknown field `priority`",
        ),
        (
            "POST",
            "/v1/jobs",
            body(
                json!({"name": "x", "plan": [{"theta_i_deg": 30, "theta_o_deg": 30, "colour": 1}]}),
            ),
            422,
            "unknown field `colour`",
        ),
        (
            "POST",
            "/v1/jobs",
            body(json!({"name": "x", "plan": {"version": 99, "poses": []}})),
            422,
            "version 99",
        ),
        ("POST", "/v1/jobs", body(json!({"name": "x", "plan": []})), 422, "no poses"),
        ("POST", "/v1/jobs", body(json!({"name": "x"})), 422, "missing `plan`"),
        ("POST", "/v1/jobs", body(json!({"plan": ok_plan})), 422, "missing field `name`"),
        ("POST", "/v1/jobs", body(json!({"name": "x/../../y", "plan": ok_plan})), 422, "name"),
        ("POST", "/v1/jobs", body(json!({"name": "taken", "plan": ok_plan})), 409, "taken"),
        (
            "POST",
            "/v1/jobs",
            body(json!({"name": "x", "strategy": {"kind": "spiral"}})),
            422,
            "spiral",
        ),
        (
            "POST",
            "/v1/jobs",
            body(json!({"name": "x", "strategy": {"kind": "list", "path": "/etc/passwd"}})),
            422,
            "send them as `plan`",
        ),
        (
            "POST",
            "/v1/jobs",
            body(
                json!({"name": "x", "strategy": {"kind": "grid", "theta_i_step_deg": 0, "theta_o_step_deg": 10, "phi_d_step_deg": 30}}),
            ),
            422,
            "theta_i_step_deg",
        ),
        ("GET", "/v1/jobs/999", vec![], 404, "999"),
        ("POST", "/v1/jobs/999/resume", vec![], 404, "999"),
        ("GET", "/v1/jobs/nope/events", vec![], 404, "nope"),
        ("GET", "/v1/runs/never/export?format=csv", vec![], 404, "never"),
        ("GET", "/v1/runs/taken/export?format=merl", vec![], 400, "format"),
        ("GET", "/v1/runs/taken/export", vec![], 400, "format"),
        ("PUT", "/v1/jobs", vec![], 405, "PUT"),
        ("GET", "/v1/jobs/1/pause", vec![], 405, "GET"),
        ("DELETE", "/v1/status", vec![], 405, "DELETE"),
        ("GET", "/v1/nothing", vec![], 404, "no such endpoint"),
    ];
    for (method, path, b, want, needle) in &cases {
        let (status, v) = raw(&d.url, method, path, tok, Some(("application/json", b)));
        let err = v["error"].as_str().unwrap_or_default();
        assert_eq!(status, *want, "{method} {path}: {v}");
        assert!(err.contains(needle), "{method} {path}: error {err:?} does not name {needle:?}");
    }
    let (status, v) = raw(
        &d.url,
        "POST",
        "/v1/jobs",
        tok,
        Some(("text/plain", &body(json!({"name": "x", "plan": ok_plan})))),
    );
    assert_eq!(status, 415, "{v}");

    // An unreachable plan: every unreachable pose is listed with its index and rule.
    let plan = json!([
        pose(30.0, 30.0, 180.0),
        pose(88.0, 30.0, 180.0),
        pose(30.0, 30.0, 0.0),
        pose(40.0, 40.0, 180.0)
    ]);
    let (status, v) = raw(
        &d.url,
        "POST",
        "/v1/jobs",
        tok,
        Some(("application/json", &body(json!({"name": "u", "plan": plan})))),
    );
    assert_eq!(status, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("unreachable"), "{v}");
    let listed: Vec<(u64, String)> = v["unreachable"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["index"].as_u64().unwrap(), r["rule"].as_str().unwrap().to_owned()))
        .collect();
    assert_eq!(listed, [(1, "grazing".to_owned()), (2, "separation".to_owned())], "{v}");
    assert!(
        d.client().jobs().unwrap().iter().all(|j| j.name != "u"),
        "a refused plan is not queued"
    );

    // Oversized: 413 from the declared length, before any of the body is sent.
    let (status, v) = oversized(&d.url, &t, gonio::daemon::DEFAULT_BODY_LIMIT + 1);
    assert_eq!(status, 413, "{v}");
    assert!(v["error"].as_str().unwrap().contains("limit"), "{v}");

    // Job verbs in the wrong state are conflicts, not errors.
    let c = d.client();
    let done = wait_job(&c, "1", "finished", is_final);
    assert_eq!(done.state, JobState::Completed);
    for verb in ["pause", "resume", "abort"] {
        let (status, v) = raw(&d.url, "POST", &format!("/v1/jobs/1/{verb}"), tok, None);
        assert_eq!(status, 409, "{verb} on a completed job: {v}");
        assert!(v["error"].as_str().unwrap().contains("completed"), "{v}");
    }
    // None of it broke the daemon.
    assert_eq!(raw(&d.url, "GET", "/v1/status", tok, None).0, 200);
}

/// Runs a `gonio` CLI verb against the daemon; returns (success, stdout, stderr).
fn gonio(d: &Daemon, args: &[&str], env_state: bool) -> (bool, String, String) {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"));
    cmd.args(args).args(["--daemon", &d.url]);
    if env_state {
        // The default token file: $GONIO_STATE/token.
        cmd.env("GONIO_STATE", &d.state).env_remove("XDG_STATE_HOME");
    } else {
        cmd.arg("--token-file").arg(d.state.join("token")).env_remove("GONIO_STATE");
    }
    let out = cmd.output().unwrap();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status.success(), text(&out.stdout), text(&out.stderr))
}

#[test]
fn cli_verbs_submit_jobs_watch_pause_resume_abort_estop() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(&dir.path().join("state"), &["--virtual-clock"]);
    let c = d.client();
    let plan_path = dir.path().join("plan.json");
    std::fs::write(
        &plan_path,
        r#"[{"theta_i_deg": 20, "phi_i_deg": 0, "theta_o_deg": 40, "phi_o_deg": 180},
        {"theta_i_deg": 40, "phi_i_deg": 0, "theta_o_deg": 20, "phi_o_deg": 180}]"#,
    )
    .unwrap();
    // submit --plan … --watch: the bar runs to the end and the verb succeeds.
    let (ok, out, err) = gonio(
        &d,
        &["submit", "--plan", plan_path.to_str().unwrap(), "--name", "p", "--watch"],
        true,
    );
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("job 1 completed: 2/2 poses"), "{out}");
    // watch on a finished job replays and exits 0.
    let (ok, out, _) = gonio(&d, &["watch", "1"], false);
    assert!(ok && out.contains("completed"), "{out}");

    // A long strategy job: pause, resume, abort (watch then fails), resume to completion.
    let args = [
        "submit",
        "--strategy",
        "grid",
        "--param",
        "in_plane=true",
        "--param",
        "theta_i_step_deg=5",
        "--param",
        "theta_o_step_deg=5",
        "--name",
        "g",
    ];
    let (ok, out, err) = gonio(&d, &args, false);
    assert!(ok, "{out}\n{err}");
    assert!(out.starts_with("job 2 queued: g ("), "{out}");
    wait_job(&c, "2", "running", |j| j.state == JobState::Running && j.done >= 1);
    assert!(gonio(&d, &["pause", "2"], false).0);
    let paused = wait_job(&c, "2", "paused", |j| j.state == JobState::Paused);
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert_eq!(c.job("2").unwrap().done, paused.done, "a paused job measures nothing");
    let (ok, out, _) = gonio(&d, &["jobs"], false);
    assert!(ok && out.lines().any(|l| l.contains(" 2 ") && l.contains("paused")), "{out}");
    assert!(gonio(&d, &["resume", "2"], false).0);
    wait_job(&c, "2", "running again", |j| j.state == JobState::Running);
    assert!(gonio(&d, &["abort", "2"], false).0);
    let aborted = wait_job(&c, "2", "aborted", is_final);
    assert_eq!(aborted.state, JobState::Aborted);
    assert!(aborted.done < aborted.total);
    let (ok, _, err) = gonio(&d, &["watch", "2"], false);
    assert!(!ok && err.contains("aborted"), "watch of an aborted job fails: {err}");
    assert!(gonio(&d, &["resume", "2"], false).0);
    let (ok, out, err) = gonio(&d, &["watch", "2"], false);
    assert!(ok, "{out}\n{err}");
    let j = c.job("2").unwrap();
    assert_eq!((j.state, j.done, j.attempts), (JobState::Completed, j.total, 2));
    let idx = RunStore::open(d.state.join("runs/g.gonio")).unwrap().measured_indices().unwrap();
    assert_eq!(idx.len(), j.total, "each plan index once across the abort");

    // estop: the running job is interrupted and the queue is held.
    let spec = [
        "--strategy",
        "grid",
        "--param",
        "in_plane=true",
        "--param",
        "theta_i_step_deg=5",
        "--param",
        "theta_o_step_deg=5",
    ];
    assert!(gonio(&d, &[&["submit"][..], &spec, &["--name", "e1"]].concat(), false).0);
    assert!(gonio(&d, &[&["submit"][..], &spec, &["--name", "e2"]].concat(), false).0);
    wait_job(&c, "3", "running", |j| j.state == JobState::Running);
    let (ok, out, _) = gonio(&d, &["estop"], false);
    assert!(ok && out.contains("job 3 stopped") && out.contains("1 queued job(s) held"), "{out}");
    assert_eq!(wait_job(&c, "3", "stopped", is_final).state, JobState::Interrupted);
    assert_eq!(c.job("4").unwrap().state, JobState::Interrupted, "held, not started");
    // Errors are the daemon's words.
    let (ok, _, err) = gonio(&d, &["pause", "99"], false);
    assert!(!ok && err.contains("404") && err.contains("99"), "{err}");
}
