//! Bus timing (DESIGN.md §6): how long a transaction may take before it counts as a timeout —
//! bytes × 10 / baud each way, plus the USB adapter's latency, plus each replying device's
//! Return Delay Time — and the back-off between retries. Owns the arithmetic only.

use std::time::Duration;

/// Scheduling slack added to every timeout: tokio timers have 1 ms resolution and a reply
/// may be delivered up to 1 ms late by a loaded host; without slack a reply exactly on time
/// would race its own deadline.
pub const TIMEOUT_SLACK: Duration = Duration::from_millis(2);

/// The first retry's back-off; it doubles per attempt up to [`MAX_BACKOFF`].
pub const BASE_BACKOFF: Duration = Duration::from_millis(2);
/// Longest pause between attempts.
pub const MAX_BACKOFF: Duration = Duration::from_millis(64);

/// A status packet's wire size with `n` data bytes (header, ID, Length, INST, ERR, CRC),
/// ignoring stuffing.
pub const fn status_len(n: usize) -> usize {
    11 + n
}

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
        let baud = self.baud.max(1) as u128;
        Duration::from_nanos((bytes as u128 * 10 * 1_000_000_000).div_ceil(baud) as u64)
    }

    /// Timeout of a transaction that sends `tx_bytes` and expects `rx_bytes` back from
    /// `replies` devices: (tx + rx) × 10 / baud + adapter latency + replies × return delay
    /// + [`TIMEOUT_SLACK`]. Echoed instruction bytes arrive while the instruction is sent, so
    ///   they add no time.
    pub fn timeout(&self, tx_bytes: usize, rx_bytes: usize, replies: usize) -> Duration {
        self.wire_time(tx_bytes + rx_bytes)
            + self.adapter_latency
            + self.return_delay * replies as u32
            + TIMEOUT_SLACK
    }

    /// How long a broadcast Ping listens: every possible ID (0–252) replying with a 14-byte
    /// status after its return delay, plus latency and slack.
    pub fn broadcast_ping_window(&self) -> Duration {
        let per_device = self.wire_time(status_len(3)) + self.return_delay;
        self.wire_time(10) + per_device * 253 + self.adapter_latency + TIMEOUT_SLACK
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

    #[test]
    fn backoff_doubles_and_caps() {
        let t = BusTiming::default();
        let got: Vec<_> = (1..=8).map(|a| t.backoff(a).as_millis()).collect();
        assert_eq!(got, vec![2, 4, 8, 16, 32, 64, 64, 64]);
    }
}
