//! The bus time of a plan's estimate: what each transaction the engine makes costs on the
//! wire (bytes × 10 / baud + adapter latency + return delay per reply), per move, at bring-up
//! and for switching the light. Owns that model; adding it up is `estimate`'s.

use serde::{Deserialize, Serialize};

use crate::config::RigConfig;

/// One kind of bus transaction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusTransaction {
    pub name: String,
    /// How many: per move in `BusModel::per_move`, per run in `BusModel::bring_up`.
    #[serde(alias = "per_pose")]
    pub count: f64,
    /// Bytes of the instruction packet on the wire.
    pub tx_bytes: u32,
    /// Status packets that answer it (0: only its arrival at the servos is waited for).
    pub replies: u32,
    /// Bytes of each status packet.
    pub reply_bytes: u32,
}

/// Bus timing: a transaction takes (bytes × 10 / baud) + adapter latency + one return delay per
/// reply (DESIGN.md §6). Packet sizes per Protocol 2.0: Sync Write = 14 + 5n bytes, Sync Read =
/// 14 + n, Read = 14, Write of k bytes = 12 + k, Ping = 10; a status with k data bytes = 11 + k.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusModel {
    pub baud: u32,
    pub adapter_latency_s: f64,
    pub return_delay_s: f64,
    /// What a move costs beside the motion: the one poll that finds the servos still counts
    /// until they can have it at the latest (settling runs from then, over its replies).
    #[serde(alias = "transactions")]
    pub per_move: Vec<BusTransaction>,
    /// What a move waits beside its transactions, seconds: the first poll leaves as the
    /// travel, counted from the goals' arrival, ends (`rig::first_poll_s`: the goals' wire time
    /// less the poll's, and `rig::POLL_MARGIN`, after the travel); and the controller's timer
    /// wakes on its next tick (`rig::TIMER_TICK`): half a tick late on average for the poll,
    /// and for the end of the settle — counted from the poll's arrival, a fixed time after the
    /// tick it left on — the rest of that tick.
    #[serde(default)]
    pub per_move_wait_s: f64,
    /// Bringing the rig up: per axis ping, hardware error, mode, profile; the light; positions,
    /// goals := present, torque on.
    #[serde(default)]
    pub bring_up: Vec<BusTransaction>,
}

fn transaction(
    name: &str,
    count: f64,
    tx_bytes: u32,
    replies: u32,
    reply_bytes: u32,
) -> BusTransaction {
    BusTransaction { name: name.to_string(), count, tx_bytes, replies, reply_bytes }
}

impl BusModel {
    /// The engine's transactions on `config`'s bus.
    pub fn for_rig(config: &RigConfig) -> Self {
        let n = config.axes.len() as u32;
        let axes = f64::from(n);
        let t = transaction;
        let poll = t("poll (sync read moving..present) reaching the servos", 1.0, 14 + n, 0, 0);
        let mut model = BusModel {
            baud: config.bus.baud,
            adapter_latency_s: config.bus.adapter_latency_ms / 1000.0,
            return_delay_s: config.bus.return_delay_us / 1e6,
            per_move: vec![poll.clone()],
            per_move_wait_s: 0.0,
            bring_up: vec![
                t("ping servo", axes, 10, 1, 14),
                t("read hardware error status", axes, 14, 1, 12),
                t("read operating mode", axes, 14, 1, 12),
                t("write profile acceleration and velocity", 2.0 * axes, 16, 1, 11),
                t("ping light", 1.0, 10, 1, 14),
                t("write light intensity", 1.0, 14, 1, 11),
                t("sync read present position", 1.0, 14 + n, n, 15),
                t("sync write goal := present", 1.0, 14 + 5 * n, 0, 0),
                t("write torque enable", axes, 13, 1, 11),
            ],
        };
        let tick = crate::rig::TIMER_TICK.as_secs_f64();
        let timing = crate::rig::bus_timing(config);
        let lead = crate::rig::first_poll_s(&timing, n as usize, 0.0);
        let arrive = model.transaction_s(&poll);
        let settle_tick = (arrive / tick).ceil() * tick - arrive;
        model.per_move_wait_s = lead + 0.5 * tick + settle_tick;
        model
    }

    /// Seconds of one transaction of kind `t`.
    pub fn transaction_s(&self, t: &BusTransaction) -> f64 {
        let bytes = t.tx_bytes as f64 + t.replies as f64 * t.reply_bytes as f64;
        bytes * 10.0 / self.baud.max(1) as f64
            + self.adapter_latency_s
            + t.replies as f64 * self.return_delay_s
    }

    fn total_s(&self, list: &[BusTransaction]) -> f64 {
        list.iter().map(|t| t.count * self.transaction_s(t)).sum()
    }

    /// Bus seconds per move, and the waits beside them.
    pub fn per_move_s(&self) -> f64 {
        self.total_s(&self.per_move) + self.per_move_wait_s
    }

    /// Bus seconds of bringing the rig up.
    pub fn bring_up_s(&self) -> f64 {
        self.total_s(&self.bring_up)
    }

    /// Switching the light off: one Write of LED On.
    pub fn light_off_s(&self) -> f64 {
        self.transaction_s(&transaction("write light off", 1.0, 13, 1, 11))
    }

    /// Switching the light on: the Write, then Ready read every `poll_s` until `warm_up_s` has
    /// passed since the light got the Write (as `rig::light` does).
    pub fn light_on_s(&self, warm_up_s: f64, poll_s: f64) -> f64 {
        let write = transaction("write light on", 1.0, 13, 1, 11);
        let read = transaction("read ready", 1.0, 14, 1, 12);
        let arrive = |t: &BusTransaction| t.tx_bytes as f64 * 10.0 / self.baud.max(1) as f64;
        let on_since = arrive(&write) + self.adapter_latency_s;
        let (first, period) = (self.transaction_s(&write), self.transaction_s(&read) + poll_s);
        // Read k starts at first + k·period and samples Ready arrive(read) + latency later;
        // the first k whose sample is warm-up after `on_since` ends the wait.
        let sampled_0 = first + arrive(&read) + self.adapter_latency_s;
        let k = ((on_since + warm_up_s - sampled_0) / period.max(1e-9)).ceil().max(0.0);
        first + k * period + self.transaction_s(&read)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_on_waits_for_the_warm_up_on_the_poll_grid() {
        // Default bus: 1 Mbit/s, 1 ms latency, 0.5 ms return delay. Write 13 + 11 B → 1.74 ms,
        // the light has it at 0.13 + 1 = 1.13 ms; a Ready read 14 + 12 B → 1.76 ms, sampled
        // 1.14 ms after it starts. Read k starts at 1.74 + 6.76 k ms (read + 5 ms poll) and
        // samples at 2.88 + 6.76 k; Ready needs ≥ 51.13 ms: k = 8, done at 1.74 + 8 · 6.76
        // + 1.76 = 57.58 ms.
        let bus = BusModel::for_rig(&RigConfig::default_rig());
        let t = bus.light_on_s(0.05, 0.005);
        assert!((t - 0.05758).abs() < 1e-9, "{t}");
        // No warm-up: the first read finds it ready.
        assert!((bus.light_on_s(0.0, 0.005) - 0.0035).abs() < 1e-9);
    }
}
