//! One host connection to the bus over any byte stream (the in-process duplex, the pty
//! master): timestamps incoming bytes on the rig clock, applies the 1.5 ms byte-gap rule and
//! the adapter echo, decodes instructions with gonio-protocol, hands them to the bus and writes
//! the replies when their last byte would have arrived. Owns the stream's task, not the devices.

use std::sync::Arc;

use gonio_protocol::{DecodeError, Decoder, Packet};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, WriteHalf};
use tokio::sync::Mutex as AsyncMutex;

use crate::bus::Outgoing;
use crate::rig::Shared;

/// A gap longer than this between two bytes of one instruction makes the devices drop it.
pub const BYTE_GAP_S: f64 = 1.5e-3;

/// Largest instruction the devices accept, wire bytes.
const MAX_PACKET: usize = 1024;

type Writer<S> = Arc<AsyncMutex<WriteHalf<S>>>;

async fn deliver<S: AsyncWrite>(shared: &Shared, wr: &Writer<S>, o: &Outgoing) -> bool {
    shared.clock.sleep_until_about(o.at).await;
    write(wr, &o.bytes).await
}

async fn write<S: AsyncWrite>(wr: &Writer<S>, bytes: &[u8]) -> bool {
    let mut w = wr.lock().await;
    w.write_all(bytes).await.is_ok() && w.flush().await.is_ok()
}

/// Writes in-line replies in time order, each when due; replies already due go out together
/// in one write (one wake-up of the host instead of one per device).
async fn deliver_in_line<S: AsyncWrite>(
    shared: &Shared,
    wr: &Writer<S>,
    outs: &[Outgoing],
) -> bool {
    let mut pending: Vec<u8> = Vec::new();
    for o in outs {
        let due =
            o.at - crate::clock::TIMER_RESOLUTION_S * shared.clock.scale() <= shared.clock.now();
        if !due {
            if !pending.is_empty() && !write(wr, &pending).await {
                return false;
            }
            pending.clear();
            shared.clock.sleep_until_about(o.at).await;
        }
        pending.extend_from_slice(&o.bytes);
    }
    pending.is_empty() || write(wr, &pending).await
}

/// Serves one host on `stream` until it closes or the rig shuts down.
pub async fn serve<S>(shared: Arc<Shared>, stream: S)
where
    S: AsyncRead + AsyncWrite + Send + 'static,
{
    let mut stop = shared.shutdown.subscribe();
    if *stop.borrow() {
        return;
    }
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
        let mut outs = {
            let mut st = shared.lock();
            let bus = &mut st.bus;
            let byte_s = bus.byte_time();
            if dec.is_mid_packet() && arrival - host_end > BYTE_GAP_S {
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
                deliver(&shared, &wr, &o).await;
            });
        }
        if !deliver_in_line(&shared, &wr, &in_line).await {
            return;
        }
    }
}
