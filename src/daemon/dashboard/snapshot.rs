//! The daemon-wide snapshot the dashboard lives on: every [`SNAPSHOT_EVERY`], while anyone
//! listens, one task builds `{"type": "snapshot", "status", "jobs", "frame"}` (what `GET
//! /v1/status` says — axes, light, bus counters, the running job —, the job list, the last
//! frame's number) and `GET /v1/events` streams it as server-sent events; one build serves
//! every open page. Owns the cadence and framing; per-job events stay the job's hub (`sse`).

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use futures::{Stream, StreamExt};
use serde_json::json;
use tokio::sync::watch;

use crate::daemon::state::App;

/// How often the snapshot is rebuilt while a page listens (wall time).
pub const SNAPSHOT_EVERY: Duration = Duration::from_millis(500);

/// The latest snapshot, shared by every `GET /v1/events` stream.
pub struct Snapshots {
    tx: watch::Sender<Arc<str>>,
}

/// The snapshot document now.
pub async fn build(app: &App) -> Arc<str> {
    let frame = app.backend.last_frame().map(|t| {
        let (width, height) = t.frame.dimensions();
        json!({"number": t.number, "width": width, "height": height, "max_dn": t.max_dn})
    });
    let doc = json!({
        "type": "snapshot",
        "status": app.status().await,
        "jobs": app.list(),
        "frame": frame,
    });
    Arc::from(doc.to_string())
}

impl Snapshots {
    /// Starts the task that rebuilds the snapshot while someone listens, until shutdown.
    pub fn start(app: Arc<App>) -> Arc<Self> {
        let (tx, _) = watch::channel(Arc::<str>::from("{}"));
        let me = Arc::new(Self { tx });
        let (task, mut shutdown) = (me.clone(), app.shutdown_signal());
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(SNAPSHOT_EVERY);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tokio::select! {
                    _ = tick.tick() => {}
                    _ = shutdown.wait_for(|s| *s) => break,
                }
                if task.tx.receiver_count() > 0 {
                    let snap = build(&app).await;
                    task.tx.send_replace(snap);
                }
            }
        });
        me
    }

    /// `GET /v1/events`: `first` (a fresh snapshot, [`build`]) at once, then each rebuilt one;
    /// ends when `shutdown` turns true.
    pub fn stream(
        &self,
        first: Arc<str>,
        mut shutdown: watch::Receiver<bool>,
    ) -> Sse<impl Stream<Item = Result<SseEvent, Infallible>>> {
        let rx = self.tx.subscribe();
        let frame = |s: &str| SseEvent::default().event("snapshot").data(s);
        let head = futures::stream::once(futures::future::ready(frame(&first)));
        let live = futures::stream::unfold(rx, move |mut rx| async move {
            rx.changed().await.ok()?;
            let s = rx.borrow_and_update().clone();
            Some((frame(&s), rx))
        });
        let stop = async move {
            let _ = shutdown.wait_for(|s| *s).await;
        };
        Sse::new(head.chain(live).take_until(stop).map(Ok)).keep_alive(KeepAlive::default())
    }
}
