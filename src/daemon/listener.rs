//! The daemon's HTTP listener (issue 14): accepts connections and serves each with hyper's
//! HTTP/1 server under a header-read timeout (which also closes a keep-alive connection idle
//! that long), caps the connections served in full, and keeps a reserve past the cap that
//! serves only the e-stop and the status — the oldest reserved connection still waiting for its
//! request makes room for a new one, so idle connections cannot lock the e-stop out.
//! Owns sockets and connection lifetimes; routes and handlers are `api`.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::{Request, State};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Notify, OwnedSemaphorePermit, Semaphore};
use tokio::task::JoinSet;

/// Descriptors kept for everything but connections (job store, run files, the token, logs).
const FD_MARGIN: u64 = 32;
/// After a failed accept (e.g. no descriptor left) wait this long before the next.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(20);

/// How many connections are served, and how long a silent one is kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConnLimits {
    /// Connections served in full at once.
    pub max_connections: usize,
    /// Past the cap, connections that may reach only `POST /v1/estop` and `GET /v1/status`
    /// (one request each, then closed).
    pub reserved: usize,
    /// A connection that has not sent a complete request head this long after it opened or
    /// after its last response is closed (the idle timeout too).
    pub header_timeout: Duration,
}

impl ConnLimits {
    /// The limits shrunk to fit `nofile` descriptors (the process's soft limit) with
    /// [`FD_MARGIN`] to spare — past the descriptor limit nothing could be accepted, not even
    /// an e-stop. At least one of each.
    pub fn fit(self, nofile: Option<u64>) -> ConnLimits {
        let Some(n) = nofile else { return self };
        let room = n.saturating_sub(FD_MARGIN).max(2) as usize;
        if self.max_connections + self.reserved <= room {
            return self;
        }
        let reserved = (room / 4).clamp(1, self.reserved.max(1));
        let max_connections = room.saturating_sub(reserved).max(1);
        ConnLimits { max_connections, reserved, ..self }
    }
}

/// The process's soft limit of open descriptors (RLIMIT_NOFILE), if it has one.
pub fn nofile_limit() -> Option<u64> {
    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes one rlimit into the struct we own; no other memory is touched.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) };
    (rc == 0 && r.rlim_cur != libc::RLIM_INFINITY).then_some(r.rlim_cur)
}

/// A reserved connection: whether its request has arrived, and how to close it early.
#[derive(Default)]
struct Slot {
    busy: AtomicBool,
    evict: Notify,
}

type Slots = Arc<Mutex<VecDeque<Arc<Slot>>>>;

