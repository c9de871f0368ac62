//! The CLI's HTTP client for the daemon (ureq, blocking, no TLS: the daemon is on loopback or
//! a trusted network): one method per endpoint, bearer token on every request, the daemon's
//! JSON errors surfaced as `ClientError::Api`, and a reader of the server-sent event stream.
//! Owns no presentation (`cli::remote`) and no server logic (`daemon`).

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde_json::Value;

use crate::daemon::{JobRequest, JobView};

/// Default daemon URL.
pub const DEFAULT_URL: &str = "http://127.0.0.1:7878";

/// A failed call, in the user's words.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("cannot reach the daemon at {url}: {message} (is `gonio daemon` running?)")]
    Connect { url: String, message: String },
    #[error("the daemon answered {status}: {error}")]
    Api { status: u16, error: String, body: Value },
    #[error("unexpected answer from {url}: {message}")]
    Decode { url: String, message: String },
    #[error("token file {path}: {source}")]
    Token { path: PathBuf, source: std::io::Error },
    #[error("token file {path} is empty")]
    EmptyToken { path: PathBuf },
}

/// A connection to one daemon.
#[derive(Clone, Debug)]
pub struct Client {
    base: String,
    token: String,
    agent: ureq::Agent,
}

/// One server-sent event.
#[derive(Clone, Debug, PartialEq)]
pub struct SseEvent {
    pub id: Option<u64>,
    /// The `event:` name (the JSON's `type`).
    pub event: String,
    /// The `data:` payload, parsed.
    pub data: Value,
}

/// A blocking iterator over a job's events; ends when the daemon closes the stream.
pub struct EventStream {
    reader: BufReader<Box<dyn Read + Send>>,
    url: String,
}

impl Client {
    /// A client of the daemon at `base_url` (e.g. `http://127.0.0.1:7878`) with `token`.
    pub fn new(base_url: &str, token: &str) -> Self {
        let agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(Duration::from_secs(5)))
            .timeout_global(Some(Duration::from_secs(60)))
            .build()
            .new_agent();
        Self {
            base: base_url.trim_end_matches('/').to_owned(),
            token: token.trim().to_owned(),
            agent,
        }
    }

    /// A client whose token is read from `token_file`.
    pub fn with_token_file(base_url: &str, token_file: &Path) -> Result<Self, ClientError> {
        let text = std::fs::read_to_string(token_file)
            .map_err(|source| ClientError::Token { path: token_file.to_owned(), source })?;
        if text.trim().is_empty() {
            return Err(ClientError::EmptyToken { path: token_file.to_owned() });
        }
        Ok(Self::new(base_url, &text))
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn auth(&self) -> String {
        format!("Bearer {}", self.token)
    }

    fn connect_err(&self, url: &str, e: ureq::Error) -> ClientError {
        ClientError::Connect { url: url.to_owned(), message: e.to_string() }
    }

    /// Turns a response into its body text, or the daemon's error.
    fn finish(
        url: &str,
        resp: Result<ureq::http::Response<ureq::Body>, ureq::Error>,
    ) -> Result<Vec<u8>, ClientError> {
        let mut resp =
            resp.map_err(|e| ClientError::Connect { url: url.to_owned(), message: e.to_string() })?;
        let status = resp.status().as_u16();
        let bytes = resp
            .body_mut()
            .with_config()
            .limit(256 * 1024 * 1024)
            .read_to_vec()
            .map_err(|e| ClientError::Decode { url: url.to_owned(), message: e.to_string() })?;
        if (200..300).contains(&status) {
            return Ok(bytes);
        }
        let body: Value = serde_json::from_slice(&bytes)
            .unwrap_or_else(|_| Value::String(String::from_utf8_lossy(&bytes).into_owned()));
        let error = body
            .get("error")
            .and_then(Value::as_str)
            .map(str::to_owned)
            .unwrap_or_else(|| format!("HTTP {status}"));
        Err(ClientError::Api { status, error, body })
    }

    fn json<T: serde::de::DeserializeOwned>(url: &str, bytes: &[u8]) -> Result<T, ClientError> {
        serde_json::from_slice(bytes)
            .map_err(|e| ClientError::Decode { url: url.to_owned(), message: e.to_string() })
    }

    fn get_bytes(&self, path: &str) -> Result<Vec<u8>, ClientError> {
        let url = self.url(path);
        Self::finish(&url, self.agent.get(&url).header("Authorization", &self.auth()).call())
    }

    fn get_json<T: serde::de::DeserializeOwned>(&self, path: &str) -> Result<T, ClientError> {
        let url = self.url(path);
        Self::json(&url, &self.get_bytes(path)?)
    }

    fn post_json<T: serde::de::DeserializeOwned>(
        &self,
        path: &str,
        body: Option<&Value>,
    ) -> Result<T, ClientError> {
        let url = self.url(path);
        let req = self.agent.post(&url).header("Authorization", &self.auth());
        let resp = match body {
            Some(b) => {
                req.header("Content-Type", "application/json").send(b.to_string().as_bytes())
            }
            None => req.send_empty(),
        };
        Self::json(&url, &Self::finish(&url, resp)?)
    }

    /// `GET /v1/status`.
    pub fn status(&self) -> Result<Value, ClientError> {
        self.get_json("/v1/status")
    }

    /// `POST /v1/jobs`: queues a job, returns its record.
    pub fn submit(&self, req: &JobRequest) -> Result<JobView, ClientError> {
        let body = serde_json::to_value(req).map_err(|e| ClientError::Decode {
            url: self.url("/v1/jobs"),
            message: e.to_string(),
        })?;
        self.post_json("/v1/jobs", Some(&body))
    }

    /// `GET /v1/jobs`.
    pub fn jobs(&self) -> Result<Vec<JobView>, ClientError> {
        #[derive(serde::Deserialize)]
        struct List {
            jobs: Vec<JobView>,
        }
        Ok(self.get_json::<List>("/v1/jobs")?.jobs)
    }

    /// `GET /v1/jobs/{id}`.
    pub fn job(&self, id: &str) -> Result<JobView, ClientError> {
        self.get_json(&format!("/v1/jobs/{}", path_segment(id)))
    }

    /// `POST /v1/jobs/{id}/pause|resume|abort|continue`.
    pub fn control(&self, id: &str, verb: ControlVerb) -> Result<JobView, ClientError> {
        self.post_json(&format!("/v1/jobs/{}/{}", path_segment(id), verb.as_str()), None)
    }

    /// `POST /v1/estop`.
    pub fn estop(&self) -> Result<Value, ClientError> {
        self.post_json("/v1/estop", None)
    }

    /// `GET /v1/runs/{name}/export?format=csv|json`: the bytes.
    pub fn export(&self, run: &str, format: &str) -> Result<Vec<u8>, ClientError> {
        self.get_bytes(&format!(
            "/v1/runs/{}/export?format={}",
            path_segment(run),
            path_segment(format)
        ))
    }

    /// `GET /v1/jobs/{id}/events`: the job's events (replay, then live) until it is final.
    pub fn events(&self, id: &str) -> Result<EventStream, ClientError> {
        let url = self.url(&format!("/v1/jobs/{}/events", path_segment(id)));
        let resp = self
            .agent
            .get(&url)
            .header("Authorization", &self.auth())
            .header("Accept", "text/event-stream")
            .config()
            .timeout_global(None)
            .build()
            .call()
            .map_err(|e| self.connect_err(&url, e))?;
        if !resp.status().is_success() {
            Self::finish(&url, Ok(resp))?;
            return Err(ClientError::Decode { url, message: "no event stream".into() });
        }
        let reader: Box<dyn Read + Send> = Box::new(resp.into_body().into_reader());
        Ok(EventStream { reader: BufReader::new(reader), url })
    }
}

