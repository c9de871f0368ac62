//! One host connection to the bus over any byte stream (the in-process duplex, the pty
//! master): timestamps incoming bytes on the rig clock, applies the 1.5 ms byte-gap rule and
//! the adapter echo, decodes instructions with gonio-protocol, hands them to the bus and writes
//! the replies when their last byte would have arrived (on the pty: exactly then, never
//! before, at the line rate the client set). Owns the stream's task, not the devices.

use std::sync::Arc;

use gonio_protocol::{DecodeError, Decoder, Packet};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, DuplexStream, WriteHalf};
use tokio::sync::Mutex as AsyncMutex;

use crate::bus::Outgoing;
use crate::clock::ExactTimer;
use crate::pty::{BaudProbe, PtyMaster};
use crate::rig::Shared;

/// A gap longer than this between two bytes of one instruction makes the devices drop it.
pub const BYTE_GAP_S: f64 = 1.5e-3;

/// On a real-time link the simulator sees the host's bytes only when the OS schedules it, so
/// a gap is judged with this much (real) time of allowance on top of [`BYTE_GAP_S`]: a
/// loaded machine must not turn the simulator's own wake-up delay (or the tty layer's, which
/// may hand one write over in two pieces) into a dropped packet. Measured stalls on a loaded
/// 2-core machine reach ~20 ms; this is 5× that.
pub const REAL_TIME_GAP_ALLOWANCE_S: f64 = 100e-3;

/// What a byte stream tells the link about the line under it.
pub(crate) trait Line: AsyncRead + AsyncWrite + Send + Sized + 'static {
    /// The line's real-time facts, `None` in-process (rig time on tokio's clock). Called once,
    /// before the stream is split.
    fn real_time(&mut self) -> Option<RealTime> {
        None
    }
}

impl Line for DuplexStream {}

impl Line for PtyMaster {
    fn real_time(&mut self) -> Option<RealTime> {
        let timer = match ExactTimer::new() {
            Ok(t) => Some(t),
            Err(e) => {
                tracing::warn!("pty: no exact timer ({e}); replies keep tokio's 1 ms ticks");
                None
            }
        };
        let probe = self.baud_probe().ok();
        Some(RealTime { timer, probe })
    }
}

/// A real-time line: replies at exact times, the client's line rate.
pub(crate) struct RealTime {
    timer: Option<ExactTimer>,
    probe: Option<BaudProbe>,
}

/// Largest instruction the devices accept, wire bytes.
const MAX_PACKET: usize = 1024;

type Writer<S> = Arc<AsyncMutex<WriteHalf<S>>>;

/// Delivers a reply held back by a `late` fault (tokio's timer rounds up: never early).
async fn deliver<S: AsyncWrite>(
    shared: &Shared,
    wr: &Writer<S>,
    o: &Outgoing,
    exact: bool,
) -> bool {
    if exact {
        shared.clock.sleep_until(o.at).await;
    } else {
        shared.clock.sleep_until_about(o.at).await;
    }
    write(wr, &o.bytes).await
}

async fn write<S: AsyncWrite>(wr: &Writer<S>, bytes: &[u8]) -> bool {
    let mut w = wr.lock().await;
    w.write_all(bytes).await.is_ok() && w.flush().await.is_ok()
}

/// Writes in-line replies in time order, each when due; replies already due go out together
/// in one write (one wake-up of the host instead of one per device). With an exact timer a
/// reply is due at its time; without, one tokio timer tick before it.
async fn deliver_in_line<S: AsyncWrite>(
    shared: &Shared,
    wr: &Writer<S>,
    outs: &[Outgoing],
    mut timer: Option<&mut ExactTimer>,
) -> bool {
    let early = match timer {
        Some(_) => 0.0,
        None => crate::clock::TIMER_RESOLUTION_S * shared.clock.scale(),
    };
    let mut pending: Vec<u8> = Vec::new();
    for o in outs {
        if o.at - early > shared.clock.now() {
            if !pending.is_empty() && !write(wr, &pending).await {
                return false;
            }
            pending.clear();
            match timer.as_deref_mut() {
                Some(t) => {
                    if t.sleep_until(&shared.clock, o.at).await.is_err() {
                        shared.clock.sleep_until(o.at).await;
                    }
                }
                None => shared.clock.sleep_until_about(o.at).await,
            }
        }
        pending.extend_from_slice(&o.bytes);
    }
    pending.is_empty() || write(wr, &pending).await
}

