//! Bus timing (DESIGN.md §6): how long a transaction may take before it counts as a timeout —
//! bytes × 10 / baud each way (packet sizes from `gonio_protocol::length`), plus the USB
//! adapter's latency, plus each replying device's Return Delay Time, plus the transport's
//! scheduling slack — and the back-off between retries. Owns the arithmetic only.

use gonio_protocol::length::{ping_len, status_len, wire_time_ns};
use std::time::Duration;

/// Scheduling slack of the in-process transport: tokio timers have 1 ms resolution and a
/// reply may be delivered up to 1 ms late by a loaded host; without slack a reply exactly on
/// time would race its own deadline.
pub const TIMEOUT_SLACK: Duration = Duration::from_millis(2);

/// Scheduling slack of a real serial port: the reply crosses the kernel's tty layer, a reader
/// thread and the async runtime, each of which a loaded machine may delay. Measured on a
/// 2-core machine over `gonio sim`'s pty: p99 4 ms and max 12 ms at load 8; with three more
/// CPU hogs about 1 % of transactions took over 23 ms and 1 in 2,000 over 53 ms. 100 ms is an
/// order of magnitude above a loaded machine's usual delays, so a clean link makes no retries.
/// Only a lost reply waits this long (the ROBOTIS SDK waits 34 ms by default).
pub const SERIAL_SLACK: Duration = Duration::from_millis(100);

/// The first retry's back-off; it doubles per attempt up to [`MAX_BACKOFF`].
pub const BASE_BACKOFF: Duration = Duration::from_millis(2);
/// Longest pause between attempts.
pub const MAX_BACKOFF: Duration = Duration::from_millis(64);

/// Timing parameters of one bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BusTiming {
    /// Line rate in baud (10 bit times per byte: start, 8 data, stop).
    pub baud: u32,
    /// USB adapter latency (FTDI default 16 ms; 1 ms when tuned; ~0 for the simulator).
    pub adapter_latency: Duration,
    /// Each device's Return Delay Time (register 9 × 2 µs; 500 µs by default).
    pub return_delay: Duration,
    /// Extra attempts after a timeout or a corrupted reply.
    pub retries: u32,
}

impl Default for BusTiming {
    /// 1 Mbps, 1 ms adapter latency, the servos' default 500 µs return delay, 3 retries.
    fn default() -> Self {
        BusTiming {
            baud: 1_000_000,
            adapter_latency: Duration::from_millis(1),
            return_delay: Duration::from_micros(500),
            retries: 3,
        }
    }
}

impl BusTiming {
    /// Time `bytes` take on the wire: bytes × 10 / baud.
    pub fn wire_time(&self, bytes: usize) -> Duration {
        Duration::from_nanos(wire_time_ns(bytes, self.baud))
    }

    /// Timeout of a transaction that sends `tx_bytes` and expects `rx_bytes` back from
    /// `replies` devices, with the in-process [`TIMEOUT_SLACK`] (see [`BusTiming::timeout_with`]).
    pub fn timeout(&self, tx_bytes: usize, rx_bytes: usize, replies: usize) -> Duration {
        self.timeout_with(tx_bytes, rx_bytes, replies, TIMEOUT_SLACK)
    }

    /// (tx + rx) × 10 / baud + adapter latency + replies × return delay + `slack` (the
    /// transport's scheduling slack). Echoed instruction bytes arrive while the instruction is
    /// sent, so they add no time.
    pub fn timeout_with(&self, tx: usize, rx: usize, replies: usize, slack: Duration) -> Duration {
        self.wire_time(tx + rx) + self.adapter_latency + self.return_delay * replies as u32 + slack
    }

    /// How long a broadcast Ping listens: every possible ID (0–252) replying with a 14-byte
    /// status after its return delay, plus latency and `slack`.
    pub fn broadcast_ping_window(&self, slack: Duration) -> Duration {
        let per_device = self.wire_time(status_len(3)) + self.return_delay;
        self.wire_time(ping_len()) + per_device * 253 + self.adapter_latency + slack
    }

    /// Pause before attempt `attempt` (1 = first retry): 2 ms doubling, at most 64 ms.
    pub fn backoff(&self, attempt: u32) -> Duration {
        let shift = attempt.saturating_sub(1).min(16);
        (BASE_BACKOFF * (1u32 << shift)).min(MAX_BACKOFF)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeout_follows_the_formula() {
        let t = BusTiming {
            baud: 57_600,
            adapter_latency: Duration::from_millis(16),
            return_delay: Duration::from_micros(500),
            retries: 0,
        };
        // Read of 4 bytes: 14-byte instruction, 15-byte status.
        let bits = (14 + 15) * 10;
        let wire = Duration::from_nanos((bits as u64 * 1_000_000_000).div_ceil(57_600));
        let want = wire + Duration::from_millis(16) + Duration::from_micros(500) + TIMEOUT_SLACK;
        assert_eq!(t.timeout(14, 15, 1), want);
        assert_eq!(t.wire_time(1), Duration::from_nanos(173_612)); // 10 / 57600 s, rounded up
        assert_eq!(BusTiming::default().wire_time(100), Duration::from_millis(1));
    }

    /// A worked example on a real port: a Sync Read of Present Position (4 bytes) from three
    /// servos at 1 Mbaud through an FTDI adapter tuned to 1 ms, Return Delay Time 500 µs.
    /// Instruction 10 + 4 + 3 = 17 bytes, replies 3 × 15 = 45 bytes: 62 bytes × 10 µs = 620 µs,
    /// + 1 ms latency + 3 × 500 µs + 100 ms serial slack = 103.12 ms.
    #[test]
    fn sync_read_timeout_worked_example() {
        let t = BusTiming::default();
        let (tx, rx) = (gonio_protocol::length::sync_read_len(3), 3 * status_len(4));
        assert_eq!((tx, rx), (17, 45));
        assert_eq!(t.timeout_with(tx, rx, 3, SERIAL_SLACK), Duration::from_micros(103_120));
        // Broadcast Ping at 57 600 baud, RDT 500 µs: 10 bytes, then 253 × (14 bytes + 500 µs).
        let slow = BusTiming { baud: 57_600, ..t };
        let per = Duration::from_nanos(2_430_556) + Duration::from_micros(500);
        let want = Duration::from_nanos(1_736_112) + per * 253 + Duration::from_millis(1);
        assert_eq!(slow.broadcast_ping_window(Duration::ZERO), want);
    }

    #[test]
    fn backoff_doubles_and_caps() {
        let t = BusTiming::default();
        let got: Vec<_> = (1..=8).map(|a| t.backoff(a).as_millis()).collect();
        assert_eq!(got, vec![2, 4, 8, 16, 32, 64, 64, 64]);
    }
}
