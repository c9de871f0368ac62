//! Layer tests of the daemon — HTTP, auth, queue, persistence, events, bad requests — over real
//! HTTP with `client::Client`, against `FakeRig`, a `Backend` test double that counts plan
//! indices with a few milliseconds per pose. The same behaviours on the real engine and the
//! simulated rig are tested end to end in `tests/daemon_*.rs`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::future::BoxFuture;
use serde_json::{json, Value};

use super::backend::*;
use super::{JobRequest, JobState, Options};
use crate::client::{Client, ClientError, ControlVerb};
use crate::engine::{Command, Event};

/// Counts plan indices into an in-memory "run"; honours pause, abort and e-stop between poses.
#[derive(Default)]
struct FakeRig {
    runs: Mutex<HashMap<PathBuf, Vec<u32>>>,
    motion_stops: AtomicUsize,
}

const STEP: Duration = Duration::from_millis(15);

impl Backend for FakeRig {
    fn prepare(&self, source: &PlanSource) -> Result<Prepared, PrepareError> {
        let plan = match source {
            PlanSource::Plan(p) => p.clone(),
            PlanSource::Strategy(s) => {
                let n = s
                    .get("poses")
                    .and_then(Value::as_u64)
                    .ok_or_else(|| PrepareError::Invalid("strategy needs `poses`".into()))?;
                json!({"poses": (0..n).map(|_| json!({"theta_i_deg": 10.0})).collect::<Vec<_>>()})
            }
        };
        let poses = plan
            .get("poses")
            .and_then(Value::as_array)
            .ok_or_else(|| PrepareError::Invalid("missing `poses`".into()))?;
        let bad: Vec<Value> = poses
            .iter()
            .enumerate()
            .filter(|(_, p)| p["theta_i_deg"].as_f64().is_none_or(|t| t.abs() > 85.0))
            .map(|(i, _)| json!({"index": i, "reason": "theta_i_deg beyond the light arm's ±85° limit"}))
            .collect();
        if !bad.is_empty() {
            return Err(PrepareError::Unreachable(bad));
        }
        let total = poses.len();
        Ok(Prepared { total, plan, estimate_rig_s: Some(total as f64) })
    }

    fn run<'a>(&'a self, attempt: Attempt<'a>) -> BoxFuture<'a, Result<RunSummary, String>> {
        let Attempt { req, control, events } = attempt;
        Box::pin(async move {
            let total = req.plan["poses"].as_array().map_or(0, Vec::len);
            std::fs::write(&req.out, b"fake run").map_err(|e| e.to_string())?;
            let mut done = {
                let mut runs = self.runs.lock().unwrap();
                let v = runs.entry(req.out.clone()).or_default();
                if !req.resume {
                    v.clear(); // a fresh run: a wrong resume flag shows up as duplicates
                }
                v.len()
            };
            let _ = events.send(Event::Started { run: req.out.display().to_string(), done, total });
            let mut rx = control.subscribe();
            let finish = |outcome: Outcome, done| RunSummary {
                outcome,
                done,
                total,
                rig_time_s: done as f64,
                wall_time_s: 0.0,
                message: None,
            };
            while done < total {
                loop {
                    let c = *rx.borrow_and_update();
                    match c {
                        Command::Run => break,
                        Command::Abort => return Ok(finish(Outcome::Aborted, done)),
                        Command::EStop => return Ok(finish(Outcome::Stopped, done)),
                        Command::Pause => {
                            let _ = events.send(Event::Paused);
                            let _ = rx.changed().await;
                            if control.current() == Command::Run {
                                let _ = events.send(Event::Resumed);
                            }
                        }
                    }
                }
                tokio::time::sleep(STEP).await;
                self.runs.lock().unwrap().entry(req.out.clone()).or_default().push(done as u32);
                done += 1;
                let _ = events.send(Event::Progress {
                    done,
                    total,
                    rig_time_s: done as f64,
                    wall_time_s: 0.0,
                    eta_rig_s: 0.0,
                });
            }
            Ok(finish(Outcome::Completed, done))
        })
    }

    fn status(&self) -> BoxFuture<'_, Result<Option<Value>, String>> {
        Box::pin(async { Ok(Some(json!({"axes": []}))) })
    }

    fn stop_motion(&self, _settle_within: Duration) -> BoxFuture<'_, Result<Value, String>> {
        self.motion_stops.fetch_add(1, Ordering::SeqCst);
        Box::pin(async { Ok(json!({"axes": []})) })
    }

    fn measured(&self, run: &Path) -> Option<usize> {
        self.runs.lock().unwrap().get(run).map(Vec::len)
    }

    fn export(&self, run: &Path, format: ExportFormat) -> Result<Vec<u8>, String> {
        let runs = self.runs.lock().unwrap();
        let idx = runs.get(run).ok_or("no such run")?;
        Ok(match format {
            ExportFormat::Csv => std::iter::once("plan_index".to_owned())
                .chain(idx.iter().map(u32::to_string))
                .collect::<Vec<_>>()
                .join("\n")
                .into_bytes(),
            ExportFormat::Json => json!({"plan_index": idx}).to_string().into_bytes(),
        })
    }
}