/// Serves one host on `stream` until it closes or the rig shuts down.
pub(crate) async fn serve<S: Line>(shared: Arc<Shared>, mut stream: S) {
    let mut stop = shared.shutdown.subscribe();
    if *stop.borrow() {
        return;
    }
    let real = stream.real_time();
    let (mut timer, probe, gap_s) = match real {
        Some(r) => {
            (r.timer, r.probe, BYTE_GAP_S + REAL_TIME_GAP_ALLOWANCE_S * shared.clock.scale())
        }
        None => (None, None, BYTE_GAP_S),
    };
    let exact = probe.is_some() || timer.is_some();
    let (mut rd, wr) = tokio::io::split(stream);
    let wr: Writer<S> = Arc::new(AsyncMutex::new(wr));
    let mut dec = Decoder::<MAX_PACKET>::new();
    let mut buf = vec![0u8; 4096];
    // Wire end of the last received byte on the bus's timeline, and on the host's own (the
    // gap rule judges the host's sending, not when the line let the bytes through).
    let mut rx_end = f64::NEG_INFINITY;
    let mut host_end = f64::NEG_INFINITY;
    loop {
        let n = tokio::select! {
            r = rd.read(&mut buf) => match r {
                Ok(0) | Err(_) => break,
                Ok(n) => n,
            },
            _ = stop.changed() => break,
        };
        let arrival = shared.clock.now();
        let line_baud = probe.as_ref().and_then(BaudProbe::baud);
        let mut outs = {
            let mut st = shared.lock();
            let bus = &mut st.bus;
            if let Some(b) = line_baud {
                bus.set_line_baud(b);
            }
            let byte_s = bus.byte_time();
            if dec.is_mid_packet() && arrival - host_end > gap_s {
                dec.clear();
                bus.stats.gap_drops += 1;
            }
            let start = arrival.max(rx_end).max(bus.busy_until);
            rx_end = start + n as f64 * byte_s;
            host_end = arrival + n as f64 * byte_s;
            let mut outs = Vec::new();
            let mut instructions = 0u64;
            let mut input: &[u8] = &buf[..n];
            loop {
                let t_end = |rest: usize| start + (n - rest) as f64 * byte_s;
                match dec.feed(&mut input) {
                    None => break,
                    Some(Ok(Packet::Instruction(p))) => {
                        instructions += 1;
                        let t = t_end(input.len());
                        outs.extend(bus.instruction(&p, t));
                    }
                    // Status packets from another talker on the line: not for the devices.
                    Some(Ok(_)) => {}
                    Some(Err(DecodeError::Crc { id, .. })) => {
                        let t = t_end(input.len());
                        outs.extend(bus.crc_error(id, t));
                    }
                    Some(Err(_)) => bus.stats.bad_packets += 1,
                }
            }
            if bus.faults().echo {
                bus.stats.echoed += instructions;
                outs.insert(0, Outgoing { at: rx_end, bytes: buf[..n].to_vec(), late: false });
            }
            outs
        };
        outs.sort_by(|a, b| a.at.total_cmp(&b.at));
        let (late, in_line): (Vec<Outgoing>, Vec<Outgoing>) =
            outs.into_iter().partition(|o| o.late);
        for o in late {
            let (shared, wr) = (shared.clone(), wr.clone());
            tokio::spawn(async move {
                deliver(&shared, &wr, &o, exact).await;
            });
        }
        if !deliver_in_line(&shared, &wr, &in_line, timer.as_mut()).await {
            return;
        }
    }
}
