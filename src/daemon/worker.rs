//! The worker: takes queued jobs one at a time, runs each through the backend with a fresh
//! event channel, forwards its events into the job's record and hub, and records the outcome —
//! the loop and the worker's side of `App` (next job, engine events, outcome). The API's side
//! of the job table is `state`; the capture is `backend`.

use std::sync::Arc;

use serde_json::json;
use tokio::sync::broadcast;

use super::backend::{Attempt, Outcome, RunRequest, RunSummary};
use super::jobs::JobState;
use super::state::{App, Running, Ticket};
use crate::engine::{Event, JobControl};
use crate::operator::{Remote, Waiting};

/// Engine → forwarder channel depth. The forwarder only copies into memory, so it keeps up;
/// if it ever lags, a warning event says how many events were skipped.
const ENGINE_CHANNEL: usize = 4096;

/// Runs jobs until the daemon shuts down (returns after the running job has ended).
pub async fn run(app: Arc<App>) {
    while let Some(ticket) = app.next_job().await {
        let (tx, rx) = broadcast::channel(ENGINE_CHANNEL);
        let forwarder = tokio::spawn(forward(app.clone(), ticket.seq, rx));
        let attempt = Attempt { req: &ticket.req, control: &ticket.control, events: &tx };
        let result = app.backend.run(attempt).await;
        drop(tx);
        // The forwarder ends when the channel is closed and drained.
        let _ = forwarder.await;
        if let Err(e) = &result {
            tracing::error!(job = ticket.seq, "capture failed: {e}");
        }
        app.finish(ticket.seq, result);
    }
}

async fn forward(app: Arc<App>, seq: u64, mut rx: broadcast::Receiver<Event>) {
    loop {
        match rx.recv().await {
            Ok(ev) => app.on_event(seq, &ev),
            Err(broadcast::error::RecvError::Lagged(n)) => app.on_event(
                seq,
                &Event::Warning { message: format!("{n} engine events were not recorded (lag)") },
            ),
            Err(broadcast::error::RecvError::Closed) => break,
        }
    }
}

impl App {
    /// Waits for the next queued job and marks it running; `None` once shutting down.
    pub async fn next_job(&self) -> Option<Ticket> {
        let mut shutdown = self.shutdown.subscribe();
        loop {
            if *shutdown.borrow_and_update() {
                return None;
            }
            {
                let mut jobs = self.lock();
                if let Some(seq) = jobs.queue.pop_front() {
                    let control = JobControl::new();
                    let operator = Remote::new();
                    let (name, label, plan, calibration, resume) = {
                        let e = jobs.map.get_mut(&seq)?;
                        e.rec.view.state = JobState::Running;
                        e.rec.view.attempts += 1;
                        e.rec.view.message = None;
                        e.rec.view.operator = None;
                        let r = e.resume;
                        e.resume = true;
                        let rec = &e.rec;
                        (
                            rec.view.name.clone(),
                            rec.view.label.clone(),
                            rec.plan.clone(),
                            rec.calibration.clone(),
                            r,
                        )
                    };
                    jobs.running = Some(Running {
                        seq,
                        control: control.clone(),
                        stop_reason: None,
                        operator: operator.clone(),
                    });
                    let _ = self.commit(&mut jobs, seq);
                    let out = self.run_path(&name);
                    let req = RunRequest { plan, out, label, resume, calibration, operator };
                    return Some(Ticket { seq, req, control });
                }
            }
            tokio::select! {
                _ = self.wake.notified() => {}
                _ = shutdown.changed() => {}
            }
        }
    }

    /// Applies an engine event of job `seq` to its record and publishes it.
    pub fn on_event(&self, seq: u64, event: &Event) {
        use Event as E;
        let value = serde_json::to_value(event).unwrap_or_else(
            |e| json!({"type": "warning", "message": format!("unserializable event: {e}")}),
        );
        let mut jobs = self.lock();
        let Some(e) = jobs.map.get_mut(&seq) else { return };
        e.hub.publish(&value, false);
        let v = &mut e.rec.view;
        let new_state = match event {
            E::Started { done, total, .. } => {
                (v.done, v.total) = (*done, *total);
                None
            }
            E::Progress { done, total, rig_time_s, wall_time_s, .. } => {
                (v.done, v.total) = (*done, *total);
                (v.rig_time_s, v.wall_time_s) = (Some(*rig_time_s), Some(*wall_time_s));
                None
            }
            E::Finished { done, total, rig_time_s, wall_time_s, .. } => {
                (v.done, v.total) = (*done, *total);
                (v.rig_time_s, v.wall_time_s) = (Some(*rig_time_s), Some(*wall_time_s));
                v.operator = None;
                None
            }
            E::WaitingForOperator { step, instruction } => {
                v.operator = Some(Waiting { step: *step, instruction: instruction.clone() });
                Some(JobState::WaitingForOperator)
            }
            E::OperatorDone { .. } => {
                v.operator = None;
                Some(JobState::Running)
            }
            E::Paused => Some(JobState::Paused),
            E::Resumed => Some(JobState::Running),
            _ => None,
        };
        if let Some(s) = new_state {
            if v.state != s && !v.state.is_final() {
                v.state = s;
                let _ = self.commit(&mut jobs, seq);
            }
        }
    }

    /// Records how a capture attempt ended and frees the rig for the next job.
    pub fn finish(&self, seq: u64, result: Result<RunSummary, String>) {
        let shutting_down = *self.shutdown.borrow();
        let mut jobs = self.lock();
        let stop_reason = jobs.running.take().filter(|r| r.seq == seq).and_then(|r| r.stop_reason);
        let Some(e) = jobs.map.get_mut(&seq) else { return };
        let v = &mut e.rec.view;
        v.operator = None;
        let (state, message) = match result {
            Ok(s) => {
                (v.done, v.total) = (s.done, s.total);
                (v.rig_time_s, v.wall_time_s) = (Some(s.rig_time_s), Some(s.wall_time_s));
                match s.outcome {
                    Outcome::Completed => (JobState::Completed, None),
                    Outcome::Aborted if stop_reason.is_none() => (JobState::Aborted, s.message),
                    Outcome::Failed => (JobState::Failed, s.message),
                    _ => (JobState::Interrupted, stop_reason.or(s.message)),
                }
            }
            Err(msg) => (JobState::Failed, Some(msg)),
        };
        let (state, message) =
            if shutting_down && state != JobState::Completed && state != JobState::Failed {
                (JobState::Interrupted, message.or(Some("the daemon was stopped".into())))
            } else {
                (state, message)
            };
        v.state = state;
        v.message = message;
        let _ = self.commit(&mut jobs, seq);
    }
}
