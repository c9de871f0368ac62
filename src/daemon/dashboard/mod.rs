//! The live dashboard (issue 17) the daemon serves at `/` on its own listener: the embedded
//! page (`assets`), the routes only the page needs — the daemon-wide snapshot stream
//! (`snapshot`), a job's plan and samples so far, the last frame (`frame`), a finished run's
//! downloads and charts (`runs`) — and which of them need a session. Owns no auth policy (`session`) and no job
//! logic (`state`); everything else the page reads or does is the ordinary `/v1` API.

pub mod assets;
pub mod frame;
pub mod runs;
pub mod snapshot;

use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{json, Value};

use super::api::ApiError;
use super::session::{self, Access};
use super::state::{App, JobError};
use crate::plan::Plan;
pub use snapshot::Snapshots;

/// What the dashboard's handlers share.
#[derive(Clone)]
pub struct Dash {
    pub app: Arc<App>,
    pub snapshots: Arc<Snapshots>,
    pub access: Access,
}

/// The routes anyone may reach: the page and its assets (no data in them) and the login.
pub fn public_routes(access: Access) -> Router {
    Router::new()
        .route("/", get(assets::page))
        .route("/login", get(assets::page))
        .route("/assets/{file}", get(assets::asset))
        .route("/v1/session", post(session::login))
        .with_state(access)
}

/// The routes that need the token or a session (the caller puts the access check on them).
pub fn authed_routes(d: Dash) -> Router {
    let sessions = Router::new()
        .route("/v1/session/logout", post(session::logout))
        .route("/v1/session/link", post(session::new_link))
        .with_state(d.access.clone());
    Router::new()
        .route("/v1/dashboard", get(runs::info))
        .route("/v1/events", get(events))
        .route("/v1/jobs/{id}/plan", get(plan))
        .route("/v1/jobs/{id}/samples", get(samples))
        .route("/v1/frame.png", get(frame::frame_png))
        .route("/v1/runs/{id}/download/{format}", get(runs::download))
        .route("/v1/runs/{id}/charts/{chart}", get(runs::chart))
        .with_state(d)
        .merge(sessions)
}

async fn events(State(d): State<Dash>) -> axum::response::Response {
    use axum::response::IntoResponse;
    let first = snapshot::build(&d.app).await;
    d.snapshots.stream(first, d.app.shutdown_signal()).into_response()
}

/// `GET /v1/jobs/{id}/plan`: the job's poses (nominal, plan order), the poses the planner
/// rejected with the reason in words, and the rig-time estimate.
async fn plan(State(d): State<Dash>, Path(id): Path<String>) -> Result<Json<Value>, ApiError> {
    let doc = d.app.plan_document(&id)?;
    let plan: Plan = serde_json::from_value(doc).map_err(|e| {
        ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, format!("job {id}'s stored plan: {e}"))
    })?;
    let rejected: Vec<Value> = plan
        .rejected
        .iter()
        .map(|r| json!({"pose": r.pose, "reason": r.reason.to_string()}))
        .collect();
    Ok(Json(json!({
        "poses": plan.poses,
        "rejected": rejected,
        "estimate_rig_s": plan.estimate.as_ref().map(|e| e.total_s),
    })))
}

/// `GET /v1/jobs/{id}/samples`: every sample the job's run holds so far (plan order), so a
/// page opened late draws what its event stream no longer replays; `[]` before the run exists.
async fn samples(State(d): State<Dash>, Path(id): Path<String>) -> Result<Json<Value>, ApiError> {
    let run = d.app.run_path(&d.app.get(&id)?.name);
    let read = tokio::task::spawn_blocking(move || {
        if !run.exists() {
            return Ok(Vec::new());
        }
        crate::store::RunStore::open(&run).and_then(|s| s.samples()).map_err(|e| e.to_string())
    });
    let internal = |e: String| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e);
    let list = read.await.map_err(|e| internal(e.to_string()))?.map_err(internal)?;
    Ok(Json(json!(list)))
}

impl App {
    /// The stored plan document of job `id`.
    pub fn plan_document(&self, id: &str) -> Result<Value, JobError> {
        let seq = id.parse::<u64>().map_err(|_| JobError::NotFound(id.to_owned()))?;
        let jobs = self.lock();
        let e = jobs.map.get(&seq).ok_or_else(|| JobError::NotFound(id.to_owned()))?;
        Ok(e.rec.plan.clone())
    }
}
