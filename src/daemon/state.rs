//! The daemon's shared state: every job (record + event hub), the queue (one running, the rest
//! in order), the running job's control handle, and the transitions the API asks for (submit,
//! pause, resume, abort, e-stop) and shutdown. Owns no HTTP (`api`) and no capture (`backend`);
//! the worker's side (taking jobs, applying engine events, recording outcomes) is `worker`.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use serde_json::{json, Value};
use tokio::sync::{watch, Notify};

use super::backend::{Backend, PlanSource, PrepareError, RunRequest};
use super::hub::Hub;
use super::jobs::{
    check_name, unix_now, JobDb, JobDbError, JobRecord, JobRequest, JobState, JobView,
};
use crate::engine::{JobControl, StoredCalibration};
use crate::operator::Remote;

/// How long an e-stop waits for the axes to come to rest before it answers.
const ESTOP_SETTLE: std::time::Duration = std::time::Duration::from_secs(1);

/// Why a request on the job table was refused.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("no job with id {0:?}")]
    NotFound(String),
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    BadRequest(String),
    #[error(transparent)]
    Prepare(#[from] PrepareError),
    #[error("the daemon is shutting down")]
    ShuttingDown,
    #[error(transparent)]
    Store(#[from] JobDbError),
}

pub(super) struct Entry {
    pub(super) rec: JobRecord,
    pub(super) hub: Arc<Hub>,
    /// The next attempt continues the run store.
    pub(super) resume: bool,
}

pub(super) struct Running {
    pub(super) seq: u64,
    pub(super) control: JobControl,
    /// Set by e-stop or a signal: the reason the job is interrupted rather than aborted.
    pub(super) stop_reason: Option<String>,
    /// The job's operator, which `continue` tells that the step is done.
    pub(super) operator: Remote,
}

#[derive(Default)]
pub(super) struct Jobs {
    pub(super) map: BTreeMap<u64, Entry>,
    pub(super) queue: VecDeque<u64>,
    pub(super) running: Option<Running>,
}

/// A job the worker should run now.
pub struct Ticket {
    pub seq: u64,
    pub req: RunRequest,
    pub control: JobControl,
}

/// The daemon's state, shared by the handlers and the worker.
pub struct App {
    pub backend: Arc<dyn Backend>,
    db: JobDb,
    runs_dir: PathBuf,
    jobs: Mutex<Jobs>,
    pub(super) wake: Notify,
    pub(super) shutdown: watch::Sender<bool>,
    status_cache: Mutex<Option<Value>>,
    started: Instant,
    info: Value,
}

/// The job's id as the API spells it.
fn parse_id(id: &str) -> Result<u64, JobError> {
    id.parse::<u64>().map_err(|_| JobError::NotFound(id.to_owned()))
}

impl App {
    /// Opens the state directory's job store; jobs that were queued, running or paused when the
    /// previous daemon died are marked `interrupted` (nothing runs until someone resumes them).
    pub fn open(
        state_dir: &Path,
        backend: Arc<dyn Backend>,
        info: Value,
    ) -> Result<Arc<Self>, JobError> {
        let runs_dir = state_dir.join("runs");
        let db = JobDb::open(&state_dir.join("jobs.db"))?;
        let mut jobs = Jobs::default();
        for mut rec in db.load_all()? {
            let run = runs_dir.join(format!("{}.gonio", rec.view.name));
            if let Some(done) = backend.measured(&run) {
                rec.view.done = done;
            }
            if !rec.view.state.is_final() {
                let was = rec.view.state;
                rec.view.state = JobState::Interrupted;
                rec.view.message = Some(format!("the daemon stopped while the job was {was}"));
                rec.view.updated_unix_s = unix_now();
                db.update(rec.seq, &rec.view)?;
                tracing::warn!(
                    job = rec.seq,
                    "job was {was} when the daemon stopped; now interrupted"
                );
            }
            let hub = Arc::new(Hub::new());
            hub.publish(&state_event(&rec.view), true);
            let resume = run.exists();
            jobs.map.insert(rec.seq, Entry { rec, hub, resume });
        }
        Ok(Arc::new(Self {
            backend,
            db,
            runs_dir,
            jobs: Mutex::new(jobs),
            wake: Notify::new(),
            shutdown: watch::channel(false).0,
            status_cache: Mutex::new(None),
            started: Instant::now(),
            info,
        }))
    }

    pub(super) fn lock(&self) -> std::sync::MutexGuard<'_, Jobs> {
        // Plain data; a panicked holder cannot leave it half-written in a way that matters more
        // than refusing every later request would.
        self.jobs.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The run file of an output name.
    pub fn run_path(&self, name: &str) -> PathBuf {
        self.runs_dir.join(format!("{name}.gonio"))
    }

    pub fn runs_dir(&self) -> &Path {
        &self.runs_dir
    }

    fn view_of(jobs: &Jobs, e: &Entry) -> JobView {
        let mut v = e.rec.view.clone();
        v.queue_position = jobs.queue.iter().position(|s| *s == e.rec.seq);
        v
    }

    /// Persists and publishes a state change of `seq` (the lock is held by the caller).
    pub(super) fn commit(&self, jobs: &mut Jobs, seq: u64) -> Result<JobView, JobError> {
        let view = {
            let e = jobs.map.get_mut(&seq).ok_or_else(|| JobError::NotFound(seq.to_string()))?;
            e.rec.view.updated_unix_s = unix_now();
            e.rec.view.clone()
        };
        if let Err(e) = self.db.update(seq, &view) {
            tracing::error!("{e}");
        }
        let e = &jobs.map[&seq];
        let v = Self::view_of(jobs, e);
        e.hub.publish(&state_event(&v), v.state.is_final());
        Ok(v)
    }

    /// Checks, plans and queues a job.
    pub async fn submit(self: &Arc<Self>, req: JobRequest) -> Result<JobView, JobError> {
        if *self.shutdown.borrow() {
            return Err(JobError::ShuttingDown);
        }
        check_name(&req.name).map_err(JobError::BadRequest)?;
        let source = match (req.plan, req.strategy) {
            (Some(p), None) => PlanSource::Plan(p),
            (None, Some(s)) => PlanSource::Strategy(s),
            (Some(_), Some(_)) => {
                return Err(JobError::BadRequest(
                    "give either `plan` or `strategy`, not both".into(),
                ))
            }
            (None, None) => {
                return Err(JobError::BadRequest(
                    "missing `plan` (a plan document) or `strategy`".into(),
                ))
            }
        };
        let calibration = match req.calibration {
            Some(c) => Some(self.stored_calibration(c).await?),
            None => None,
        };
        self.check_name_free(&req.name)?;
        let app = self.clone();
        let prepared = tokio::task::spawn_blocking(move || app.backend.prepare(&source))
            .await
            .map_err(|e| JobError::BadRequest(format!("planning failed: {e}")))??;
        let mut jobs = self.lock();
        self.check_name_free_locked(&jobs, &req.name)?;
        let seq = self.db.next_seq()?.max(jobs.map.keys().next_back().map_or(1, |s| s + 1));
        let now = unix_now();
        let view = JobView {
            id: seq.to_string(),
            label: req.label.unwrap_or_else(|| req.name.clone()),
            name: req.name,
            state: JobState::Queued,
            done: 0,
            total: prepared.total,
            estimate_rig_s: prepared.estimate_rig_s,
            rig_time_s: None,
            wall_time_s: None,
            message: None,
            attempts: 0,
            created_unix_s: now,
            updated_unix_s: now,
            queue_position: None,
            operator: None,
        };
        let rec = JobRecord { seq, view, plan: prepared.plan, calibration };
        self.db.insert(&rec)?;
        jobs.map.insert(seq, Entry { rec, hub: Arc::new(Hub::new()), resume: false });
        jobs.queue.push_back(seq);
        let v = self.commit(&mut jobs, seq)?;
        drop(jobs);
        self.wake.notify_one();
        Ok(v)
    }

    /// A job's `calibration` field (a path on this machine, or the file's JSON), read and
    /// checked against the rig; refused with the reason (422).
    async fn stored_calibration(
        self: &Arc<Self>,
        given: Value,
    ) -> Result<StoredCalibration, JobError> {
        let bad = |e: String| JobError::BadRequest(format!("`calibration`: {e}"));
        let app = self.clone();
        tokio::task::spawn_blocking(move || {
            let stored = match given {
                Value::String(path) => StoredCalibration::load(Path::new(&path)),
                v @ Value::Object(_) => StoredCalibration::from_value("inline".into(), v),
                other => {
                    return Err(bad(format!(
                        "expected a path on the daemon's machine or the calibration file's JSON, got {other}"
                    )))
                }
            }
            .map_err(|e| bad(e.to_string()))?;
            app.backend.check_calibration(&stored).map_err(bad)?;
            Ok(stored)
        })
        .await
        .map_err(|e| bad(e.to_string()))?
    }

    fn check_name_free(&self, name: &str) -> Result<(), JobError> {
        let jobs = self.lock();
        self.check_name_free_locked(&jobs, name)
    }

    fn check_name_free_locked(&self, jobs: &Jobs, name: &str) -> Result<(), JobError> {
        if let Some(e) = jobs.map.values().find(|e| e.rec.view.name == name) {
            return Err(JobError::Conflict(format!(
                "name {name:?} is taken by job {} ({}); choose another name or resume that job",
                e.rec.view.id, e.rec.view.state
            )));
        }
        if self.run_path(name).exists() {
            return Err(JobError::Conflict(format!("a run named {name:?} already exists")));
        }
        Ok(())
    }

    /// Every job, oldest first.
    pub fn list(&self) -> Vec<JobView> {
        let jobs = self.lock();
        jobs.map.values().map(|e| Self::view_of(&jobs, e)).collect()
    }

    pub fn get(&self, id: &str) -> Result<JobView, JobError> {
        let seq = parse_id(id)?;
        let jobs = self.lock();
        let e = jobs.map.get(&seq).ok_or_else(|| JobError::NotFound(id.to_owned()))?;
        Ok(Self::view_of(&jobs, e))
    }

    /// The job's event hub.
    pub fn hub(&self, id: &str) -> Result<Arc<Hub>, JobError> {
        let seq = parse_id(id)?;
        let jobs = self.lock();
        Ok(jobs.map.get(&seq).ok_or_else(|| JobError::NotFound(id.to_owned()))?.hub.clone())
    }

    fn running_control(&self, jobs: &Jobs, seq: u64) -> Option<JobControl> {
        jobs.running.as_ref().filter(|r| r.seq == seq).map(|r| r.control.clone())
    }

    /// Asks the running job to pause after the current pose.
    pub fn pause(&self, id: &str) -> Result<JobView, JobError> {
        let seq = parse_id(id)?;
        let jobs = self.lock();
        let e = jobs.map.get(&seq).ok_or_else(|| JobError::NotFound(id.to_owned()))?;
        match (self.running_control(&jobs, seq), e.rec.view.state) {
            (Some(c), JobState::Running | JobState::Paused) => c.pause(),
            (_, s) => return Err(JobError::Conflict(format!("job {id} is {s}, not running"))),
        }
        Ok(Self::view_of(&jobs, e))
    }

    /// Resumes a paused job, or queues an interrupted, aborted or failed one to continue from
    /// its run store.
    pub fn resume(&self, id: &str) -> Result<JobView, JobError> {
        if *self.shutdown.borrow() {
            return Err(JobError::ShuttingDown);
        }
        let seq = parse_id(id)?;
        let mut jobs = self.lock();
        let state =
            jobs.map.get(&seq).ok_or_else(|| JobError::NotFound(id.to_owned()))?.rec.view.state;
        if let (Some(c), JobState::Running | JobState::Paused) =
            (self.running_control(&jobs, seq), state)
        {
            c.resume();
            return Ok(Self::view_of(&jobs, &jobs.map[&seq]));
        }
        if !state.is_resumable() {
            return Err(JobError::Conflict(format!("job {id} is {state}; nothing to resume")));
        }
        let run = {
            let e = &jobs.map[&seq];
            self.run_path(&e.rec.view.name)
        };
        if let Some(e) = jobs.map.get_mut(&seq) {
            e.rec.view.state = JobState::Queued;
            e.rec.view.message = None;
            e.resume = run.exists();
        }
        jobs.queue.push_back(seq);
        let v = self.commit(&mut jobs, seq)?;
        drop(jobs);
        self.wake.notify_one();
        Ok(v)
    }

    /// Aborts a running or paused job (motion stopped, run resumable), or drops a queued one.
    pub fn abort(&self, id: &str) -> Result<JobView, JobError> {
        let seq = parse_id(id)?;
        let mut jobs = self.lock();
        let state =
            jobs.map.get(&seq).ok_or_else(|| JobError::NotFound(id.to_owned()))?.rec.view.state;
        match state {
            JobState::Running | JobState::Paused | JobState::WaitingForOperator => {
                if let Some(c) = self.running_control(&jobs, seq) {
                    c.abort();
                }
                Ok(Self::view_of(&jobs, &jobs.map[&seq]))
            }
            JobState::Queued => {
                jobs.queue.retain(|s| *s != seq);
                if let Some(e) = jobs.map.get_mut(&seq) {
                    e.rec.view.state = JobState::Aborted;
                    e.rec.view.message = Some("aborted before it started".into());
                }
                self.commit(&mut jobs, seq)
            }
            s => Err(JobError::Conflict(format!("job {id} is {s}; nothing to abort"))),
        }
    }

    /// Tells the job's operator that the step it waits for is done; refused (409) unless the
    /// job is `waiting_for_operator`.
    pub fn continue_job(&self, id: &str) -> Result<JobView, JobError> {
        let seq = parse_id(id)?;
        let jobs = self.lock();
        let e = jobs.map.get(&seq).ok_or_else(|| JobError::NotFound(id.to_owned()))?;
        let state = e.rec.view.state;
        if state != JobState::WaitingForOperator {
            return Err(JobError::Conflict(format!(
                "job {id} is {state}, not waiting_for_operator: there is no operator step to continue"
            )));
        }
        let running = jobs.running.as_ref().filter(|r| r.seq == seq);
        if running.is_none_or(|r| r.operator.proceed().is_err()) {
            return Err(JobError::Conflict(format!(
                "job {id}'s operator step was already continued (it is going on)"
            )));
        }
        Ok(Self::view_of(&jobs, e))
    }

    /// Stops all motion now: e-stops the running job and holds the queue (queued jobs become
    /// `interrupted`, so nothing starts moving after an e-stop); answers once the rig reads back
    /// still, with every axis's goal and present position.
    pub async fn estop(&self, reason: &str) -> Value {
        let (running, held) = {
            let mut jobs = self.lock();
            let running = jobs.running.as_mut().map(|r| {
                r.stop_reason = Some(reason.to_owned());
                r.control.estop();
                r.seq
            });
            let held: Vec<u64> = jobs.queue.drain(..).collect();
            for seq in &held {
                if let Some(e) = jobs.map.get_mut(seq) {
                    e.rec.view.state = JobState::Interrupted;
                    e.rec.view.message = Some(format!("{reason}: held before it started"));
                }
                let _ = self.commit(&mut jobs, *seq);
            }
            (running, held)
        };
        // Behind a running capture the rig thread cuts it first: the answer always comes
        // after the read-back.
        let motion = match self.backend.stop_motion(ESTOP_SETTLE).await {
            Ok(axes) => json!({"stopped": axes}),
            Err(e) => json!({"error": format!("stop failed: {e}")}),
        };
        json!({
            "stopped_job": running.map(|s| s.to_string()),
            "held_jobs": held.iter().map(u64::to_string).collect::<Vec<_>>(),
            "motion": motion,
        })
    }

    /// `GET /v1/status`: the daemon, the rig (live, or the last reading while a capture holds
    /// it), the current job and the queue length.
    pub async fn status(&self) -> Value {
        let (rig, stale, error) = match self.backend.status().await {
            Ok(Some(v)) => {
                *self.status_cache.lock().unwrap_or_else(|p| p.into_inner()) = Some(v.clone());
                (Some(v), false, None)
            }
            Ok(None) => {
                (self.status_cache.lock().unwrap_or_else(|p| p.into_inner()).clone(), true, None)
            }
            Err(e) => (None, false, Some(e)),
        };
        let jobs = self.lock();
        let current = jobs
            .running
            .as_ref()
            .and_then(|r| jobs.map.get(&r.seq))
            .map(|e| Self::view_of(&jobs, e));
        json!({
            "daemon": self.info,
            "uptime_s": self.started.elapsed().as_secs_f64(),
            "rig": rig,
            "rig_stale": stale,
            "rig_error": error,
            "job": current,
            "queued": jobs.queue.len(),
            "shutting_down": *self.shutdown.borrow(),
        })
    }

    /// Starts shutting down: no new jobs start; the running one is e-stopped (its run stays
    /// resumable) and recorded `interrupted` with `reason`.
    pub fn begin_shutdown(&self, reason: &str) {
        self.shutdown.send_replace(true);
        let mut jobs = self.lock();
        if let Some(r) = jobs.running.as_mut() {
            r.stop_reason = Some(reason.to_owned());
            r.control.estop();
        }
    }

    /// A receiver that turns true when the daemon starts shutting down.
    pub fn shutdown_signal(&self) -> watch::Receiver<bool> {
        self.shutdown.subscribe()
    }

    /// Records the running job as interrupted even though its capture has not returned (the
    /// exit deadline passed).
    pub fn interrupt_running_now(&self, reason: &str) {
        let mut jobs = self.lock();
        if let Some(r) = jobs.running.take() {
            if let Some(e) = jobs.map.get_mut(&r.seq) {
                e.rec.view.state = JobState::Interrupted;
                e.rec.view.message = Some(reason.to_owned());
            }
            let _ = self.commit(&mut jobs, r.seq);
        }
    }

    /// True when no capture is running.
    pub fn idle(&self) -> bool {
        self.lock().running.is_none()
    }
}

/// The daemon's own event: the job's record after a state change.
pub fn state_event(v: &JobView) -> Value {
    json!({"type": "state", "job": v})
}