/// A daemon on 127.0.0.1:0 in a background runtime.
struct TestDaemon {
    url: String,
    token: String,
    stop: Option<tokio::sync::oneshot::Sender<String>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TestDaemon {
    fn start(state: &Path, rig: Arc<FakeRig>) -> Self {
        let opts = Options::new("127.0.0.1:0".parse().unwrap(), state.to_owned());
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<String>();
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let shutdown = async move { stop_rx.await.unwrap_or_else(|_| "test".into()) };
                super::serve(opts, rig, shutdown, |a| addr_tx.send(a).unwrap()).await.unwrap();
            });
        });
        let addr = addr_rx.recv_timeout(Duration::from_secs(10)).unwrap();
        let token = std::fs::read_to_string(state.join("token")).unwrap().trim().to_owned();
        Self { url: format!("http://{addr}"), token, stop: Some(stop_tx), thread: Some(thread) }
    }

    fn client(&self) -> Client {
        Client::new(&self.url, &self.token)
    }

    fn stop(mut self) {
        let _ = self.stop.take().unwrap().send("SIGTERM".into());
        self.thread.take().unwrap().join().unwrap();
    }
}

fn plan(n: usize) -> Value {
    json!({"poses": (0..n).map(|i| json!({"theta_i_deg": (i % 80) as f64})).collect::<Vec<_>>()})
}

fn submit(c: &Client, name: &str, n: usize) -> super::JobView {
    c.submit(&JobRequest {
        name: name.into(),
        label: None,
        plan: Some(plan(n)),
        strategy: None,
        calibration: None,
    })
    .unwrap()
}

/// Follows the events to the end; returns (event types, final job state).
fn follow(c: &Client, id: &str) -> (Vec<String>, JobState) {
    let mut kinds = Vec::new();
    let mut last = None;
    for ev in c.events(id).unwrap().take(10_000) {
        let ev = ev.unwrap();
        if ev.event == "state" {
            last = Some(
                serde_json::from_value::<super::JobView>(ev.data["job"].clone()).unwrap().state,
            );
        }
        kinds.push(ev.event);
    }
    (kinds, last.unwrap())
}

