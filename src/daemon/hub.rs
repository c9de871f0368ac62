//! The per-job event hub: numbers every event of a job (the engine's and the daemon's `state`
//! events), keeps enough history that a late subscriber sees the current state, and fans live
//! events out to any number of subscribers. Owns no HTTP framing (`sse`).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use serde_json::Value;
use tokio::sync::broadcast;

/// How many recent events are replayed to a new subscriber (older ones: the run store).
pub const HISTORY: usize = 512;
/// Live-channel capacity per subscriber before it is told it lagged.
const LIVE_CAPACITY: usize = 1024;

/// One numbered event, already serialized.
#[derive(Debug)]
pub struct HubEvent {
    /// 1, 2, 3 … within the job (the SSE `id:`).
    pub seq: u64,
    /// The event's `type` (the SSE `event:` name).
    pub kind: String,
    /// The JSON document (the SSE `data:`).
    pub json: String,
    /// True when this is a `state` event whose job state is final: live streams end after it.
    pub closes: bool,
}

#[derive(Default)]
struct Inner {
    seq: u64,
    ring: VecDeque<Arc<HubEvent>>,
    /// Kept even after they leave the ring: the latest of each kind a subscriber must see.
    last_started: Option<Arc<HubEvent>>,
    last_calibrated: Option<Arc<HubEvent>>,
    last_progress: Option<Arc<HubEvent>>,
    last_state: Option<Arc<HubEvent>>,
}

/// History and live fan-out of one job's events.
pub struct Hub {
    inner: Mutex<Inner>,
    live: broadcast::Sender<Arc<HubEvent>>,
}

/// What a subscriber gets: the replay (in order), whether the job is already final, and the
/// live receiver positioned right after the replay (no gap, no duplicate).
pub struct Subscription {
    pub replay: Vec<Arc<HubEvent>>,
    pub already_final: bool,
    pub live: broadcast::Receiver<Arc<HubEvent>>,
}

impl Default for Hub {
    fn default() -> Self {
        Self::new()
    }
}

impl Hub {
    pub fn new() -> Self {
        Self { inner: Mutex::new(Inner::default()), live: broadcast::channel(LIVE_CAPACITY).0 }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // The history is plain data; a panic elsewhere cannot break it.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Numbers and publishes `event` (a JSON object with a `type`). `closes` marks a final
    /// job state. Returns the event's sequence number.
    pub fn publish(&self, event: &Value, closes: bool) -> u64 {
        let kind = event.get("type").and_then(Value::as_str).unwrap_or("message").to_owned();
        let mut inner = self.lock();
        inner.seq += 1;
        let ev = Arc::new(HubEvent { seq: inner.seq, kind, json: event.to_string(), closes });
        match ev.kind.as_str() {
            "started" => inner.last_started = Some(ev.clone()),
            "calibrated" => inner.last_calibrated = Some(ev.clone()),
            "progress" => inner.last_progress = Some(ev.clone()),
            "state" => inner.last_state = Some(ev.clone()),
            _ => {}
        }
        if inner.ring.len() == HISTORY {
            inner.ring.pop_front();
        }
        inner.ring.push_back(ev.clone());
        // Sent under the lock so a concurrent `subscribe` sees it either in the replay or live.
        let _ = self.live.send(ev); // no subscribers is fine
        inner.seq
    }

    /// The replay for a new subscriber and its live receiver. Events with `seq <= after`
    /// (an SSE `Last-Event-ID`) are left out of the replay.
    pub fn subscribe(&self, after: u64) -> Subscription {
        let inner = self.lock();
        let live = self.live.subscribe();
        let mut replay: Vec<Arc<HubEvent>> = inner.ring.iter().cloned().collect();
        let oldest = replay.first().map_or(u64::MAX, |e| e.seq);
        for pinned in
            [&inner.last_started, &inner.last_calibrated, &inner.last_progress, &inner.last_state]
                .into_iter()
                .flatten()
        {
            if pinned.seq < oldest {
                replay.push(pinned.clone());
            }
        }
        replay.sort_by_key(|e| e.seq);
        replay.retain(|e| e.seq > after);
        let already_final = inner.last_state.as_ref().is_some_and(|e| e.closes);
        Subscription { replay, already_final, live }
    }

    /// The sequence number of the latest event.
    pub fn last_seq(&self) -> u64 {
        self.lock().seq
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn late_subscriber_sees_pinned_state_after_history_rolls_over() {
        let hub = Hub::new();
        hub.publish(&json!({"type": "state", "job": {"state": "running"}}), false);
        hub.publish(&json!({"type": "started", "done": 0, "total": 9999}), false);
        for i in 0..(HISTORY + 10) {
            hub.publish(&json!({"type": "sample", "plan_index": i}), false);
        }
        hub.publish(&json!({"type": "progress", "done": 5}), false);
        let sub = hub.subscribe(0);
        assert!(!sub.already_final);
        // The two pinned events that fell out of the ring come first, in sequence order.
        assert_eq!(sub.replay[0].kind, "state");
        assert_eq!(sub.replay[1].kind, "started");
        assert_eq!(sub.replay.len(), HISTORY + 2);
        let seqs: Vec<u64> = sub.replay.iter().map(|e| e.seq).collect();
        assert!(seqs.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(*seqs.last().unwrap(), hub.last_seq());
    }

    #[test]
    fn live_follows_replay_without_gap_and_final_state_is_reported() {
        let hub = Hub::new();
        hub.publish(&json!({"type": "progress", "done": 1}), false);
        let mut sub = hub.subscribe(0);
        assert_eq!(sub.replay.len(), 1);
        hub.publish(&json!({"type": "state", "job": {"state": "completed"}}), true);
        let ev = sub.live.try_recv().unwrap();
        assert_eq!(ev.seq, 2);
        assert!(ev.closes);
        assert!(hub.subscribe(0).already_final);
        // Last-Event-ID skips what the client already has.
        assert_eq!(hub.subscribe(1).replay.len(), 1);
    }
}