/// Accepts on `listener` until `shutdown` turns true, serving `full` on up to
/// `limits.max_connections` connections and `reserved` on up to `limits.reserved` more; then
/// asks every connection to finish its request and returns when all have closed.
pub async fn serve(
    listener: TcpListener,
    full: Router,
    reserved: Router,
    limits: ConnLimits,
    mut shutdown: watch::Receiver<bool>,
) -> std::io::Result<()> {
    let pool = Arc::new(Semaphore::new(limits.max_connections));
    let slots: Slots = Arc::default();
    let mut conns = JoinSet::new();
    let mut accept_failing = false;
    loop {
        let accepted = tokio::select! {
            _ = shutdown.wait_for(|s| *s) => break,
            Some(_) = conns.join_next(), if !conns.is_empty() => continue,
            r = listener.accept() => r,
        };
        let stream = match accepted {
            Ok((s, _)) => {
                accept_failing = false;
                s
            }
            Err(e) => {
                if !accept_failing {
                    tracing::warn!("accepting a connection: {e}");
                }
                accept_failing = true;
                tokio::time::sleep(ACCEPT_BACKOFF).await;
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        if let Ok(permit) = pool.clone().try_acquire_owned() {
            let svc = TowerToHyperService::new(full.clone());
            conns.spawn(full_conn(stream, svc, limits.header_timeout, shutdown.clone(), permit));
        } else if let Some(slot) = take_slot(&slots, limits.reserved) {
            let router = reserved.clone().layer(middleware::from_fn_with_state(slot.clone(), busy));
            let svc = TowerToHyperService::new(router);
            let (slots, timeout, closing) =
                (slots.clone(), limits.header_timeout, shutdown.clone());
            conns.spawn(async move {
                let evicted = slot.evict.notified();
                tokio::select! {
                    _ = connection(stream, svc, false, timeout, closing) => {}
                    _ = evicted => tracing::debug!("a reserved connection made room for a new one"),
                }
                lock(&slots).retain(|s| !Arc::ptr_eq(s, &slot));
            });
        } else {
            // Every reserved connection is serving an e-stop or a status: refuse (close).
            drop(stream);
        }
    }
    while conns.join_next().await.is_some() {}
    Ok(())
}

fn lock(slots: &Slots) -> std::sync::MutexGuard<'_, VecDeque<Arc<Slot>>> {
    slots.lock().unwrap_or_else(|p| p.into_inner())
}

/// A reserved slot for a new connection: a free one, or the oldest whose request has not
/// arrived, evicted. `None` when all are serving requests.
fn take_slot(slots: &Slots, reserved: usize) -> Option<Arc<Slot>> {
    let mut s = lock(slots);
    if s.len() >= reserved {
        let i = s.iter().position(|x| !x.busy.load(Ordering::SeqCst))?;
        if let Some(old) = s.remove(i) {
            old.evict.notify_one();
        }
    }
    let slot = Arc::new(Slot::default());
    s.push_back(slot.clone());
    Some(slot)
}

/// Middleware of reserved connections: the request has arrived, the slot is no longer idle.
async fn busy(State(slot): State<Arc<Slot>>, req: Request, next: Next) -> Response {
    slot.busy.store(true, Ordering::SeqCst);
    next.run(req).await
}

async fn full_conn(
    stream: TcpStream,
    svc: TowerToHyperService<Router>,
    header_timeout: Duration,
    shutdown: watch::Receiver<bool>,
    _permit: OwnedSemaphorePermit,
) {
    connection(stream, svc, true, header_timeout, shutdown).await;
}

/// Serves one connection until the client or the header timeout closes it; on shutdown lets
/// the request in progress finish first.
async fn connection(
    stream: TcpStream,
    svc: TowerToHyperService<Router>,
    keep_alive: bool,
    header_timeout: Duration,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut b = hyper::server::conn::http1::Builder::new();
    b.timer(TokioTimer::new()).header_read_timeout(header_timeout).keep_alive(keep_alive);
    let conn = b.serve_connection(TokioIo::new(stream), svc);
    tokio::pin!(conn);
    let closing = tokio::select! {
        r = conn.as_mut() => {
            if let Err(e) = r {
                tracing::debug!("connection closed: {e}");
            }
            false
        }
        r = shutdown.wait_for(|s| *s) => r.is_ok(),
    };
    if closing {
        conn.as_mut().graceful_shutdown();
        let _ = conn.await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_fit_the_descriptor_limit() {
        let l = ConnLimits {
            max_connections: 128,
            reserved: 16,
            header_timeout: Duration::from_secs(10),
        };
        assert_eq!(l.fit(None), l);
        assert_eq!(l.fit(Some(4096)), l);
        let f = l.fit(Some(100));
        assert_eq!((f.max_connections, f.reserved), (52, 16));
        assert!(f.max_connections + f.reserved + FD_MARGIN as usize <= 100);
        let tiny = l.fit(Some(10));
        assert!(tiny.max_connections >= 1 && tiny.reserved >= 1);
    }

    #[test]
    fn a_full_reserve_evicts_its_oldest_idle_connection_never_a_busy_one() {
        let slots: Slots = Arc::default();
        let a = take_slot(&slots, 2).unwrap();
        let b = take_slot(&slots, 2).unwrap();
        a.busy.store(true, Ordering::SeqCst);
        let c = take_slot(&slots, 2).unwrap();
        let held: Vec<_> = lock(&slots).iter().cloned().collect();
        assert!(Arc::ptr_eq(&held[0], &a) && Arc::ptr_eq(&held[1], &c), "b made room");
        c.busy.store(true, Ordering::SeqCst);
        assert!(take_slot(&slots, 2).is_none(), "all busy: refused");
        drop(b);
    }
}
