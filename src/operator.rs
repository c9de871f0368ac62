//! Operator steps (DESIGN §6): the named things only a person (or the simulator's API) can do on
//! the rig — mount the white reference, put the sample back — and the operators that do them:
//! the terminal (prompt, Enter), the daemon's remote operator (`continue`) and the simulator.
//! Owns the steps and the operators; when to ask, and that nothing moves and the light is off
//! meanwhile, is the engine's.

use std::sync::{Arc, Mutex};

use futures::future::BoxFuture;
use serde::{Deserialize, Serialize};
use tokio::sync::Notify;

/// A step the engine asks an operator to perform.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Step {
    /// Replace the sample on the stage by the white reference.
    MountWhiteReference,
    /// Put the sample back in place of the white reference.
    MountSample,
}

impl Step {
    /// The step's snake_case name, as the API spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            Step::MountWhiteReference => "mount_white_reference",
            Step::MountSample => "mount_sample",
        }
    }

    /// What the person at the rig is asked to do.
    pub fn instruction(self) -> &'static str {
        match self {
            Step::MountWhiteReference => {
                "place the white reference on the stage, in place of the sample"
            }
            Step::MountSample => {
                "put the sample back on the stage, in place of the white reference"
            }
        }
    }
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A step being waited for, as the daemon's job view and events show it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Waiting {
    pub step: Step,
    pub instruction: String,
}

impl From<Step> for Waiting {
    fn from(step: Step) -> Self {
        Self { step, instruction: step.instruction().to_string() }
    }
}

/// Why an operator step could not be done.
#[derive(Debug, thiserror::Error)]
pub enum OperatorError {
    #[error(
        "operator step `{step}` ({}) needs a person at a terminal, and stdin is not a terminal; \
         run this command in a terminal, or give a stored calibration (`gonio calibrate`, \
         then --calibration FILE), or run the job on the daemon (`gonio continue JOB`)",
        .step.instruction()
    )]
    NotATerminal { step: Step },
    #[error("operator step `{step}` ({}): no operator is available: {why}", .step.instruction())]
    Unavailable { step: Step, why: String },
    #[error("operator step `{step}`: the operator gave up ({why})")]
    GaveUp { step: Step, why: String },
    #[error("operator step `{step}`: {why}")]
    Failed { step: Step, why: String },
}

/// Who performs the steps. The engine calls `ready` before anything moves (when a run will
/// need a step), then `perform` for each step and waits, with motion stopped and the light off;
/// an abort drops the `perform` future.
pub trait Operator: Send {
    /// Whether this operator can perform `step` at all (checked before anything moves).
    fn ready(&self, step: Step) -> Result<(), OperatorError>;
    /// Performs `step`; resolves once it is done.
    fn perform(&mut self, step: Step) -> BoxFuture<'_, Result<(), OperatorError>>;
    /// True when steps are done at once, with nobody waited for (the simulator): such an
    /// operator is also asked to undo a step after a failure.
    fn immediate(&self) -> bool {
        false
    }
}

/// The simulator's operator: mounts through its API (the white reference preset, then the
/// configured material), at once.
pub struct Simulator {
    sim: gonio_sim::SimRig,
    sample: String,
}

impl Simulator {
    /// Mounts the white reference and `sample` (a preset or material file) on `sim`.
    pub fn new(sim: gonio_sim::SimRig, sample: impl Into<String>) -> Self {
        Self { sim, sample: sample.into() }
    }
}

impl Operator for Simulator {
    fn ready(&self, _step: Step) -> Result<(), OperatorError> {
        Ok(())
    }
    fn perform(&mut self, step: Step) -> BoxFuture<'_, Result<(), OperatorError>> {
        let what = match step {
            Step::MountWhiteReference => crate::measure::white::WHITE_PRESET.to_string(),
            Step::MountSample => self.sample.clone(),
        };
        let r = self
            .sim
            .mount_resolved(&what)
            .map_err(|e| OperatorError::Failed { step, why: format!("mounting {what:?}: {e}") });
        Box::pin(async move { r })
    }
    fn immediate(&self) -> bool {
        true
    }
}

/// No operator: every step is refused with `why` (a rig without a simulator, given none).
pub struct Absent {
    pub why: String,
}

impl Operator for Absent {
    fn ready(&self, step: Step) -> Result<(), OperatorError> {
        Err(OperatorError::Unavailable { step, why: self.why.clone() })
    }
    fn perform(&mut self, step: Step) -> BoxFuture<'_, Result<(), OperatorError>> {
        let e = self.ready(step);
        Box::pin(async move { e })
    }
}

