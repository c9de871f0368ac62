//! Job control: what the controller of a job has asked for (`Command`: run, pause, abort,
//! e-stop) and the cheap handle that asks it (`JobControl`, a watch channel). Below `rig` and
//! `engine`, which both honour it; owns no motion and no loop.

use serde::Serialize;
use tokio::sync::watch;

/// What the controller of a job has asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    Run,
    Pause,
    /// Finish nothing more: stop after the current transaction, motion stopped, run resumable.
    Abort,
    /// Stop all motion now (goal := present position on every axis), run resumable.
    EStop,
}

/// The handle that pauses, resumes, aborts or e-stops a running capture. Cheap to clone.
#[derive(Clone, Debug)]
pub struct JobControl {
    tx: watch::Sender<Command>,
}

impl Default for JobControl {
    fn default() -> Self {
        Self::new()
    }
}

impl JobControl {
    pub fn new() -> Self {
        Self { tx: watch::channel(Command::Run).0 }
    }
    pub fn pause(&self) {
        self.tx.send_if_modified(|c| {
            let change = *c == Command::Run;
            if change {
                *c = Command::Pause;
            }
            change
        });
    }
    pub fn resume(&self) {
        self.tx.send_if_modified(|c| {
            let change = *c == Command::Pause;
            if change {
                *c = Command::Run;
            }
            change
        });
    }
    pub fn abort(&self) {
        self.tx.send_replace(Command::Abort);
    }
    pub fn estop(&self) {
        self.tx.send_replace(Command::EStop);
    }
    pub fn current(&self) -> Command {
        *self.tx.borrow()
    }
    pub fn subscribe(&self) -> watch::Receiver<Command> {
        self.tx.subscribe()
    }
}
