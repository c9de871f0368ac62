//! Bearer-token auth: the token file (32 random bytes as hex, created 0600 on first start) and
//! the middleware that answers 401 with a JSON error unless `Authorization: Bearer <token>`
//! matches, compared in constant time. Browser sessions are `session`; nothing else of the API.

use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use rand::TryRngCore;
use subtle::ConstantTimeEq;

/// The token the daemon accepts.
#[derive(Clone)]
pub struct Token(Arc<str>);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(…)")
    }
}

/// Token file problems, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    #[error("token file {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("token file {path} is empty")]
    Empty { path: PathBuf },
    #[error("no randomness for a new token: {0}")]
    Random(String),
}

impl Token {
    /// A token from its text (surrounding whitespace is not part of it).
    pub fn new(text: &str) -> Self {
        Token(Arc::from(text.trim()))
    }

    /// The token's text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// True when `candidate` is the token; constant time in the candidate's content.
    pub fn matches(&self, candidate: &str) -> bool {
        bool::from(self.0.as_bytes().ct_eq(candidate.as_bytes()))
    }

    /// Reads the token at `path`, or creates it there (mode 0600, 32 random bytes as hex) if the
    /// file does not exist. Warns when an existing file is readable by others.
    pub fn load_or_create(path: &Path) -> Result<Self, TokenError> {
        let io = |source| TokenError::Io { path: path.to_owned(), source };
        match std::fs::read_to_string(path) {
            Ok(text) => {
                if let Ok(meta) = std::fs::metadata(path) {
                    if meta.permissions().mode() & 0o077 != 0 {
                        tracing::warn!(
                            "token file {} is readable by group or others (mode {:o}); chmod 600 it",
                            path.display(),
                            meta.permissions().mode() & 0o777
                        );
                    }
                }
                let token = Token::new(&text);
                if token.0.is_empty() {
                    return Err(TokenError::Empty { path: path.to_owned() });
                }
                Ok(token)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let mut bytes = [0u8; 32];
                rand::rngs::OsRng
                    .try_fill_bytes(&mut bytes)
                    .map_err(|e| TokenError::Random(e.to_string()))?;
                let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(io)?;
                }
                let mut f = std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .mode(0o600)
                    .open(path)
                    .map_err(io)?;
                f.write_all(format!("{hex}\n").as_bytes()).map_err(io)?;
                f.sync_all().map_err(io)?;
                Ok(Token::new(&hex))
            }
            Err(e) => Err(io(e)),
        }
    }
}

/// Middleware: 401 unless the request carries the bearer token.
pub async fn require_token(State(token): State<Token>, req: Request, next: Next) -> Response {
    match bearer(req.headers()) {
        Some(t) if token.matches(t) => next.run(req).await,
        Some(_) => unauthorized("wrong bearer token"),
        None => unauthorized("missing `Authorization: Bearer <token>` header (the token is in the daemon's token file)"),
    }
}

/// The bearer token a request carries in `Authorization: Bearer <token>`, if any.
pub fn bearer(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer ").or_else(|| v.strip_prefix("bearer ")))
        .map(str::trim)
}

/// 401 with a JSON error and `WWW-Authenticate: Bearer`.
pub fn unauthorized(msg: &str) -> Response {
    let mut resp =
        (StatusCode::UNAUTHORIZED, axum::Json(serde_json::json!({"error": msg}))).into_response();
    resp.headers_mut().insert(
        header::WWW_AUTHENTICATE,
        header::HeaderValue::from_static("Bearer realm=\"gonio\""),
    );
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn created_token_is_64_hex_mode_0600_and_reloads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/token");
        let t = Token::load_or_create(&path).unwrap();
        assert_eq!(t.as_str().len(), 64);
        assert!(t.as_str().chars().all(|c| c.is_ascii_hexdigit()));
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        let again = Token::load_or_create(&path).unwrap();
        assert!(again.matches(t.as_str()));
        assert!(!again.matches(&t.as_str()[..63]));
        assert!(!again.matches(""));
        // A second daemon's token is different (random, not derived from the path).
        let other = Token::load_or_create(&dir.path().join("other")).unwrap();
        assert!(!other.matches(t.as_str()));
    }

    #[test]
    fn empty_token_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("token");
        std::fs::write(&path, "  \n").unwrap();
        let e = Token::load_or_create(&path).unwrap_err().to_string();
        assert!(e.contains("token") && e.contains("empty"), "{e}");
    }
}
