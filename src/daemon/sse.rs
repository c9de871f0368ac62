//! Server-sent events for `GET /v1/jobs/{id}/events`: the hub's replay, then live events,
//! ending after the job reaches a final state (or when the daemon shuts down). Each event has
//! `id:` (its sequence number, so `Last-Event-ID` resumes), `event:` (its type) and `data:`
//! (its JSON). Owns only the framing; history is `hub`.

use std::convert::Infallible;

use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use futures::{Stream, StreamExt};
use tokio::sync::{broadcast, watch};

use super::hub::{Hub, HubEvent};

fn frame(ev: &HubEvent) -> SseEvent {
    SseEvent::default().id(ev.seq.to_string()).event(&ev.kind).data(&ev.json)
}

/// The event stream of `hub`, skipping events up to `after`.
pub fn stream(
    hub: &Hub,
    after: u64,
    mut shutdown: watch::Receiver<bool>,
) -> Sse<impl Stream<Item = Result<SseEvent, Infallible>>> {
    let sub = hub.subscribe(after);
    let replay = futures::stream::iter(sub.replay.iter().map(|e| frame(e)).collect::<Vec<_>>());
    let live_done = sub.already_final;
    let live = futures::stream::unfold((sub.live, live_done), |(mut rx, done)| async move {
        if done {
            return None;
        }
        match rx.recv().await {
            Ok(ev) => Some((frame(&ev), (rx, ev.closes))),
            Err(broadcast::error::RecvError::Lagged(n)) => {
                let data = serde_json::json!({"type": "lagged", "skipped": n}).to_string();
                Some((SseEvent::default().event("lagged").data(data), (rx, false)))
            }
            Err(broadcast::error::RecvError::Closed) => None,
        }
    });
    let stop = async move {
        // Ends the stream when the daemon starts shutting down (or its state goes away).
        let _ = shutdown.wait_for(|s| *s).await;
    };
    let events = replay.chain(live).take_until(stop).map(Ok);
    Sse::new(events).keep_alive(KeepAlive::default())
}
