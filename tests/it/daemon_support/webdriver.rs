//! A small W3C WebDriver client over `ureq` for the dashboard test: chromedriver started on a
//! free loopback port, one headless Chromium session, and the dozen commands the test uses
//! (navigate, find, text, attribute, click, type, run a script, cookie, window size,
//! screenshot). The protocol is JSON over HTTP (w3.org/TR/webdriver2); `fantoccini` would
//! bring a second `http` and ~60 crates (webdriver → icu 1.x, cookie 0.16) for the same.

use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{json, Value};

pub const CHROMIUM: &str = "/usr/bin/chromium";
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
pub const INSTALL: &str = "sudo apt-get install -y chromium chromium-driver (tests/setup.sh does)";
/// Flags that work on the CI machine (no GPU, no sandbox in a container, nothing phoning out).
pub const CHROMIUM_FLAGS: [&str; 9] = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1280,1100",
];
/// The W3C name of an element reference in JSON.
const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";
/// The WebDriver key code of Escape.
pub const ESCAPE: &str = "\u{e00c}";

/// Fails (with the install hint) unless Chromium and chromedriver are installed.
pub fn require_browser() {
    for p in [CHROMIUM, CHROMEDRIVER] {
        assert!(
            Path::new(p).is_file(),
            "{p} is missing: the dashboard test drives Debian's headless Chromium over \
             WebDriver; install both with `{INSTALL}` (.ci/run does)"
        );
    }
}

/// A chromedriver process on a free loopback port; killed when dropped.
pub struct Chromedriver {
    child: Child,
    url: String,
}

impl Chromedriver {
    /// Starts chromedriver (its log to `log`) and waits (≤ 30 s) until it answers.
    pub fn start(log: &Path) -> Chromedriver {
        let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let out = std::fs::File::create(log).unwrap();
        let child = Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {CHROMEDRIVER}: {e} (install: `{INSTALL}`)"));
        let d = Chromedriver { child, url: format!("http://127.0.0.1:{port}") };
        let t0 = Instant::now();
        while call(&d.url, "GET", "/status", None).is_err() {
            assert!(t0.elapsed() < Duration::from_secs(30), "chromedriver never answered");
            std::thread::sleep(Duration::from_millis(50));
        }
        d
    }

    /// A headless Chromium session with a fresh profile in `profile`.
    pub fn session(&self, profile: &Path) -> Session {
        let mut args: Vec<String> = CHROMIUM_FLAGS.iter().map(|s| s.to_string()).collect();
        args.push(format!("--user-data-dir={}", profile.display()));
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": CHROMIUM, "args": args},
        }}});
        let v = call(&self.url, "POST", "/session", Some(caps))
            .unwrap_or_else(|e| panic!("a Chromium session through chromedriver: {e}"));
        let id = v["sessionId"].as_str().unwrap_or_else(|| panic!("no sessionId in {v}"));
        Session { base: format!("{}/session/{id}", self.url) }
    }
}

impl Drop for Chromedriver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One WebDriver command: the answer's `value`, or the driver's error in words.
fn call(base: &str, method: &str, path: &str, body: Option<Value>) -> Result<Value, String> {
    let agent: ureq::Agent =
        ureq::Agent::config_builder().http_status_as_error(false).build().new_agent();
    let req = ureq::http::Request::builder()
        .method(method)
        .uri(format!("{base}{path}"))
        .header("Content-Type", "application/json")
        .body(body.map_or_else(Vec::new, |b| b.to_string().into_bytes()))
        .map_err(|e| e.to_string())?;
    let mut resp = agent.run(req).map_err(|e| e.to_string())?;
    let ok = resp.status().is_success();
    let text = resp.body_mut().read_to_string().map_err(|e| e.to_string())?;
    let v: Value = serde_json::from_str(&text).map_err(|e| format!("{e}: {text}"))?;
    let value = v.get("value").cloned().unwrap_or(Value::Null);
    if ok {
        Ok(value)
    } else {
        Err(format!("{method} {path}: {} — {}", value["error"], value["message"]))
    }
}

/// A browser session.
pub struct Session {
    base: String,
}

/// An element of the page.
pub struct Element<'a> {
    s: &'a Session,
    id: String,
}

impl Session {
    fn cmd(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        call(&self.base, method, path, body).unwrap_or_else(|e| panic!("WebDriver: {e}"))
    }

    pub fn goto(&self, url: &str) {
        self.cmd("POST", "/url", Some(json!({"url": url})));
    }

    pub fn current_url(&self) -> String {
        self.cmd("GET", "/url", None).as_str().unwrap_or_default().to_owned()
    }

    /// The elements matching the CSS selector.
    pub fn find_all(&self, css: &str) -> Vec<Element<'_>> {
        let v = self.cmd("POST", "/elements", Some(json!({"using": "css selector", "value": css})));
        let refs = v.as_array().cloned().unwrap_or_default();
        refs.iter().map(|r| Element { s: self, id: r[ELEMENT].as_str().unwrap().into() }).collect()
    }

    /// The element with this `id` (panics when there is none).
    pub fn id(&self, id: &str) -> Element<'_> {
        self.find_all(&format!("#{id}")).into_iter().next().unwrap_or_else(|| panic!("no #{id}"))
    }

    /// Runs `script` (a function body; a returned promise is awaited) and gives its result.
    pub fn execute(&self, script: &str) -> Value {
        self.cmd("POST", "/execute/sync", Some(json!({"script": script, "args": []})))
    }

    /// The cookie `name` as WebDriver describes it (`value`, `httpOnly`, `sameSite`, …).
    pub fn cookie(&self, name: &str) -> Value {
        self.cmd("GET", &format!("/cookie/{name}"), None)
    }

    pub fn set_window_size(&self, width: u32, height: u32) {
        self.cmd("POST", "/window/rect", Some(json!({"width": width, "height": height})));
    }

    /// A PNG of the viewport.
    pub fn screenshot(&self) -> Vec<u8> {
        let b64 = self.cmd("GET", "/screenshot", None);
        base64::engine::general_purpose::STANDARD
            .decode(b64.as_str().unwrap_or_default())
            .expect("a base64 screenshot")
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        let _ = call(&self.base, "DELETE", "", None);
    }
}

impl Element<'_> {
    fn path(&self, what: &str) -> String {
        format!("/element/{}/{what}", self.id)
    }

    pub fn displayed(&self) -> bool {
        self.s.cmd("GET", &self.path("displayed"), None).as_bool().unwrap_or(false)
    }

    /// The rendered text (empty when hidden).
    pub fn text(&self) -> String {
        self.s.cmd("GET", &self.path("text"), None).as_str().unwrap_or_default().to_owned()
    }

    pub fn attr(&self, name: &str) -> Option<String> {
        self.s.cmd("GET", &self.path(&format!("attribute/{name}")), None).as_str().map(Into::into)
    }

    /// (x, y, width, height) in CSS pixels.
    pub fn rect(&self) -> (f64, f64, f64, f64) {
        let r = self.s.cmd("GET", &self.path("rect"), None);
        let n = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
        (n("x"), n("y"), n("width"), n("height"))
    }

    pub fn click(&self) {
        self.s.cmd("POST", &self.path("click"), Some(json!({})));
    }

    pub fn clear(&self) {
        self.s.cmd("POST", &self.path("clear"), Some(json!({})));
    }

    /// Types `text` into the element (WebDriver key codes such as [`ESCAPE`] included).
    pub fn send_keys(&self, text: &str) {
        self.s.cmd("POST", &self.path("value"), Some(json!({"text": text})));
    }
}
