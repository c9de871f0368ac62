//! The live dashboard (issue 17). In a real browser: headless Debian Chromium driven over
//! WebDriver (chromedriver, `fantoccini`) against an in-process daemon on the simulated rig in
//! real time — log in through the printed URL, submit a job from the page, watch the pose
//! counter and the slice chart advance, pause, resume, e-stop, and read back from the
//! simulator (the truth) that every axis stopped. Without a browser, on the real `gonio
//! daemon`: the one-time link, 401s without a session, forged cross-origin POSTs, logout, and a
//! finished run's downloads in every export format checked against their formats.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use gonio::daemon::runner::SimClock;
use gonio::daemon::JobState;
use serde_json::{json, Value};

use crate::daemon_estop::{slow_rig, InProcess};
use crate::daemon_support::browser::{exchange, secret_of, Browser};
use crate::daemon_support::webdriver::{require_browser, Chromedriver, Session, ESCAPE};
use crate::daemon_support::{in_plane_grid, is_final, raw, submit_strategy, wait_job, Daemon};

/// Hang guard for one wait on the page (an order of magnitude above what a pose needs).
const PATIENCE: Duration = Duration::from_secs(120);
const FOREIGN: &str = "http://evil.example";

/// Polls `f` until it gives a value (≤ [`PATIENCE`]).
fn until<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t0.elapsed() < PATIENCE, "the page never showed {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn shown(c: &Session, id: &str) -> bool {
    c.find_all(&format!("#{id}")).first().is_some_and(|e| e.displayed())
}

fn number(c: &Session, id: &str) -> u64 {
    c.id(id).text().trim().parse().unwrap_or(0)
}

fn data(c: &Session, id: &str, name: &str) -> u64 {
    c.id(id).attr(&format!("data-{name}")).and_then(|v| v.parse().ok()).unwrap_or(0)
}

fn artifact_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard");
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn chromium_logs_in_submits_a_job_watches_it_pauses_resumes_and_estops_the_rig() {
    require_browser();
    let dir = tempfile::tempdir().unwrap();
    let d = InProcess::start(&dir.path().join("state"), slow_rig(), SimClock::Scaled(1.0));
    let driver = Chromedriver::start(&dir.path().join("chromedriver.log"));
    let c = driver.session(&dir.path().join("profile"));
    let api = d.client();

    // Without a session the page shows the login, and the API answers it 401.
    c.goto(&format!("{}/", d.url));
    until("the login panel", || shown(&c, "login").then_some(()));
    assert!(!shown(&c, "app"), "no dashboard without a session");
    let seen = c.execute("return fetch('/v1/status').then(r => r.status)");
    assert_eq!(seen, json!(401), "the page's own request without a session");
    assert_eq!(raw(&d.url, "GET", "/v1/events", None, None).0, 401);

    // Log in through the printed URL; the secret leaves the address bar and is spent.
    c.goto(&d.login_url);
    until("the dashboard", || shown(&c, "app").then_some(()));
    assert_eq!(c.current_url(), format!("{}/", d.url), "no secret left in the address bar");
    assert_eq!(exchange(&d.url, secret_of(&d.login_url), &d.url).0, 401, "spent");
    until("one row per axis", || (c.find_all("#axes tbody tr").len() == 3).then_some(()));

    // Submit a job from the page.
    let name = c.id("f-name");
    name.clear();
    name.send_keys("browser");
    c.id("f-submit").click();
    let job = until("the submitted job", || {
        api.jobs().unwrap().into_iter().find(|j| j.name == "browser")
    });

    // The pose counter and the slice chart advance; the map and the last frame show.
    let n1 = until("a measured pose", || Some(number(&c, "poses-done")).filter(|&n| n >= 1));
    let p1 = data(&c, "slices", "points");
    let n2 = until("the counter advancing", || Some(number(&c, "poses-done")).filter(|&n| n > n1));
    let p2 =
        until("the slices filling in", || Some(data(&c, "slices", "points")).filter(|&p| p > p1));
    assert!(data(&c, "hemisphere", "done") >= 1, "the map shows done poses");
    assert_eq!(number(&c, "poses-total") as usize, job.total);
    let frame = "return document.getElementById('frame').naturalWidth";
    until("the last frame", || c.execute(frame).as_u64().filter(|&w| w > 0));
    eprintln!("page: {n1} → {n2} poses, {p1} → {p2} slice points of {}", job.total);

    // The screenshot of the running job.
    let shot = artifact_dir().join("running.png");
    std::fs::write(&shot, c.screenshot()).unwrap();
    eprintln!("screenshot of the running job: {}", shot.display());

    // A forged cross-origin POST with the session cookie is refused; the job runs on.
    let cookie = c.cookie("gonio_session");
    assert_eq!((&cookie["httpOnly"], &cookie["sameSite"]), (&json!(true), &json!("Strict")));
    let value = cookie["value"].as_str().unwrap();
    let b = Browser { url: d.url.clone(), cookie: format!("gonio_session={value}") };
    let pause = format!("/v1/jobs/{}/pause", job.id);
    for origin in [Some(FOREIGN), None] {
        let (s, v) = b.json("POST", &pause, origin);
        assert_eq!(s, 403, "forged POST from {origin:?}: {v}");
    }
    assert_eq!(api.job(&job.id).unwrap().state, JobState::Running);

    // Pause and resume from the page: nothing is measured while paused.
    c.id("pause").click();
    wait_job(&api, &job.id, "paused", |j| j.state == JobState::Paused);
    until("the paused state", || c.id("job-state").text().contains("paused").then_some(()));
    let held = api.job(&job.id).unwrap().done;
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(api.job(&job.id).unwrap().done, held, "a paused job measures nothing");
    c.id("resume").click();
    until("the job measuring again", || {
        Some(number(&c, "poses-done")).filter(|&n| n as usize > held)
    });

    // E-stop with one click; the simulator says every axis stopped (goal = present).
    c.id("estop").click();
    until("the e-stop's answer", || {
        c.id("estop-msg").text().contains("motion stopped").then_some(())
    });
    let truth = d.sim.servos();
    assert!(truth.iter().all(|s| s.goal == s.present), "goal = present on every axis");
    assert!(truth.iter().all(|s| s.torque_enabled), "the servos hold");
    let j = wait_job(&api, &job.id, "stopped", is_final);
    assert_eq!(j.state, JobState::Interrupted, "{j:?}");
    until("the interrupted state", || {
        c.id("job-state").text().contains("interrupted").then_some(())
    });
    let presents = |v: &[gonio_sim::ServoSnapshot]| v.iter().map(|s| s.present).collect::<Vec<_>>();
    assert_eq!(presents(&d.sim.servos()), presents(&truth), "nothing moved after the e-stop");

    // The keyboard shortcut (Esc) e-stops too.
    c.execute("document.getElementById('estop-msg').textContent = ''");
    c.id("f-label").send_keys(ESCAPE);
    until("the shortcut's e-stop", || {
        c.id("estop-msg").text().contains("motion stopped").then_some(())
    });

    // Phone width: the e-stop stays in view.
    c.set_window_size(390, 844);
    let (x, _, w, _) = c.id("estop").rect();
    let inner = c.execute("return window.innerWidth").as_f64().unwrap();
    assert!(x >= 0.0 && x + w <= inner + 0.5, "e-stop at {x}+{w} of {inner} px");
    let phone = artifact_dir().join("phone.png");
    std::fs::write(&phone, c.screenshot()).unwrap();
    eprintln!("phone-width screenshot: {}", phone.display());

    // Log out: the page shows the login again and the old cookie is refused.
    c.id("logout").click();
    until("the login after logout", || shown(&c, "login").then_some(()));
    assert_eq!(b.json("GET", "/v1/status", None).0, 401);
}

