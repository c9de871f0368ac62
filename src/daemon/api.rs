//! The HTTP/JSON API (axum): routes, handlers and the mapping of every refusal to a status code
//! with a JSON body `{"error": "...", ...}` — bad JSON, unknown fields, unreachable plans,
//! unknown ids, oversized bodies, wrong methods and unknown paths are 4xx, never 500; the limits
//! of `Limits` answer 408 (slow body), 413 (body), 422 (label) and 429 (queue full).
//! Owns no job logic (`state`) and no auth policy beyond wiring `session::require_access` in.

use std::sync::Arc;

use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{header, HeaderMap, Method, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{middleware, Json, Router};
use serde_json::{json, Value};

use super::backend::{ExportFormat, PrepareError};
use super::dashboard::{self, Dash};
use super::jobs::{check_name, JobRequest};
use super::session::{require_access, Access};
use super::state::{App, JobError};
use super::Limits;

/// At most this many unreachable poses are listed in a 422 (the count says how many in all).
const MAX_REASONS: usize = 100;

/// A refused request: status and JSON body.
#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub body: Value,
}

impl ApiError {
    pub fn new(status: StatusCode, msg: impl Into<String>) -> Self {
        Self { status, body: json!({"error": msg.into()}) }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(self.body)).into_response()
    }
}

impl From<JobError> for ApiError {
    fn from(e: JobError) -> Self {
        let msg = e.to_string();
        match e {
            JobError::NotFound(_) => ApiError::new(StatusCode::NOT_FOUND, msg),
            JobError::Conflict(_) => ApiError::new(StatusCode::CONFLICT, msg),
            JobError::BadRequest(_) => ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, msg),
            JobError::Prepare(PrepareError::Invalid(m)) => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("invalid plan: {m}"))
            }
            JobError::Prepare(PrepareError::Unreachable(mut reasons)) => {
                let count = reasons.len();
                reasons.truncate(MAX_REASONS);
                ApiError {
                    status: StatusCode::UNPROCESSABLE_ENTITY,
                    body: json!({
                        "error": format!("unreachable plan: {msg}"),
                        "unreachable": reasons,
                        "unreachable_count": count,
                    }),
                }
            }
            JobError::ShuttingDown => ApiError::new(StatusCode::SERVICE_UNAVAILABLE, msg),
            JobError::Store(_) => ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, msg),
        }
    }
}

/// The request body could not become a `JobRequest`.
fn json_rejection(r: JsonRejection, limit: usize) -> ApiError {
    let status = r.status();
    let msg = match &r {
        JsonRejection::JsonSyntaxError(_) => format!("malformed JSON: {}", r.body_text()),
        JsonRejection::JsonDataError(_) => format!("invalid job request: {}", r.body_text()),
        JsonRejection::MissingJsonContentType(_) => {
            "the body must be JSON with `Content-Type: application/json`".to_owned()
        }
        _ if status == StatusCode::PAYLOAD_TOO_LARGE => {
            format!("request body is larger than the {limit}-byte limit")
        }
        _ => r.body_text(),
    };
    ApiError::new(status, msg)
}

#[derive(Clone)]
struct Ctx {
    app: Arc<App>,
    body_limit: usize,
    limits: Limits,
}

/// Largest body the public routes (the login) accept.
const PUBLIC_BODY_LIMIT: usize = 4096;

/// Builds the API router: the `/v1` API and the dashboard's own routes behind
/// `session::require_access` (the bearer token or a session), the page and the login without.
/// Every route, fallback and rejection answers JSON (the page and its assets aside).
pub fn router(dash: Dash, body_limit: usize, limits: Limits) -> Router {
    let ctx = Ctx { app: dash.app.clone(), body_limit, limits };
    let access = dash.access.clone();
    let authed = Router::new()
        .route("/v1/status", get(status))
        .route("/v1/jobs", get(list).post(submit))
        .route("/v1/jobs/{id}", get(job))
        .route("/v1/jobs/{id}/pause", post(pause))
        .route("/v1/jobs/{id}/resume", post(resume))
        .route("/v1/jobs/{id}/abort", post(abort))
        .route("/v1/jobs/{id}/continue", post(continue_job))
        .route("/v1/jobs/{id}/events", get(events))
        .route("/v1/estop", post(estop))
        .route("/v1/runs/{id}/export", get(export))
        .with_state(ctx)
        .merge(dashboard::authed_routes(dash))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed);
    let public =
        dashboard::public_routes(access.clone()).method_not_allowed_fallback(method_not_allowed);
    with_body_limits(public, PUBLIC_BODY_LIMIT, limits).merge(
        with_body_limits(authed, body_limit, limits)
            .layer(middleware::from_fn_with_state(access, require_access)),
    )
}