/// A person at the terminal: the instruction on stderr, Enter to go on. Ctrl-C is the
/// caller's (it aborts the job, which drops the wait). Refused when stdin is not a terminal.
pub struct Terminal;

impl Operator for Terminal {
    fn ready(&self, step: Step) -> Result<(), OperatorError> {
        use std::io::IsTerminal;
        if std::io::stdin().is_terminal() {
            Ok(())
        } else {
            Err(OperatorError::NotATerminal { step })
        }
    }
    fn perform(&mut self, step: Step) -> BoxFuture<'_, Result<(), OperatorError>> {
        Box::pin(async move {
            self.ready(step)?;
            eprintln!(
                "gonio: the light is off and nothing moves. Please {}, then press Enter \
                 (Ctrl-C aborts).",
                step.instruction()
            );
            let read = tokio::task::spawn_blocking(|| {
                let mut line = String::new();
                std::io::stdin().read_line(&mut line)
            })
            .await;
            match read {
                Ok(Ok(0)) => Err(OperatorError::GaveUp { step, why: "end of input".into() }),
                Ok(Ok(_)) => Ok(()),
                Ok(Err(e)) => {
                    Err(OperatorError::Failed { step, why: format!("reading Enter: {e}") })
                }
                Err(e) => Err(OperatorError::Failed { step, why: format!("reading Enter: {e}") }),
            }
        })
    }
}

/// The daemon's operator: a step waits until `proceed` (`POST /v1/jobs/{id}/continue`). Clones
/// share one state: the engine holds one, the daemon's job table another.
#[derive(Clone, Debug, Default)]
pub struct Remote {
    shared: Arc<RemoteShared>,
}

#[derive(Debug, Default)]
struct RemoteShared {
    waiting: Mutex<Option<Step>>,
    done: Notify,
}

/// `proceed` on a remote operator that is not waiting for a step.
#[derive(Debug, thiserror::Error)]
#[error("not waiting for the operator")]
pub struct NotWaiting;

impl Remote {
    pub fn new() -> Self {
        Self::default()
    }

    /// The step being waited for, if any.
    pub fn waiting(&self) -> Option<Step> {
        *self.lock()
    }

    /// Marks the step being waited for as done; refused when none is.
    pub fn proceed(&self) -> Result<Step, NotWaiting> {
        let step = self.lock().take().ok_or(NotWaiting)?;
        self.shared.done.notify_one();
        Ok(step)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<Step>> {
        self.shared.waiting.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Clears the waiting step when a wait ends, however it ends (done or dropped by an abort).
struct ClearOnDrop<'a>(&'a Remote);

impl Drop for ClearOnDrop<'_> {
    fn drop(&mut self) {
        *self.0.lock() = None;
    }
}

impl Operator for Remote {
    fn ready(&self, _step: Step) -> Result<(), OperatorError> {
        Ok(())
    }
    fn perform(&mut self, step: Step) -> BoxFuture<'_, Result<(), OperatorError>> {
        Box::pin(async move {
            *self.lock() = Some(step);
            let _clear = ClearOnDrop(self);
            loop {
                let notified = self.shared.done.notified();
                if self.lock().is_none() {
                    return Ok(());
                }
                notified.await;
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn remote_waits_for_proceed_and_refuses_it_when_not_waiting() {
        let mut op = Remote::new();
        let handle = op.clone();
        assert!(handle.proceed().is_err(), "nothing is waited for yet");
        let wait = tokio::spawn(async move { op.perform(Step::MountSample).await.is_ok() });
        while handle.waiting().is_none() {
            tokio::task::yield_now().await;
        }
        assert_eq!(handle.waiting(), Some(Step::MountSample));
        assert_eq!(handle.proceed().unwrap(), Step::MountSample);
        assert!(wait.await.unwrap());
        assert!(handle.proceed().is_err(), "the step is done");
    }

    #[tokio::test]
    async fn a_dropped_wait_is_no_longer_waiting() {
        let mut op = Remote::new();
        let handle = op.clone();
        {
            let fut = op.perform(Step::MountWhiteReference);
            let _ = tokio::time::timeout(std::time::Duration::from_millis(1), fut).await;
        }
        assert_eq!(handle.waiting(), None);
        assert!(handle.proceed().is_err());
    }
}