/// The job-control verbs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlVerb {
    Pause,
    Resume,
    Abort,
    /// The operator did the step the job waits for (`waiting_for_operator`).
    Continue,
}

impl ControlVerb {
    pub fn as_str(self) -> &'static str {
        match self {
            ControlVerb::Pause => "pause",
            ControlVerb::Resume => "resume",
            ControlVerb::Abort => "abort",
            ControlVerb::Continue => "continue",
        }
    }
}

/// Percent-encodes everything but unreserved characters, so an id cannot change the path.
fn path_segment(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-_.~".contains(&b) {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

impl Iterator for EventStream {
    type Item = Result<SseEvent, ClientError>;

    /// The next complete event (`data:` lines joined, comments skipped).
    fn next(&mut self) -> Option<Self::Item> {
        let mut id = None;
        let mut event = String::from("message");
        let mut data = String::new();
        let mut has_data = false;
        let mut line = String::new();
        loop {
            line.clear();
            match self.reader.read_line(&mut line) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(e) => {
                    return Some(Err(ClientError::Decode {
                        url: self.url.clone(),
                        message: e.to_string(),
                    }))
                }
            }
            let l = line.trim_end_matches(['\r', '\n']);
            if l.is_empty() {
                if !has_data {
                    continue;
                }
                return Some(match serde_json::from_str(&data) {
                    Ok(data) => Ok(SseEvent { id, event, data }),
                    Err(e) => Err(ClientError::Decode {
                        url: self.url.clone(),
                        message: format!("event data: {e}"),
                    }),
                });
            }
            if l.starts_with(':') {
                continue;
            }
            let (field, value) = l.split_once(':').unwrap_or((l, ""));
            let value = value.strip_prefix(' ').unwrap_or(value);
            match field {
                "id" => id = value.parse().ok(),
                "event" => event = value.to_owned(),
                "data" => {
                    if has_data {
                        data.push('\n');
                    }
                    data.push_str(value);
                    has_data = true;
                }
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sse_parser_joins_data_skips_comments_and_keeps_ids() {
        let text = ": keep-alive\n\nid: 3\nevent: progress\ndata: {\"a\":\ndata: 1}\n\n\
                    event: state\ndata: {\"b\":2}\n\n: trailing\n";
        let reader: Box<dyn Read + Send> = Box::new(std::io::Cursor::new(text.as_bytes().to_vec()));
        let s = EventStream { reader: BufReader::new(reader), url: "x".into() };
        let evs: Vec<SseEvent> = s.map(Result::unwrap).collect();
        assert_eq!(evs.len(), 2);
        assert_eq!(evs[0].id, Some(3));
        assert_eq!(evs[0].event, "progress");
        assert_eq!(evs[0].data["a"], 1);
        assert_eq!(evs[1].id, None);
        assert_eq!(evs[1].data["b"], 2);
    }

    #[test]
    fn ids_cannot_escape_their_path_segment() {
        assert_eq!(path_segment("12"), "12");
        assert_eq!(path_segment("../x?y"), "..%2Fx%3Fy");
    }
}