/// The body limits of `Limits` on `r`: 413 for a declared or actual body over `limit`, 408
/// for one that does not arrive in time.
fn with_body_limits(r: Router, limit: usize, limits: Limits) -> Router {
    r.layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state((limit, limits.body_timeout), read_body))
        .layer(middleware::from_fn_with_state(limit, reject_oversized))
}

/// The router of connections past the connection cap: the e-stop and the status (token or
/// session required); anything else is 503. Each such connection serves one request.
pub fn reserved_router(app: Arc<App>, access: Access, limits: Limits) -> Router {
    let ctx = Ctx { app, body_limit: 0, limits };
    Router::new()
        .route("/v1/status", get(status))
        .route("/v1/estop", post(estop))
        .fallback(at_capacity)
        .layer(DefaultBodyLimit::max(RESERVED_BODY_LIMIT))
        .layer(middleware::from_fn_with_state(
            (RESERVED_BODY_LIMIT, limits.body_timeout),
            read_body,
        ))
        .layer(middleware::from_fn_with_state(access, require_access))
        .with_state(ctx)
}

/// Bodies on a reserved connection (the e-stop takes none).
const RESERVED_BODY_LIMIT: usize = 4096;

async fn at_capacity(method: Method, uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        format!(
            "the daemon is at its connection limit: this connection serves only POST /v1/estop \
             and GET /v1/status, not {method} {}; retry when other connections have closed",
            uri.path()
        ),
    )
}

/// Middleware: reads the whole body within the body timeout (408 when it does not arrive: a
/// client that sends a head and then trickles cannot hold the connection and a handler) and
/// within the size limit (413), then hands the request on with the body in memory.
async fn read_body(
    State((limit, within)): State<(usize, std::time::Duration)>,
    req: axum::extract::Request,
    next: middleware::Next,
) -> Response {
    let (parts, body) = req.into_parts();
    let bytes = match tokio::time::timeout(within, axum::body::to_bytes(body, limit)).await {
        Ok(Ok(b)) => b,
        Ok(Err(_)) => {
            return ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("request body is larger than the {limit}-byte limit"),
            )
            .into_response()
        }
        Err(_) => {
            return ApiError::new(
                StatusCode::REQUEST_TIMEOUT,
                format!("the request body did not arrive within {} s", within.as_secs_f64()),
            )
            .into_response()
        }
    };
    next.run(axum::extract::Request::from_parts(parts, axum::body::Body::from(bytes))).await
}

/// Middleware: 413 before reading anything when `Content-Length` is over the limit (so a client
/// that sent `Expect: 100-continue` never has to send the body). Bodies without a length are
/// cut off by `DefaultBodyLimit` while they are read.
async fn reject_oversized(
    State(limit): State<usize>,
    req: axum::extract::Request,
    next: middleware::Next,
) -> Response {
    let declared = req
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    match declared {
        Some(n) if n > limit as u64 => ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("request body of {n} bytes is larger than the {limit}-byte limit"),
        )
        .into_response(),
        _ => next.run(req).await,
    }
}

/// Reads and ignores a request body the endpoint does not use, so the connection stays usable
/// for the client's next request (an unread body makes the server close it).
struct Drained;

impl<S: Send + Sync> axum::extract::FromRequest<S> for Drained {
    type Rejection = ApiError;

    async fn from_request(req: axum::extract::Request, state: &S) -> Result<Self, ApiError> {
        match axum::body::Bytes::from_request(req, state).await {
            Ok(_) => Ok(Drained),
            Err(r) => Err(ApiError::new(r.status(), r.body_text())),
        }
    }
}

