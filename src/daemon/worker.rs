//! The worker: takes queued jobs one at a time, runs each through the backend with a fresh
//! event channel, forwards its events into the job's record and hub, and records the outcome.
//! Owns the loop only; transitions are `state`, the capture is `backend`.

use std::sync::Arc;

use tokio::sync::broadcast;

use super::state::App;
use crate::engine::Event;

/// Engine → forwarder channel depth. The forwarder only copies into memory, so it keeps up;
/// if it ever lags, a warning event says how many events were skipped.
const ENGINE_CHANNEL: usize = 4096;

/// Runs jobs until the daemon shuts down (returns after the running job has ended).
pub async fn run(app: Arc<App>) {
    while let Some(ticket) = app.next_job().await {
        let (tx, rx) = broadcast::channel(ENGINE_CHANNEL);
        let forwarder = tokio::spawn(forward(app.clone(), ticket.seq, rx));
        let result = app.backend.run(&ticket.req, &ticket.control, &tx).await;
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