fn wait_state(c: &Client, id: &str, want: JobState) -> super::JobView {
    for _ in 0..500 {
        let j = c.job(id).unwrap();
        if j.state == want {
            return j;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("job {id} never became {want}: {:?}", c.job(id).unwrap());
}

#[test]
fn submit_follow_export_and_a_second_job_queues() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Arc::new(FakeRig::default());
    let d = TestDaemon::start(dir.path(), rig.clone());
    let c = d.client();
    let a = submit(&c, "a", 6);
    let b = submit(&c, "b", 3);
    assert_eq!(b.state, JobState::Queued);
    let listed = c.jobs().unwrap();
    assert_eq!(listed.iter().map(|j| j.name.as_str()).collect::<Vec<_>>(), ["a", "b"]);
    let (kinds, state) = follow(&c, &a.id);
    assert_eq!(state, JobState::Completed);
    assert_eq!(kinds.iter().filter(|k| *k == "progress").count(), 6, "{kinds:?}");
    assert!(kinds.contains(&"started".to_string()));
    // A late subscriber to a finished job gets the replay and the stream ends.
    let (kinds2, state2) = follow(&c, &a.id);
    assert_eq!((kinds2.len(), state2), (kinds.len(), JobState::Completed));
    assert_eq!(follow(&c, &b.id).1, JobState::Completed);
    let csv = String::from_utf8(c.export("a", "csv").unwrap()).unwrap();
    assert_eq!(csv, "plan_index\n0\n1\n2\n3\n4\n5");
    let j = c.job(&a.id).unwrap();
    assert_eq!((j.done, j.total, j.attempts), (6, 6, 1));
    d.stop();
}

fn raw(
    d: &TestDaemon,
    method: &str,
    path: &str,
    auth: Option<&str>,
    body: Option<(&str, Vec<u8>)>,
) -> (u16, Value) {
    let agent: ureq::Agent =
        ureq::Agent::config_builder().http_status_as_error(false).build().new_agent();
    let url = format!("{}{path}", d.url);
    let mut req = ureq::http::Request::builder().method(method).uri(&url);
    if let Some(t) = auth {
        req = req.header("Authorization", format!("Bearer {t}"));
    }
    let (ct, bytes) = body.unwrap_or(("application/json", Vec::new()));
    req = req.header("Content-Type", ct);
    let mut resp = agent.run(req.body(bytes).unwrap()).unwrap();
    let status = resp.status().as_u16();
    let text = resp.body_mut().read_to_string().unwrap();
    (
        status,
        serde_json::from_str(&text)
            .unwrap_or_else(|_| panic!("{method} {path} → {status}: non-JSON body {text:?}")),
    )
}

/// Sends only the head of a POST with `Expect: 100-continue` and the given length, then reads
/// the daemon's answer.
fn expect_continue(d: &TestDaemon, token: &str, len: usize) -> (u16, Value) {
    use std::io::{Read, Write};
    let addr = d.url.trim_start_matches("http://");
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "POST /v1/jobs HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\
         Content-Type: application/json\r\nContent-Length: {len}\r\nExpect: 100-continue\r\n\r\n"
    )
    .unwrap();
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    // The answer is small: read until the JSON body is complete.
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

/// method, path, token, (content type, body), expected status, text the error must contain.
type Case<'a> = (&'a str, &'a str, Option<&'a str>, Option<(&'a str, Vec<u8>)>, u16, &'a str);

#[test]
fn auth_and_the_bad_request_table_answer_json_4xx() {
    let dir = tempfile::tempdir().unwrap();
    let d = TestDaemon::start(dir.path(), Arc::new(FakeRig::default()));
    let t = d.token.clone();
    let tok = Some(t.as_str());
    let j = |v: Value| Some(("application/json", v.to_string().into_bytes()));
    submit(&d.client(), "taken", 1);
    let cases: Vec<Case> = vec![
        ("GET", "/v1/status", None, None, 401, "missing"),
        ("GET", "/v1/status", Some("0123"), None, 401, "wrong"),
        ("POST", "/v1/jobs", None, j(json!({"name": "n", "plan": plan(1)})), 401, "missing"),
        (
            "POST",
            "/v1/jobs",
            tok,
            Some(("application/json", b"{\"name\": ".to_vec())),
            400,
            "malformed JSON",
        ),
        (
            "POST",
            "/v1/jobs",
            tok,
            j(json!({"name": "n", "plan": plan(1), "colour": 1})),
            422,
            "unknown field `colour`",
        ),
        ("POST", "/v1/jobs", tok, j(json!({"name": "n"})), 422, "missing `plan`"),
        (
            "POST",
            "/v1/jobs",
            tok,
            j(json!({"name": "n", "plan": plan(1), "strategy": {}})),
            422,
            "not both",
        ),
        ("POST", "/v1/jobs", tok, j(json!({"name": "a/b", "plan": plan(1)})), 422, "contains '/'"),
        ("POST", "/v1/jobs", tok, j(json!({"name": "taken", "plan": plan(1)})), 409, "taken"),
        (
            "POST",
            "/v1/jobs",
            tok,
            j(json!({"name": "u", "plan": {"poses": [{"theta_i_deg": 89.0}]}})),
            422,
            "unreachable",
        ),
        (
            "POST",
            "/v1/jobs",
            tok,
            j(json!({"name": "u", "plan": {"poses": "no"}})),
            422,
            "invalid plan",
        ),
        ("POST", "/v1/jobs", tok, Some(("text/plain", b"{}".to_vec())), 415, "Content-Type"),
        ("GET", "/v1/jobs/999", tok, None, 404, "999"),
        ("GET", "/v1/jobs/abc", tok, None, 404, "abc"),
        ("POST", "/v1/jobs/999/pause", tok, None, 404, "999"),
        ("GET", "/v1/jobs/999/events", tok, None, 404, "999"),
        ("GET", "/v1/runs/nope/export?format=csv", tok, None, 404, "nope"),
        ("GET", "/v1/runs/taken/export?format=xml", tok, None, 400, "format"),
        ("DELETE", "/v1/jobs", tok, None, 405, "DELETE"),
        ("GET", "/v1/estop", tok, None, 405, "GET"),
        ("GET", "/v2/nothing", tok, None, 404, "no such endpoint"),
    ];
    for (method, path, auth, body, want, needle) in cases {
        let (status, v) = raw(&d, method, path, auth, body);
        let err = v["error"].as_str().unwrap_or_default();
        assert_eq!(status, want, "{method} {path}: {v}");
        assert!(err.contains(needle), "{method} {path}: {err:?} lacks {needle:?}");
    }
    // Oversized: the daemon answers from the declared length; the client never sends the body.
    let (status, v) = expect_continue(&d, &t, super::DEFAULT_BODY_LIMIT + 1);
    assert_eq!(status, 413, "{v}");
    assert!(v["error"].as_str().unwrap().contains("limit"), "{v}");
    let (_, v) = raw(
        &d,
        "POST",
        "/v1/jobs",
        tok,
        j(json!({"name": "u", "plan": {"poses": [{"theta_i_deg": 1.0}, {"theta_i_deg": 89.0}]}})),
    );
    assert_eq!(v["unreachable"][0]["index"], 1, "{v}");
    // The client surfaces the same errors typed.
    match Client::new(&d.url, "wrong").status() {
        Err(ClientError::Api { status: 401, .. }) => {}
        other => panic!("{other:?}"),
    }
    d.stop();
}

#[test]
fn pause_resume_abort_and_estop_hold_the_queue() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Arc::new(FakeRig::default());
    let d = TestDaemon::start(dir.path(), rig.clone());
    let c = d.client();
    let a = submit(&c, "a", 400);
    wait_state(&c, &a.id, JobState::Running);
    c.control(&a.id, ControlVerb::Pause).unwrap();
    let p = wait_state(&c, &a.id, JobState::Paused);
    std::thread::sleep(STEP * 5);
    assert_eq!(c.job(&a.id).unwrap().done, p.done, "a paused job measures nothing");
    c.control(&a.id, ControlVerb::Resume).unwrap();
    wait_state(&c, &a.id, JobState::Running);
    let b = submit(&c, "b", 5);
    let q = submit(&c, "q", 5);
    assert_eq!(c.job(&q.id).unwrap().queue_position, Some(1));
    c.control(&b.id, ControlVerb::Abort).unwrap();
    assert_eq!(c.job(&b.id).unwrap().state, JobState::Aborted);
    let stop = c.estop().unwrap();
    assert_eq!(stop["stopped_job"], a.id.as_str());
    let ja = wait_state(&c, &a.id, JobState::Interrupted);
    assert!(ja.done < 400);
    // The queued job was held, not started: nothing moves after an e-stop.
    assert_eq!(c.job(&q.id).unwrap().state, JobState::Interrupted);
    assert!(matches!(
        c.control(&a.id, ControlVerb::Pause),
        Err(ClientError::Api { status: 409, .. })
    ));
    // Idle e-stop stops motion directly.
    c.estop().unwrap();
    assert!(rig.motion_stops.load(Ordering::SeqCst) >= 1);
    // Resume continues from the run: every index exactly once.
    c.control(&a.id, ControlVerb::Abort).unwrap_err();
    c.control(&q.id, ControlVerb::Resume).unwrap();
    assert_eq!(follow(&c, &q.id).1, JobState::Completed);
    d.stop();
}