/// CSV columns of the file's first line.
fn csv_header(bytes: &[u8]) -> Vec<String> {
    let text = String::from_utf8_lossy(bytes);
    text.lines().next().unwrap_or_default().split(',').map(str::to_owned).collect()
}

#[test]
fn the_printed_link_logs_in_once_and_a_run_downloads_in_every_export_format() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start(&dir.path().join("state"), &["--virtual-clock"]);
    let login = d.printed_login_url();

    // The page is public and small; no data without a session.
    let b0 = Browser { url: d.url.clone(), cookie: "gonio_session=forged".into() };
    let (s, page) = b0.request("GET", "/", None);
    assert_eq!(s, 200);
    let page = String::from_utf8(page).unwrap();
    assert!(page.contains("id=\"estop\"") && page.contains("/assets/app.js"), "{page}");
    let mut shipped = page.len();
    for asset in ["app.js", "charts.js", "style.css"] {
        let (s, body) = b0.request("GET", &format!("/assets/{asset}"), None);
        assert_eq!(s, 200, "{asset}");
        shipped += body.len();
    }
    eprintln!("the dashboard ships {shipped} bytes (page + assets, uncompressed)");
    for path in ["/v1/status", "/v1/events", "/v1/dashboard", "/v1/jobs", "/v1/jobs/1/plan"] {
        assert_eq!(raw(&d.url, "GET", path, None, None).0, 401, "{path} without a session");
        assert_eq!(b0.json("GET", path, None).0, 401, "{path} with a forged cookie");
    }

    // A foreign origin cannot spend the link; the daemon's own page can, once.
    assert_eq!(exchange(&d.url, secret_of(&login), FOREIGN).0, 403);
    let b = Browser::login(&d.url, &login);
    assert_eq!(exchange(&d.url, secret_of(&login), &d.url).0, 401, "a login link works once");
    let (s, info) = b.json("GET", "/v1/dashboard", None);
    assert_eq!(s, 200, "{info}");

    // A job (submitted by the CLI's token) followed to its end through the session.
    let job = submit_strategy(&d.client(), "dl", in_plane_grid(30.0, 60.0));
    let mut last: Option<Value> = None;
    b.follow_sse(&format!("/v1/jobs/{}/events", job.id), |kind, v| {
        if kind == "state" {
            last = Some(v["job"].clone());
        }
        true
    });
    assert_eq!(last.unwrap()["state"], "completed");
    let j = wait_job(&d.client(), &job.id, "completed", is_final);
    assert_eq!(j.state, JobState::Completed);

    // Every export format the build has, each checked against its format.
    let formats = info["formats"].as_array().unwrap();
    assert!(formats.len() >= 3, "{info}");
    for f in formats {
        let name = f["name"].as_str().unwrap();
        let (s, bytes) = b.request("GET", &format!("/v1/runs/dl/download/{name}"), None);
        let text = String::from_utf8_lossy(&bytes);
        if s == 422 && name == "mitsuba-xml" {
            // The run's `auto` fit of this short in-plane scan may be Lambert, which Mitsuba's
            // roughplastic does not describe: refused with the reason, not a broken file.
            assert!(text.contains("lambert"), "{name}: {text}");
            continue;
        }
        assert_eq!(s, 200, "{name}: {text}");
        match name {
            "csv" => {
                assert_eq!(csv_header(&bytes), gonio::export::CSV_COLUMNS.map(String::from));
                assert_eq!(String::from_utf8_lossy(&bytes).lines().count(), j.done + 1);
            }
            "merl" => {
                assert_eq!(bytes.len(), 12 + 3 * 8 * 90 * 90 * 180, "MERL size");
                let dims: Vec<i32> = bytes[..12]
                    .chunks(4)
                    .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
                    .collect();
                assert_eq!(dims, [90, 90, 180]);
            }
            "json" => {
                let v: Value = serde_json::from_slice(&bytes).unwrap();
                assert_eq!(v["samples"].as_array().map(Vec::len), Some(j.done));
            }
            "rgl" => assert!(bytes.starts_with(b"tensor_file\0"), "rgl: not a tensor file"),
            "astm" => assert!(text.contains("NUM_POINTS"), "astm: {text:.200}"),
            "mitsuba-xml" => assert!(text.contains("<bsdf"), "mitsuba-xml: {text:.200}"),
            "brdf-explorer" => assert!(text.contains("analytic"), "brdf-explorer: {text:.200}"),
            other => panic!("{other}: a format this test does not check"),
        }
    }
    assert_eq!(b.json("GET", "/v1/runs/dl/download/nope", None).0, 404);
    for chart in info["charts"].as_array().unwrap() {
        let path = format!("/v1/runs/dl/charts/{}.png", chart.as_str().unwrap());
        let (s, png) = b.request("GET", &path, None);
        assert_eq!(s, 200, "{path}");
        let img = image::load_from_memory(&png).unwrap();
        assert_eq!((img.width(), img.height()), gonio::chart::RUN_CHART_SIZE, "{path}");
    }
    // The last camera frame as a small PNG.
    let (s, png) = b.request("GET", "/v1/frame.png", None);
    assert_eq!(s, 200);
    let img = image::load_from_memory(&png).unwrap();
    assert!(img.width().max(img.height()) <= gonio::daemon::dashboard::frame::MAX_SIDE);
    let (s, plan) = b.json("GET", &format!("/v1/jobs/{}/plan", job.id), None);
    assert_eq!(s, 200);
    assert_eq!(plan["poses"].as_array().map(Vec::len), Some(j.total));
    let (s, samples) = b.json("GET", &format!("/v1/jobs/{}/samples", job.id), None);
    assert_eq!(s, 200);
    let store = gonio::store::RunStore::open(d.state.join("runs/dl.gonio")).unwrap();
    let truth = serde_json::to_value(store.samples().unwrap()).unwrap();
    assert_eq!(samples, truth, "the samples are the run file's");

    // State-changing requests with the cookie need the daemon's own Origin.
    for origin in [Some(FOREIGN), None] {
        assert_eq!(b.json("POST", "/v1/estop", origin).0, 403, "{origin:?}");
    }
    let (s, v) = b.post("/v1/estop");
    assert_eq!(s, 200, "{v}");
    // A logged-in page can make a link for another device; logging out ends the session.
    let (s, v) = b.post("/v1/session/link");
    assert_eq!(s, 201, "{v}");
    let tablet = Browser::login(&d.url, v["url"].as_str().unwrap());
    assert_eq!(b.post("/v1/session/logout").0, 200);
    assert_eq!(b.json("GET", "/v1/status", None).0, 401, "logged out");
    assert_eq!(tablet.json("GET", "/v1/status", None).0, 200, "the other session stays");
}
