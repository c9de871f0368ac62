//! Browser sessions for the dashboard (issue 17): one-time login links (`/login#<secret>`) that
//! a page exchanges once for an `HttpOnly; SameSite=Strict` session cookie, the sessions
//! themselves (bounded in number, expiring), and the one middleware that admits a request by
//! bearer token (the CLI) or by session — a cookie request that changes state must come from
//! the daemon's own origin. Owns no bearer-token file (`auth`) and no page (`dashboard`).

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Json;
use rand::TryRngCore;
use serde_json::json;
use subtle::ConstantTimeEq;

use super::api::ApiError;
use super::auth::{self, Token};

/// The session cookie's name.
pub const COOKIE: &str = "gonio_session";
/// How long a session (and an unused login link) lasts by default.
pub const DEFAULT_SESSION_TTL: Duration = Duration::from_secs(12 * 3600);
/// Most sessions held at once; a new one past it ends the oldest.
pub const MAX_SESSIONS: usize = 64;
/// Most unused login links held at once; a new one past it drops the oldest.
pub const MAX_LINKS: usize = 16;

/// A random secret: 32 bytes from the OS as 64 hex digits.
fn secret() -> Result<String, auth::TokenError> {
    let mut bytes = [0u8; 32];
    rand::rngs::OsRng
        .try_fill_bytes(&mut bytes)
        .map_err(|e| auth::TokenError::Random(e.to_string()))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

struct Held {
    secret: String,
    expires: Instant,
}

/// A bounded list of secrets, searched in constant time in their content (every entry is
/// compared, no early exit), oldest first.
#[derive(Default)]
struct Secrets(Vec<Held>);

impl Secrets {
    fn prune(&mut self, now: Instant) {
        self.0.retain(|h| h.expires > now);
    }

    fn add(&mut self, secret: String, expires: Instant, max: usize) {
        self.prune(Instant::now());
        while self.0.len() >= max {
            self.0.remove(0);
        }
        self.0.push(Held { secret, expires });
    }

    /// The index of `candidate`, if held and unexpired.
    fn find(&self, candidate: &str) -> Option<usize> {
        let now = Instant::now();
        let mut found = None;
        for (i, h) in self.0.iter().enumerate() {
            let eq = bool::from(h.secret.as_bytes().ct_eq(candidate.as_bytes()));
            if eq && h.expires > now {
                found = Some(i);
            }
        }
        found
    }
}

/// The daemon's login links and sessions.
pub struct Sessions {
    ttl: Duration,
    links: Mutex<Secrets>,
    sessions: Mutex<Secrets>,
}

fn lock(m: &Mutex<Secrets>) -> std::sync::MutexGuard<'_, Secrets> {
    // Plain data; a panicked holder leaves it usable.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Sessions {
    /// Sessions lasting `ttl` (login links too).
    pub fn new(ttl: Duration) -> Self {
        Self { ttl, links: Mutex::default(), sessions: Mutex::default() }
    }

    pub fn ttl(&self) -> Duration {
        self.ttl
    }

    /// A new one-time login secret (valid for the session lifetime or until used).
    pub fn mint_link(&self) -> Result<String, auth::TokenError> {
        let s = secret()?;
        lock(&self.links).add(s.clone(), Instant::now() + self.ttl, MAX_LINKS);
        Ok(s)
    }

    /// Spends the login secret and opens a session: its id, or `None` when the secret is
    /// unknown, used or expired.
    pub fn exchange(&self, link: &str) -> Option<String> {
        {
            let mut links = lock(&self.links);
            let i = links.find(link)?;
            links.0.remove(i);
        }
        let id = secret().ok()?;
        lock(&self.sessions).add(id.clone(), Instant::now() + self.ttl, MAX_SESSIONS);
        Some(id)
    }

    /// True when `id` is an open, unexpired session.
    pub fn check(&self, id: &str) -> bool {
        lock(&self.sessions).find(id).is_some()
    }

    /// Ends the session `id` (logging out); unknown ids are ignored.
    pub fn end(&self, id: &str) {
        let mut s = lock(&self.sessions);
        if let Some(i) = s.find(id) {
            s.0.remove(i);
        }
        s.prune(Instant::now());
    }
}

