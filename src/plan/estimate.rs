//! The rig-time estimate of a plan, counted the way the engine spends it: bring-up, the
//! white-reference step, then per pose the move (slowest axis's trapezoid, settle, the bus
//! time around it) and the measurement (lit frames with readout, dark frames for exposures
//! not yet darked, the light switched off and warmed up again for them). Every component and
//! model parameter is kept, so the estimate can be inspected and tuned against the engine.
//! Which exposures a bracket takes is `forecast`'s; the motion-limited lower bound of
//! DESIGN.md §8 is travel + settle + exposure.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};

use super::{PlanError, Planner, Travel};
use crate::config::RigConfig;
use crate::measure::white::{WHITE_POSE, WHITE_PRESET, WHITE_REPEATS};
use crate::pose::Pose;

/// How exposures were estimated, and what a frame and the light cost (DESIGN.md §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExposureModel {
    /// `forecast` (the bracket search run on the expected material, `forecast`) or `assumed`
    /// (every pose takes `frames_per_pose` frames of `mean_exposure_s`).
    #[serde(default = "assumed")]
    pub source: String,
    /// Mean number of lit frames in a pose's bracket (a forecast's outcome, or assumed).
    pub frames_per_pose: f64,
    /// Mean exposure time of one lit frame, seconds.
    pub mean_exposure_s: f64,
    /// Readout and transfer per frame beyond its exposure, seconds (not in the lower bound).
    pub frame_overhead_s: f64,
    /// Dark frames averaged per exposure the run uses (`BracketPolicy::dark_frames`).
    #[serde(default)]
    pub dark_frames_per_exposure: usize,
    /// Time the light takes to be ready after switching on, seconds.
    #[serde(default)]
    pub light_warm_up_s: f64,
    /// Period of the light's Ready polling, seconds.
    #[serde(default)]
    pub ready_poll_s: f64,
}

fn assumed() -> String {
    "assumed".into()
}

impl Default for ExposureModel {
    /// The assumed model for a camera the planner cannot forecast: three 20 ms frames a pose.
    fn default() -> Self {
        ExposureModel {
            source: assumed(),
            frames_per_pose: 3.0,
            mean_exposure_s: 0.02,
            frame_overhead_s: 0.0,
            dark_frames_per_exposure: crate::measure::BracketPolicy::default().dark_frames,
            light_warm_up_s: warm_up_default_s(),
            ready_poll_s: crate::config::LightConfig::READY_POLL.as_secs_f64(),
        }
    }
}

/// The light controller's Warm-up Time at its factory default (the rig does not change it), s.
fn warm_up_default_s() -> f64 {
    gonio_protocol::table::light::WARM_UP_TIME.default as f64 * 1e-3
}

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
    /// What a move costs beside the motion: the Sync Write of the goals, then the engine waits
    /// for it to reach the servos before sleeping through the travel; the one poll that finds
    /// them still counts until the servos have it (settling runs from then, over its replies).
    #[serde(alias = "transactions")]
    pub per_move: Vec<BusTransaction>,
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
        BusModel {
            baud: config.bus.baud,
            adapter_latency_s: config.bus.adapter_latency_ms / 1000.0,
            return_delay_s: config.bus.return_delay_us / 1e6,
            per_move: vec![
                t("sync write goal position", 1.0, 14 + 5 * n, 0, 0),
                t("goal position reaching the servos", 1.0, 14 + 5 * n, 0, 0),
                t("poll (sync read moving..present) reaching the servos", 1.0, 14 + n, 0, 0),
            ],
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
        }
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

    /// Bus seconds per move.
    pub fn per_move_s(&self) -> f64 {
        self.total_s(&self.per_move)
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

/// The estimate stored in a plan; all times in seconds of rig time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    /// Poses measured.
    pub poses: usize,
    /// Moves that change some axis (the first from the white reference's pose included).
    pub moves: usize,
    /// Σ over moves of the slowest axis's trapezoidal profile time.
    pub travel_s: f64,
    /// Σ over moves of the longest settle time among the axes that moved.
    pub settle_s: f64,
    /// Σ of the lit frames' exposure times (the shutter open).
    pub exposure_s: f64,
    /// Readout of the lit frames.
    pub camera_overhead_s: f64,
    /// Lit frames.
    #[serde(default)]
    pub frames: usize,
    /// Dark frames (one set per exposure the run uses).
    #[serde(default)]
    pub dark_frames: usize,
    /// Dark frames' exposure and readout.
    #[serde(default)]
    pub dark_s: f64,
    /// Switching the light off for dark frames and waiting for it to warm up again.
    #[serde(default)]
    pub light_s: f64,
    /// Bus time of the moves beside the motion.
    pub bus_s: f64,
    /// The white-reference step: its move and its brackets (with their darks and light).
    #[serde(default)]
    pub calibration_s: f64,
    /// Bringing the rig up (bus transactions).
    #[serde(default)]
    pub bring_up_s: f64,
    /// The estimated rig time of a fresh run: the sum of the components above.
    pub total_s: f64,
    /// Motion-limited lower bound (DESIGN.md §8): travel + settle + exposure.
    pub lower_bound_s: f64,
    pub exposure_model: ExposureModel,
    pub bus_model: BusModel,
    /// What the estimate rests on (the expected material, or why exposures are assumed).
    #[serde(default)]
    pub basis: String,
}