async fn not_found(method: Method, uri: Uri) -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, format!("no such endpoint: {method} {}", uri.path()))
}

async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("{method} is not allowed on {}", uri.path()),
    )
}

async fn status(State(c): State<Ctx>) -> Json<Value> {
    Json(c.app.status().await)
}

async fn list(State(c): State<Ctx>) -> Json<Value> {
    Json(json!({"jobs": c.app.list()}))
}

async fn submit(
    State(c): State<Ctx>,
    body: Result<Json<JobRequest>, JsonRejection>,
) -> Result<Response, ApiError> {
    let Json(req) = body.map_err(|r| json_rejection(r, c.body_limit))?;
    check_limits(&c, &req)?;
    let view = c.app.submit(req).await?;
    let location = format!("/v1/jobs/{}", view.id);
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], Json(view)).into_response())
}

/// The label's length (422) and the queue's (429), before anything is planned or stored.
fn check_limits(c: &Ctx, req: &JobRequest) -> Result<(), ApiError> {
    let max = c.limits.max_label_bytes;
    if let Some(label) = req.label.as_deref().filter(|l| l.len() > max) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("`label` is {} bytes; at most {max} are accepted", label.len()),
        ));
    }
    let queued = c.app.list().iter().filter(|j| j.state == super::JobState::Queued).count();
    if queued >= c.limits.max_queued {
        return Err(ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            format!(
                "the queue is full ({queued} jobs waiting, at most {}); submit again when one \
                 has started",
                c.limits.max_queued
            ),
        ));
    }
    Ok(())
}

async fn job(State(c): State<Ctx>, Path(id): Path<String>) -> Result<Response, ApiError> {
    Ok(Json(c.app.get(&id)?).into_response())
}

async fn pause(
    State(c): State<Ctx>,
    Path(id): Path<String>,
    _body: Drained,
) -> Result<Response, ApiError> {
    Ok((StatusCode::ACCEPTED, Json(c.app.pause(&id)?)).into_response())
}

async fn resume(
    State(c): State<Ctx>,
    Path(id): Path<String>,
    _body: Drained,
) -> Result<Response, ApiError> {
    Ok((StatusCode::ACCEPTED, Json(c.app.resume(&id)?)).into_response())
}

async fn abort(
    State(c): State<Ctx>,
    Path(id): Path<String>,
    _body: Drained,
) -> Result<Response, ApiError> {
    Ok((StatusCode::ACCEPTED, Json(c.app.abort(&id)?)).into_response())
}

async fn continue_job(
    State(c): State<Ctx>,
    Path(id): Path<String>,
    _body: Drained,
) -> Result<Response, ApiError> {
    Ok((StatusCode::ACCEPTED, Json(c.app.continue_job(&id)?)).into_response())
}

async fn estop(State(c): State<Ctx>, _body: Drained) -> Json<Value> {
    Json(c.app.estop("e-stop").await)
}

async fn events(
    State(c): State<Ctx>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let hub = c.app.hub(&id)?;
    let after = headers
        .get("last-event-id")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or(0);
    Ok(super::sse::stream(&hub, after, c.app.shutdown_signal()).into_response())
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ExportQuery {
    format: ExportFormat,
}

async fn export(
    State(c): State<Ctx>,
    Path(id): Path<String>,
    query: Result<Query<ExportQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|r| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("export needs ?format=csv|json ({})", r.body_text()),
        )
    })?;
    let path = c.app.run_path(&id);
    if check_name(&id).is_err() || !path.exists() {
        return Err(ApiError::new(StatusCode::NOT_FOUND, format!("no run named {id:?}")));
    }
    let app = c.app.clone();
    let bytes = tokio::task::spawn_blocking(move || app.backend.export(&path, q.format))
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, format!("export: {e}")))?
        .map_err(|e| {
            ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, format!("export of {id:?}: {e}"))
        })?;
    Ok(([(header::CONTENT_TYPE, q.format.content_type())], bytes).into_response())
}