/// The origins the daemon's own pages have: those the operator named (`--dashboard-origin`,
/// e.g. `http://lab-pc:7878` for a tablet on the lab network; the first is the canonical
/// one), `http://<bound address>`, and on loopback the same port under `localhost`. Cookie
/// requests that change state must carry one of them.
#[derive(Clone, Debug)]
pub struct Origins(Vec<String>);

impl Origins {
    pub fn of(addr: SocketAddr, named: &[String]) -> Self {
        let mut v: Vec<String> = named.iter().map(|o| o.trim_end_matches('/').to_owned()).collect();
        v.push(format!("http://{addr}"));
        if addr.ip().is_loopback() {
            v.push(format!("http://localhost:{}", addr.port()));
        }
        Origins(v)
    }

    /// The first (canonical) origin, as login URLs use it.
    pub fn canonical(&self) -> &str {
        &self.0[0]
    }

    fn allows(&self, origin: &str) -> bool {
        self.0.iter().any(|o| o == origin)
    }

    /// The `Host` header names one of the origins (a page reached through another name, as in
    /// DNS rebinding, is refused).
    fn host_allowed(&self, host: &str) -> bool {
        self.0.iter().any(|o| o.strip_prefix("http://") == Some(host))
    }

    /// The login URL of a one-time secret.
    pub fn login_url(&self, link: &str) -> String {
        format!("{}/login#{link}", self.canonical())
    }
}

/// Everything that admits a request: the bearer token, the sessions, the own origins.
#[derive(Clone)]
pub struct Access {
    pub token: Token,
    pub sessions: Arc<Sessions>,
    pub origins: Origins,
}

/// The value of cookie `name` in the request's `Cookie` headers.
pub fn cookie<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.trim())
}

fn changes_state(m: &Method) -> bool {
    !matches!(*m, Method::GET | Method::HEAD | Method::OPTIONS)
}

/// Refuses a state-changing request whose `Origin` is missing or foreign (403).
fn check_origin(origins: &Origins, headers: &HeaderMap) -> Result<(), ApiError> {
    let origin = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok());
    match origin {
        Some(o) if origins.allows(o) => Ok(()),
        Some(o) => Err(ApiError::new(
            StatusCode::FORBIDDEN,
            format!(
                "cross-origin request refused: Origin {o:?} is not this daemon's ({})",
                origins.0.join(", ")
            ),
        )),
        None => Err(ApiError::new(
            StatusCode::FORBIDDEN,
            "a request that changes state with a session cookie must carry an Origin header",
        )),
    }
}

/// Middleware: admits a request with the bearer token, or with an open session whose `Host`
/// is the daemon's (and, if it changes state, whose `Origin` is too); else 401 (403 for a
/// foreign origin).
pub async fn require_access(State(a): State<Access>, req: Request, next: Next) -> Response {
    let headers = req.headers();
    if let Some(t) = auth::bearer(headers) {
        if a.token.matches(t) {
            return next.run(req).await;
        }
        return auth::unauthorized("wrong bearer token");
    }
    let Some(id) = cookie(headers, COOKIE) else {
        return auth::unauthorized(
            "missing `Authorization: Bearer <token>` header (the token is in the daemon's token \
             file) or session cookie (open the login link `gonio daemon` printed)",
        );
    };
    if !a.sessions.check(id) {
        return auth::unauthorized(
            "the session has expired or was logged out: open a new login link",
        );
    }
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("");
    if !a.origins.host_allowed(host) {
        return ApiError::new(
            StatusCode::FORBIDDEN,
            format!("request for host {host:?} refused: this daemon is {}", a.origins.canonical()),
        )
        .into_response();
    }
    if changes_state(req.method()) {
        if let Err(e) = check_origin(&a.origins, headers) {
            return e.into_response();
        }
    }
    next.run(req).await
}