/// Rig time of measuring, accumulated bracket by bracket as the engine spends it (the light
/// starts off; a dark set is taken the first time each exposure is used, light off then on).
#[derive(Clone, Debug, Default)]
pub struct Measuring {
    /// Lit frames (fractional under the assumed model).
    pub frames: f64,
    pub exposure_s: f64,
    pub readout_s: f64,
    pub dark_frames: usize,
    pub dark_s: f64,
    pub light_s: f64,
    darked: BTreeSet<u32>,
    light_on: bool,
}

impl Measuring {
    /// Adds one bracket of lit exposures `exposures_us` (µs; fractional frames are allowed
    /// through `weight`, for the assumed model).
    pub fn bracket(
        &mut self,
        exposures_us: &[u32],
        weight: f64,
        m: &ExposureModel,
        bus: &BusModel,
    ) {
        if !self.light_on {
            self.light_s += bus.light_on_s(m.light_warm_up_s, m.ready_poll_s);
            self.light_on = true;
        }
        for &t in exposures_us {
            self.frames += weight;
            let t_s = f64::from(t) * 1e-6;
            self.exposure_s += weight * t_s;
            self.readout_s += weight * m.frame_overhead_s;
        }
        let fresh: Vec<u32> =
            exposures_us.iter().copied().filter(|t| !self.darked.contains(t)).collect();
        if !fresh.is_empty() {
            self.light_s += bus.light_off_s() + bus.light_on_s(m.light_warm_up_s, m.ready_poll_s);
            for t in fresh {
                let n = m.dark_frames_per_exposure;
                self.dark_frames += n;
                self.dark_s += n as f64 * (f64::from(t) * 1e-6 + m.frame_overhead_s);
                self.darked.insert(t);
            }
        }
    }

    /// Rig seconds so far.
    pub fn total_s(&self) -> f64 {
        self.exposure_s + self.readout_s + self.dark_s + self.light_s
    }
}

/// The moves of a stretch of the run.
#[derive(Clone, Copy, Debug, Default)]
pub struct Moves {
    pub moves: usize,
    pub travel_s: f64,
    pub settle_s: f64,
}

impl Estimate {
    /// The estimate from its parts: the white-reference step (`calibration_moves`,
    /// `calibration`), then the poses (`pose_moves`, and `measuring` with the calibration's
    /// brackets already in it, since darks and the light carry over).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        poses: usize,
        calibration_moves: Moves,
        calibration: &Measuring,
        pose_moves: Moves,
        measuring: &Measuring,
        exposure_model: ExposureModel,
        bus_model: &BusModel,
        basis: String,
    ) -> Self {
        let bus_s = pose_moves.moves as f64 * bus_model.per_move_s();
        let calibration_s = calibration_moves.travel_s
            + calibration_moves.settle_s
            + calibration_moves.moves as f64 * bus_model.per_move_s()
            + calibration.total_s();
        let frames = (measuring.frames - calibration.frames).round() as usize;
        let exposure_s = measuring.exposure_s - calibration.exposure_s;
        let camera_overhead_s = measuring.readout_s - calibration.readout_s;
        let dark_s = measuring.dark_s - calibration.dark_s;
        let light_s = measuring.light_s - calibration.light_s;
        let bring_up_s = bus_model.bring_up_s();
        let lower_bound_s = pose_moves.travel_s + pose_moves.settle_s + exposure_s;
        Estimate {
            poses,
            moves: pose_moves.moves,
            travel_s: pose_moves.travel_s,
            settle_s: pose_moves.settle_s,
            exposure_s,
            camera_overhead_s,
            frames,
            dark_frames: measuring.dark_frames - calibration.dark_frames,
            dark_s,
            light_s,
            bus_s,
            calibration_s,
            bring_up_s,
            total_s: lower_bound_s
                + camera_overhead_s
                + dark_s
                + light_s
                + bus_s
                + calibration_s
                + bring_up_s,
            lower_bound_s,
            exposure_model,
            bus_model: bus_model.clone(),
            basis,
        }
    }
}

