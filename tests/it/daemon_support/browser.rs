//! A browser-like HTTP client of the dashboard without a browser: logs in with a one-time link
//! (as the page does: `POST /v1/session` with the daemon's `Origin`), then carries the session
//! cookie — and an `Origin`, right or forged — on requests and server-sent event streams.

use std::io::{BufRead, BufReader, Read};

use serde_json::{json, Value};

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder().http_status_as_error(false).build().new_agent()
}

/// A logged-in browser: the daemon's base URL and the session cookie (`gonio_session=…`).
#[derive(Clone, Debug)]
pub struct Browser {
    pub url: String,
    pub cookie: String,
}

/// The fragment of a login URL (`http://…/login#SECRET`).
pub fn secret_of(login_url: &str) -> &str {
    login_url.split_once("/login#").map(|(_, s)| s).expect("a login URL")
}

/// `POST /v1/session` with the login link's secret and `origin`: (status, Set-Cookie, body).
pub fn exchange(url: &str, secret: &str, origin: &str) -> (u16, Option<String>, Value) {
    let req = ureq::http::Request::builder()
        .method("POST")
        .uri(format!("{url}/v1/session"))
        .header("Content-Type", "application/json")
        .header("Origin", origin)
        .body(json!({"secret": secret}).to_string().into_bytes())
        .unwrap();
    let mut resp = agent().run(req).unwrap();
    let status = resp.status().as_u16();
    let cookie = resp.headers().get("set-cookie").and_then(|v| v.to_str().ok()).map(str::to_owned);
    let text = resp.body_mut().read_to_string().unwrap();
    (status, cookie, serde_json::from_str(&text).unwrap_or(Value::Null))
}

impl Browser {
    /// Logs in with `login_url` (must succeed).
    pub fn login(url: &str, login_url: &str) -> Browser {
        let (status, cookie, body) = exchange(url, secret_of(login_url), url);
        assert_eq!(status, 201, "login: {body}");
        let cookie = cookie.expect("a Set-Cookie header");
        let pair = cookie.split(';').next().unwrap().trim().to_owned();
        Browser { url: url.to_owned(), cookie: pair }
    }

    /// A request with the cookie and, when given, an `Origin`: (status, body bytes).
    pub fn request(&self, method: &str, path: &str, origin: Option<&str>) -> (u16, Vec<u8>) {
        let mut req = ureq::http::Request::builder()
            .method(method)
            .uri(format!("{}{path}", self.url))
            .header("Cookie", &self.cookie);
        if let Some(o) = origin {
            req = req.header("Origin", o);
        }
        let mut resp = agent().run(req.body(Vec::new()).unwrap()).unwrap();
        let status = resp.status().as_u16();
        let mut bytes = Vec::new();
        resp.body_mut().as_reader().read_to_end(&mut bytes).unwrap();
        (status, bytes)
    }

    /// [`Browser::request`] whose answer is JSON.
    pub fn json(&self, method: &str, path: &str, origin: Option<&str>) -> (u16, Value) {
        let (s, b) = self.request(method, path, origin);
        let v = serde_json::from_slice(&b).unwrap_or_else(|_| {
            panic!("{method} {path} → {s}: not JSON: {:?}", String::from_utf8_lossy(&b))
        });
        (s, v)
    }

    /// A POST from the daemon's own page (its `Origin`).
    pub fn post(&self, path: &str) -> (u16, Value) {
        self.json("POST", path, Some(&self.url.clone()))
    }

    /// Follows the event stream at `path`, calling `on_event(event, data)` until it returns
    /// false or the daemon ends the stream; returns the events seen.
    pub fn follow_sse(&self, path: &str, mut on_event: impl FnMut(&str, &Value) -> bool) -> usize {
        let req = ureq::http::Request::builder()
            .method("GET")
            .uri(format!("{}{path}", self.url))
            .header("Cookie", &self.cookie)
            .header("Accept", "text/event-stream")
            .body(Vec::new())
            .unwrap();
        let resp = agent().run(req).unwrap();
        assert_eq!(resp.status().as_u16(), 200, "GET {path}");
        let reader = BufReader::new(resp.into_body().into_reader());
        let (mut event, mut data, mut seen) = (String::new(), String::new(), 0);
        for line in reader.lines() {
            let Ok(line) = line else { break };
            if let Some(e) = line.strip_prefix("event:") {
                event = e.trim().to_owned();
            } else if let Some(d) = line.strip_prefix("data:") {
                data.push_str(d.trim_start());
            } else if line.is_empty() && !data.is_empty() {
                seen += 1;
                let v: Value = serde_json::from_str(&data).unwrap_or(Value::Null);
                if !on_event(&event, &v) {
                    break;
                }
                event.clear();
                data.clear();
            }
        }
        seen
    }
}

/// A new one-time login URL, asked for with the bearer token (as the CLI would).
pub fn mint_login_url(url: &str, token: &str) -> String {
    let (status, v) = super::raw(url, "POST", "/v1/session/link", Some(token), None);
    assert_eq!(status, 201, "{v}");
    v["url"].as_str().expect("a url").to_owned()
}
