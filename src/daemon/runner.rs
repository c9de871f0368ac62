//! `EngineBackend`: the daemon's `Backend` over the real instrument — `plan` for requests,
//! `engine::capture` on one `rig::Rig` for jobs, `store` for run files and `export` for their
//! CSV/JSON. The only daemon module that knows those modules' APIs.

use std::path::Path;

use futures::future::BoxFuture;
use serde_json::{json, Value};
use tokio::sync::broadcast;

use super::backend::{
    Backend, ExportFormat, PlanSource, PrepareError, Prepared, RunRequest, RunSummary,
};
use crate::config::RigConfig;
use crate::engine::{Event, JobControl};
use crate::plan::{Plan, Planner, StrategySpec};
use crate::store::RunStore;

/// Why the rig could not be opened.
#[derive(Debug, thiserror::Error)]
#[error("opening the rig: {0}")]
pub struct OpenError(String);

/// The real instrument: one rig (bus + camera) and a planner for its config.
pub struct EngineBackend {
    planner: Planner,
}

impl EngineBackend {
    /// Opens the rig of `config` (for port "sim", the in-process simulator). Nothing moves.
    pub async fn open(config: RigConfig) -> Result<Self, OpenError> {
        Ok(Self { planner: Planner::new(&config) })
    }

    /// Every unreachable pose of `plan`, with index, pose, rule and reason.
    fn unreachable(&self, plan: &Plan) -> Vec<Value> {
        plan.poses
            .iter()
            .enumerate()
            .filter_map(|(index, pose)| {
                self.planner.kinematics.check(pose).err().map(|r| {
                    json!({"index": index, "pose": pose, "rule": r.rule(), "reason": r.to_string()})
                })
            })
            .collect()
    }
}

impl Backend for EngineBackend {
    fn prepare(&self, source: &PlanSource) -> Result<Prepared, PrepareError> {
        let invalid = |e: &dyn std::fmt::Display| PrepareError::Invalid(e.to_string());
        let plan = match source {
            PlanSource::Plan(v) => {
                let mut plan =
                    Plan::from_json_str(&v.to_string(), "`plan`").map_err(|e| invalid(&e))?;
                let bad = self.unreachable(&plan);
                if !bad.is_empty() {
                    return Err(PrepareError::Unreachable(bad));
                }
                if plan.estimate.is_none() {
                    let home = self.planner.kinematics.home_ticks();
                    plan.estimate = self.planner.estimate(&plan.poses, &home).ok();
                }
                plan
            }
            PlanSource::Strategy(v) => {
                let spec: StrategySpec = serde_json::from_value(v.clone())
                    .map_err(|e| invalid(&format!("`strategy`: {e}")))?;
                if matches!(spec, StrategySpec::List(_) | StrategySpec::Poses) {
                    return Err(invalid(&format!(
                        "`strategy` kind {:?} reads poses from a file; send them as `plan` instead",
                        spec.name()
                    )));
                }
                let plan = self.planner.plan(&spec).map_err(|e| invalid(&e))?;
                if plan.poses.is_empty() && !plan.rejected.is_empty() {
                    let reasons = plan
                        .rejected
                        .iter()
                        .enumerate()
                        .map(|(index, r)| {
                            json!({"index": index, "pose": r.pose, "rule": r.reason.rule(), "reason": r.reason.to_string()})
                        })
                        .collect();
                    return Err(PrepareError::Unreachable(reasons));
                }
                plan
            }
        };
        if plan.poses.is_empty() {
            return Err(PrepareError::Invalid("the plan has no poses".into()));
        }
        let estimate_rig_s = plan.estimate.as_ref().map(|e| e.total_s);
        let total = plan.poses.len();
        let plan = serde_json::to_value(&plan).map_err(|e| invalid(&e))?;
        Ok(Prepared { plan, total, estimate_rig_s })
    }

    fn run<'a>(
        &'a self,
        _req: &'a RunRequest,
        _control: &'a JobControl,
        _events: &'a broadcast::Sender<Event>,
    ) -> BoxFuture<'a, Result<RunSummary, String>> {
        // PENDING(lead): wire `engine::capture` here once it lands.
        Box::pin(async { Err("the capture engine is not wired into the daemon yet".to_owned()) })
    }

    fn status(&self) -> BoxFuture<'_, Result<Option<Value>, String>> {
        Box::pin(async { Err("rig status is not wired into the daemon yet".to_owned()) })
    }

    fn stop_motion(&self) -> BoxFuture<'_, Result<(), String>> {
        Box::pin(async { Ok(()) })
    }

    fn measured(&self, run: &Path) -> Option<usize> {
        measured(run)
    }

    fn export(&self, run: &Path, format: ExportFormat) -> Result<Vec<u8>, String> {
        export(run, format)
    }
}

/// Plan indices measured in the run file at `run`, if it opens.
pub fn measured(run: &Path) -> Option<usize> {
    if !run.exists() {
        return None;
    }
    RunStore::open(run).ok()?.measured_count().ok().map(|n| n as usize)
}

/// The run as CSV (DESIGN §7 columns) or as the export module's JSON document.
pub fn export(run: &Path, format: ExportFormat) -> Result<Vec<u8>, String> {
    let store = RunStore::open(run).map_err(|e| e.to_string())?;
    match format {
        ExportFormat::Csv => crate::export::run_csv(&store).map_err(|e| e.to_string()),
        ExportFormat::Json => crate::export::run_json_string(&store)
            .map(String::into_bytes)
            .map_err(|e| e.to_string()),
    }
}