impl Planner {
    /// The rig-time estimate of a fresh run measuring `poses` in order, the axes starting at
    /// `start_ticks`: bring-up, the white-reference step (its move from the start, its
    /// `WHITE_REPEATS` brackets), then the poses from the white reference's pose.
    pub fn estimate(&self, poses: &[Pose], start_ticks: &[i32]) -> Result<Estimate, PlanError> {
        let white = [WHITE_POSE];
        let cal = self.travel(&white, start_ticks)?;
        let t = self.travel(poses, &cal.end_ticks)?;
        let moves =
            |t: &Travel| Moves { moves: t.moves, travel_s: t.travel_s, settle_s: t.settle_s };
        let mut model = self.exposure.clone();
        let mut m = Measuring::default();
        let (calibration, basis) = match &self.forecast {
            Some(f) => {
                model.source = "forecast".into();
                model.frame_overhead_s = f.camera.frame_overhead_s;
                model.dark_frames_per_exposure = f.policy.dark_frames;
                let white_material = gonio_brdf::Material::preset(WHITE_PRESET).map_err(|e| {
                    PlanError::BadSpec { field: "white reference".into(), message: e.to_string() }
                })?;
                // A stretch of brackets as the engine takes them: each starts where the one
                // before suggests, the stretch itself afresh (engine::calibrate, engine::run).
                let walk = |m: &mut Measuring, brdf: &dyn gonio_brdf::Brdf, stretch: &[Pose]| {
                    let mut start = f.policy.initial_exposure_us;
                    for pose in stretch {
                        let b = f.bracket(brdf, pose, start);
                        let exposures: Vec<u32> = b.iter().map(|x| x.0).collect();
                        m.bracket(&exposures, 1.0, &model, &self.bus);
                        start = crate::measure::next_start_us(&b).unwrap_or(start);
                    }
                };
                walk(&mut m, &white_material, &[WHITE_POSE; WHITE_REPEATS]);
                let calibration = m.clone();
                walk(&mut m, &f.material, poses);
                let frames = m.frames - calibration.frames;
                if poses.is_empty() {
                    model.frames_per_pose = 0.0;
                    model.mean_exposure_s = 0.0;
                } else {
                    model.frames_per_pose = frames / poses.len() as f64;
                    model.mean_exposure_s =
                        (m.exposure_s - calibration.exposure_s) / frames.max(1.0);
                }
                (
                    calibration,
                    format!("brackets forecast for {} on the simulated camera", f.material_label),
                )
            }
            None => {
                let mean_us = (model.mean_exposure_s * 1e6).round() as u32;
                for _ in 0..WHITE_REPEATS {
                    m.bracket(&[mean_us], model.frames_per_pose, &model, &self.bus);
                }
                let calibration = m.clone();
                for _ in poses {
                    m.bracket(&[mean_us], model.frames_per_pose, &model, &self.bus);
                }
                (calibration, format!("exposures assumed ({})", self.assumed_because))
            }
        };
        Ok(Estimate::new(
            poses.len(),
            moves(&cal),
            &calibration,
            moves(&t),
            &m,
            model,
            &self.bus,
            basis,
        ))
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

    #[test]
    fn darks_are_taken_once_per_exposure_with_the_light_off_and_on() {
        let bus = BusModel::for_rig(&RigConfig::default_rig());
        let m = ExposureModel { frame_overhead_s: 0.02, ..ExposureModel::default() };
        let mut acc = Measuring::default();
        acc.bracket(&[10_000, 40_000], 1.0, &m, &bus);
        acc.bracket(&[40_000, 160_000], 1.0, &m, &bus);
        assert_eq!((acc.frames, acc.dark_frames), (4.0, 12));
        assert!((acc.exposure_s - 0.25).abs() < 1e-12);
        assert!((acc.readout_s - 0.08).abs() < 1e-12);
        // 4 darks each of 10, 40 and 160 ms, plus 20 ms readout each.
        assert!((acc.dark_s - (4.0 * 0.21 + 12.0 * 0.02)).abs() < 1e-12);
        // On once at the start, then off + on for each of the two dark sets.
        let on = bus.light_on_s(m.light_warm_up_s, m.ready_poll_s);
        assert!((acc.light_s - (3.0 * on + 2.0 * bus.light_off_s())).abs() < 1e-12);
    }
}