#[test]
fn stop_mid_job_then_restart_lists_interrupted_and_resume_completes_once() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Arc::new(FakeRig::default());
    let d = TestDaemon::start(dir.path(), rig.clone());
    let c = d.client();
    let a = submit(&c, "a", 40);
    let b = submit(&c, "b", 2);
    for _ in 0..500 {
        if c.job(&a.id).unwrap().done >= 3 {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    d.stop();
    let stops_after_first = rig.motion_stops.load(Ordering::SeqCst);
    assert!(stops_after_first >= 1, "shutdown stops motion");
    let d = TestDaemon::start(dir.path(), rig.clone());
    let c = d.client();
    let ja = c.job(&a.id).unwrap();
    assert_eq!(ja.state, JobState::Interrupted, "{ja:?}");
    assert!(ja.message.as_deref().unwrap_or_default().contains("SIGTERM"), "{ja:?}");
    assert_eq!(
        c.job(&b.id).unwrap().state,
        JobState::Interrupted,
        "queued jobs do not start by themselves"
    );
    let measured = rig.measured(&dir.path().join("runs/a.gonio")).unwrap();
    assert!(measured > 0 && measured < 40);
    std::thread::sleep(STEP * 4);
    assert_eq!(
        rig.measured(&dir.path().join("runs/a.gonio")),
        Some(measured),
        "nothing ran after restart"
    );
    assert!(c.status().unwrap()["job"].is_null());
    c.control(&a.id, ControlVerb::Resume).unwrap();
    assert_eq!(follow(&c, &a.id).1, JobState::Completed);
    let idx = rig.runs.lock().unwrap()[&dir.path().join("runs/a.gonio")].clone();
    assert_eq!(idx, (0..40).collect::<Vec<u32>>(), "every plan index exactly once");
    assert_eq!(c.job(&a.id).unwrap().attempts, 2);
    d.stop();
}
