//! The dashboard's page, embedded in the binary (`include_str!`: no CDN, no build step): one
//! HTML file for `/` and `/login`, its script and its style sheet, served with a strict
//! content-security policy. The files hold no data; everything live comes from the API.
//! Owns the embedding and the headers only; the page's behaviour is `assets/app.js`.

use axum::extract::Path;
use axum::http::{header, HeaderName, StatusCode};
use axum::response::{IntoResponse, Response};

use crate::daemon::api::ApiError;

/// `(name, media type, content)` of every embedded asset but the page.
pub const ASSETS: [(&str, &str, &str); 3] = [
    ("app.js", "text/javascript; charset=utf-8", include_str!("assets/app.js")),
    ("charts.js", "text/javascript; charset=utf-8", include_str!("assets/charts.js")),
    ("style.css", "text/css; charset=utf-8", include_str!("assets/style.css")),
];

/// The page itself.
pub const PAGE: &str = include_str!("assets/index.html");

/// Only the daemon's own scripts, styles, images and connections; no framing.
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' \
                   data:; connect-src 'self'; form-action 'self'; base-uri 'none'; \
                   frame-ancestors 'none'";

fn headers(media: &'static str) -> [(HeaderName, &'static str); 5] {
    [
        (header::CONTENT_TYPE, media),
        (header::CONTENT_SECURITY_POLICY, CSP),
        (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        (header::REFERRER_POLICY, "no-referrer"),
        (header::CACHE_CONTROL, "no-cache"),
    ]
}

/// `GET /` and `GET /login`.
pub async fn page() -> Response {
    (headers("text/html; charset=utf-8"), PAGE).into_response()
}

/// `GET /assets/{file}`.
pub async fn asset(Path(file): Path<String>) -> Response {
    match ASSETS.iter().find(|a| a.0 == file) {
        Some(&(_, media, body)) => (headers(media), body).into_response(),
        None => ApiError::new(StatusCode::NOT_FOUND, format!("no dashboard asset {file:?}"))
            .into_response(),
    }
}