fn session_cookie(id: &str, max_age_s: u64) -> HeaderValue {
    let v = format!("{COOKIE}={id}; HttpOnly; SameSite=Strict; Path=/; Max-Age={max_age_s}");
    HeaderValue::from_str(&v).unwrap_or_else(|_| HeaderValue::from_static("")) // ok: hex id
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoginBody {
    /// The login link's fragment.
    secret: String,
}

/// `POST /v1/session` `{"secret": "<the login link's fragment>"}`: spends the one-time secret
/// and sets the session cookie (201); 401 for an unknown, used or expired secret.
pub async fn login(
    State(a): State<Access>,
    headers: HeaderMap,
    body: Result<Json<LoginBody>, axum::extract::rejection::JsonRejection>,
) -> Result<Response, ApiError> {
    check_origin(&a.origins, &headers)?;
    let Json(b) = body.map_err(|r| {
        ApiError::new(r.status(), format!("login needs {{\"secret\": \"…\"}}: {}", r.body_text()))
    })?;
    let Some(id) = a.sessions.exchange(b.secret.trim()) else {
        return Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "this login link is unknown, already used or expired: use the one `gonio daemon` \
             printed, or make a new one with POST /v1/session/link",
        ));
    };
    let ttl = a.sessions.ttl().as_secs();
    let mut resp = (StatusCode::CREATED, Json(json!({"logged_in": true, "expires_in_s": ttl})))
        .into_response();
    resp.headers_mut().insert(header::SET_COOKIE, session_cookie(&id, ttl));
    Ok(resp)
}

/// `POST /v1/session/logout`: ends the request's session and clears the cookie.
pub async fn logout(State(a): State<Access>, headers: HeaderMap) -> Response {
    if let Some(id) = cookie(&headers, COOKIE) {
        a.sessions.end(id);
    }
    let mut resp = Json(json!({"logged_in": false})).into_response();
    resp.headers_mut().insert(header::SET_COOKIE, session_cookie("", 0));
    resp
}

/// `POST /v1/session/link`: a new one-time login URL (for another browser or a tablet).
pub async fn new_link(State(a): State<Access>) -> Result<Response, ApiError> {
    let link = a
        .sessions
        .mint_link()
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    let url = a.origins.login_url(&link);
    Ok((StatusCode::CREATED, Json(json!({"url": url}))).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_is_spent_once_and_opens_one_session_that_logout_ends() {
        let s = Sessions::new(Duration::from_secs(60));
        let link = s.mint_link().unwrap();
        assert_eq!(link.len(), 64);
        let id = s.exchange(&link).expect("a fresh link opens a session");
        assert!(s.exchange(&link).is_none(), "spent");
        assert!(s.check(&id));
        assert!(!s.check(&link), "a link is not a session");
        assert!(!s.check(&id[..63]) && !s.check(""));
        s.end(&id);
        assert!(!s.check(&id));
    }

    #[test]
    fn sessions_expire_and_are_bounded() {
        let s = Sessions::new(Duration::ZERO);
        let link = s.mint_link().unwrap();
        assert!(s.exchange(&link).is_none(), "an expired link opens nothing");
        let s = Sessions::new(Duration::from_secs(60));
        let ids: Vec<String> =
            (0..MAX_SESSIONS + 3).map(|_| s.exchange(&s.mint_link().unwrap()).unwrap()).collect();
        assert!(!s.check(&ids[0]) && !s.check(&ids[2]), "the oldest made room");
        assert!(ids[3..].iter().all(|id| s.check(id)));
        assert_eq!(lock(&s.sessions).0.len(), MAX_SESSIONS);
    }

    #[test]
    fn origins_and_cookies_parse() {
        let o = Origins::of("127.0.0.1:7878".parse().unwrap(), &[]);
        assert!(o.allows("http://127.0.0.1:7878") && o.allows("http://localhost:7878"));
        let lab = Origins::of("0.0.0.0:7878".parse().unwrap(), &["http://lab-pc:7878/".into()]);
        assert_eq!(lab.login_url("ab"), "http://lab-pc:7878/login#ab", "the named one first");
        assert!(lab.host_allowed("lab-pc:7878") && !lab.allows("http://localhost:7878"));
        assert!(!o.allows("http://evil.example") && !o.allows("http://127.0.0.1:7879"));
        assert!(o.host_allowed("localhost:7878") && !o.host_allowed("evil.example:7878"));
        assert_eq!(o.login_url("ab"), "http://127.0.0.1:7878/login#ab");
        let mut h = HeaderMap::new();
        h.insert(header::COOKIE, HeaderValue::from_static("a=1; gonio_session=xyz ; b=2"));
        assert_eq!(cookie(&h, COOKIE), Some("xyz"));
        assert_eq!(cookie(&h, "c"), None);
    }
}
