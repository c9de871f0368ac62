//! Opening a job's run file, consistent by construction: a new run is created atomically
//! (`RunStore::create_atomically`); a resumed one is opened with its own plan, refused when
//! the job's config differs in what the measurement depends on (light, camera, geometry,
//! sample) or the job brings another plan; either way the writer's lock is taken at once.
//! Owns no schema (store) and no loop (run).

use super::{CaptureJob, EngineError};
use crate::config::RigConfig;
use crate::plan::Plan;
use crate::pose::Pose;
use crate::rig::Rig;
use crate::store::{RunInfo, RunStore, StoreError};

/// Creates the run file, or opens it to resume (its own plan then wins, with the poses
/// adaptive passes appended), holding the run's writer lock.
pub(super) fn open_store(rig: &Rig, job: &CaptureJob) -> Result<(RunStore, Plan), EngineError> {
    if job.resume {
        let mut store = RunStore::open(&job.out)?;
        store.lock_for_writing()?;
        let origin = job.out.display().to_string();
        let stored = Plan::from_json_str(&store.plan_json()?, &origin)
            .map_err(|e| EngineError::Plan(e.to_string()))?;
        check_same_setup(&store, rig.config())?;
        check_same_plan(&store, &stored, &job.plan)?;
        let mut plan = stored;
        plan.poses = store.plan_poses()?;
        return Ok((store, plan));
    }
    let config_toml = toml::to_string(rig.config()).map_err(|e| EngineError::Io(e.to_string()))?;
    let info = RunInfo {
        material_label: job.label.clone(),
        config_toml,
        plan_json: job.plan.to_json(),
        plan_poses: job.plan.poses.clone(),
    };
    let mut store = RunStore::create_atomically(&job.out, &info)?;
    store.lock_for_writing()?;
    Ok((store, job.plan.clone()))
}

fn mismatch(store: &RunStore, what: String, hint: &str) -> EngineError {
    StoreError::ResumeMismatch { path: store.path().to_path_buf(), what, hint: hint.into() }.into()
}

const NEW_RUN: &str = "capture into a new run file (another --out) instead of resuming";

/// The config of a resumed run must measure as the stored one did.
fn check_same_setup(store: &RunStore, now: &RigConfig) -> Result<(), EngineError> {
    let text = store.info()?.config_toml;
    let stored: RigConfig = toml::from_str(&text).map_err(|e| {
        EngineError::Store(StoreError::Corrupt {
            path: store.path().to_path_buf(),
            reason: format!("stored config: {e}"),
        })
    })?;
    let differs = measurement_differences(&stored, now);
    if differs.is_empty() {
        return Ok(());
    }
    let what = format!(
        "the config differs from the one this run was captured with in {}",
        differs.join(", ")
    );
    Err(mismatch(store, what, &format!("restore the run's config or {NEW_RUN}")))
}

/// The parts of the config that the measured values depend on and that differ between
/// `stored` and `now`: `[light]`, `[camera]`, the geometry (per axis: coordinate, ticks per
/// degree, zero, sign, mode), `[sample]` (size, white albedo) and, on the simulated rig, the
/// mounted `[sim]` material and noise. Motion profiles, soft limits, retries, the bus and the
/// reachability rules may change (they decide how, not what, is measured).
fn measurement_differences(stored: &RigConfig, now: &RigConfig) -> Vec<String> {
    let mut out = Vec::new();
    if stored.light != now.light {
        out.push("[light]".to_string());
    }
    if stored.camera != now.camera {
        out.push("[camera]".to_string());
    }
    let geometry = |c: &RigConfig| {
        c.axes
            .iter()
            .map(|a| (a.coordinate, a.ticks_per_deg, a.zero_ticks, a.sign, a.mode))
            .collect::<Vec<_>>()
    };
    if geometry(stored) != geometry(now) {
        out.push(
            "the geometry ([[axis]] coordinate, ticks_per_deg, zero_ticks, sign, mode)".into(),
        );
    }
    if (stored.sample.size_mm, stored.sample.white_reference_albedo)
        != (now.sample.size_mm, now.sample.white_reference_albedo)
    {
        out.push("[sample] (size_mm, white_reference_albedo)".to_string());
    }
    let simulated = |c: &RigConfig| c.bus.port == "sim";
    if simulated(stored) && simulated(now) && stored.sim != now.sim {
        out.push("[sim] (the simulated sample and its noise)".to_string());
    }
    out
}

/// A resume that names a plan must name the run's own: its strategy and initial poses.
/// An empty job plan means "the run's own plan".
fn check_same_plan(store: &RunStore, stored: &Plan, given: &Plan) -> Result<(), EngineError> {
    if given.poses.is_empty() {
        return Ok(());
    }
    let initial: Vec<_> = store
        .plan_poses()?
        .into_iter()
        .zip(store.plan_passes()?)
        .filter(|(_, pass)| *pass == 0)
        .map(|(p, _)| p)
        .collect();
    let hint = format!("resume with the run's own plan (or no --plan), or {NEW_RUN}");
    if stored.strategy != given.strategy {
        let what = format!(
            "the run was planned with strategy {:?} and parameters {}, the given plan with {:?} and {}",
            stored.strategy.name(),
            serde_json::to_string(&stored.strategy).unwrap_or_default(),
            given.strategy.name(),
            serde_json::to_string(&given.strategy).unwrap_or_default()
        );
        return Err(mismatch(store, what, &hint));
    }
    if initial.len() != given.poses.len() {
        let what = format!(
            "the run's plan has {} poses, the given plan {}",
            initial.len(),
            given.poses.len()
        );
        return Err(mismatch(store, what, &hint));
    }
    // Equal to a billionth of a degree: a plan that went through JSON text may come back a
    // float ULP off (serde_json without `float_roundtrip`).
    let same = |a: &Pose, b: &Pose| {
        let (a, b) = (angles(a), angles(b));
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-9)
    };
    if let Some(k) = initial.iter().zip(&given.poses).position(|(a, b)| !same(a, b)) {
        let what = format!(
            "plan pose {k} differs: the run measures {:?}, the given plan {:?}",
            initial[k], given.poses[k]
        );
        return Err(mismatch(store, what, &hint));
    }
    Ok(())
}

fn angles(p: &Pose) -> [f64; 4] {
    [p.theta_i_deg, p.phi_i_deg, p.theta_o_deg, p.phi_o_deg]
}
