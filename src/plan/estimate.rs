//! The rig-time estimate of a plan: moves (slowest axis's trapezoid), settling, the expected
//! exposure bracket per pose, camera overhead and bus transactions — every component and every
//! model parameter kept, so the estimate can be inspected and tuned against the engine.
//! The motion-limited lower bound of DESIGN.md §8 is travel + settle + exposure.

use serde::{Deserialize, Serialize};

use crate::config::RigConfig;

/// What a pose's exposure bracket costs (DESIGN.md §5): `frames_per_pose` frames of
/// `mean_exposure_s` each, plus `frame_overhead_s` of camera time per frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExposureModel {
    /// Mean number of frames in a pose's bracket (≥ 2 valid frames are kept).
    pub frames_per_pose: f64,
    /// Mean exposure time of one frame, seconds.
    pub mean_exposure_s: f64,
    /// Trigger, readout and transfer per frame, seconds (not part of the lower bound).
    pub frame_overhead_s: f64,
}

impl Default for ExposureModel {
    fn default() -> Self {
        ExposureModel { frames_per_pose: 3.0, mean_exposure_s: 0.02, frame_overhead_s: 0.0 }
    }
}

/// One kind of bus transaction the engine makes per pose outside the motion itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusTransaction {
    pub name: String,
    /// Transactions of this kind per pose.
    pub per_pose: f64,
    /// Bytes of the instruction packet on the wire.
    pub tx_bytes: u32,
    /// Status packets that answer it.
    pub replies: u32,
    /// Bytes of each status packet.
    pub reply_bytes: u32,
}

/// Bus timing: a transaction takes (bytes × 10 / baud) + adapter latency + one return delay per
/// reply (DESIGN.md §6). Transactions made while the axes move (polling) overlap the motion and
/// are not counted; `transactions` lists the rest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusModel {
    pub baud: u32,
    pub adapter_latency_s: f64,
    pub return_delay_s: f64,
    pub transactions: Vec<BusTransaction>,
}

impl BusModel {
    /// The engine's per-pose transactions on `config`'s bus (packet sizes per Protocol 2.0:
    /// Sync Write = 14 + 5n bytes, Sync Read = 14 + n, Write of one byte = 13, a status with k
    /// data bytes = 11 + k).
    pub fn for_rig(config: &RigConfig) -> Self {
        let n = config.axes.len() as u32;
        let t = |name: &str, per_pose, tx_bytes, replies, reply_bytes| BusTransaction {
            name: name.to_string(),
            per_pose,
            tx_bytes,
            replies,
            reply_bytes,
        };
        BusModel {
            baud: config.bus.baud,
            adapter_latency_s: config.bus.adapter_latency_ms / 1000.0,
            return_delay_s: config.bus.return_delay_us / 1e6,
            transactions: vec![
                t("sync write goal position", 1.0, 14 + 5 * n, 0, 0),
                t("sync read moving (final poll)", 1.0, 14 + n, n, 12),
                t("sync read present position", 1.0, 14 + n, n, 15),
                t("write light on/off", 2.0, 13, 1, 11),
            ],
        }
    }

    /// Seconds of one transaction of kind `t`.
    pub fn transaction_s(&self, t: &BusTransaction) -> f64 {
        let bytes = t.tx_bytes as f64 + t.replies as f64 * t.reply_bytes as f64;
        bytes * 10.0 / self.baud.max(1) as f64
            + self.adapter_latency_s
            + t.replies as f64 * self.return_delay_s
    }

    /// Bus seconds per pose.
    pub fn per_pose_s(&self) -> f64 {
        self.transactions.iter().map(|t| t.per_pose * self.transaction_s(t)).sum()
    }
}

/// The estimate stored in a plan; all times in seconds of rig time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    /// Poses measured.
    pub poses: usize,
    /// Moves that change some axis (the first from the start position included).
    pub moves: usize,
    /// Σ over moves of the slowest axis's trapezoidal profile time.
    pub travel_s: f64,
    /// Σ over moves of the longest settle time among the axes that moved.
    pub settle_s: f64,
    /// poses × frames_per_pose × mean_exposure_s.
    pub exposure_s: f64,
    /// poses × frames_per_pose × frame_overhead_s.
    pub camera_overhead_s: f64,
    /// poses × bus seconds per pose.
    pub bus_s: f64,
    /// The estimated rig time: the sum of the components above.
    pub total_s: f64,
    /// Motion-limited lower bound (DESIGN.md §8): travel + settle + exposure.
    pub lower_bound_s: f64,
    pub exposure_model: ExposureModel,
    pub bus_model: BusModel,
}

impl Estimate {
    /// The estimate for `poses` poses whose moves took `travel_s` + `settle_s` over `moves` moves.
    pub fn new(
        poses: usize,
        moves: usize,
        travel_s: f64,
        settle_s: f64,
        exposure_model: &ExposureModel,
        bus_model: &BusModel,
    ) -> Self {
        let frames = poses as f64 * exposure_model.frames_per_pose;
        let exposure_s = frames * exposure_model.mean_exposure_s;
        let camera_overhead_s = frames * exposure_model.frame_overhead_s;
        let bus_s = poses as f64 * bus_model.per_pose_s();
        Estimate {
            poses,
            moves,
            travel_s,
            settle_s,
            exposure_s,
            camera_overhead_s,
            bus_s,
            total_s: travel_s + settle_s + exposure_s + camera_overhead_s + bus_s,
            lower_bound_s: travel_s + settle_s + exposure_s,
            exposure_model: exposure_model.clone(),
            bus_model: bus_model.clone(),
        }
    }
}
