//! The rig-time estimate of a plan, counted the way the engine spends it: bring-up, the
//! white-reference step, then per pose the move (slowest axis's trapezoid, settle, the bus
//! time around it) and the measurement (lit frames with readout, dark frames for exposures
//! not yet darked, the light switched off and warmed up again for them), sentinel poses among
//! them (`sentinel`). Every component and model parameter is kept, so the estimate can be
//! inspected and tuned against the engine.
//! Which exposures a bracket takes is `forecast`'s; the motion-limited lower bound of
//! DESIGN.md §8 is travel + settle + exposure.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};

mod bus;
mod sentinel;
pub use bus::{BusModel, BusTransaction};

use super::forecast::{ExposureForecast, Walked};
use super::{PlanError, Planner, Travel};
use crate::measure::pipeline::FrameClock;
use crate::measure::white::{WHITE_POSE, WHITE_PRESET, WHITE_REPEATS};
use crate::measure::{BracketPolicy, Calibration};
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
    /// The camera overlaps exposures (`camera::CameraInfo::overlapped_exposure`): a dark set
    /// is started back to back, and a bracket's guessed frames with its first.
    #[serde(default)]
    pub overlapped_exposure: bool,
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
            overlapped_exposure: false,
        }
    }
}

/// The light controller's Warm-up Time at its factory default (the rig does not change it), s.
fn warm_up_default_s() -> f64 {
    gonio_protocol::table::light::WARM_UP_TIME.default as f64 * 1e-3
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
    /// Readout, darks and light switching hidden under the next move (readout under
    /// motion), and readout hidden under the next frame's exposure (overlapped exposure; net
    /// of frames started on a guess and dropped); subtracted from the total.
    #[serde(default)]
    pub overlap_s: f64,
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
    /// Sentinel measurements counted in (`[capture] sentinel_every`): their moves there and
    /// back are in `moves`/`travel_s`/`settle_s`, their brackets in the frames and exposures.
    #[serde(default)]
    pub sentinels: usize,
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
    /// Readout, darks and light switching done while the rig moves to the next pose
    /// (readout under motion: the engine's `measure_pose_overlapped`), so not rig time.
    pub overlap_s: f64,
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
                self.dark_s += dark_set_s(t, n, m);
                self.darked.insert(t);
            }
        }
    }

    /// Adds one bracket as the capture loop walks it (`ExposureForecast::walk`): its frames as
    /// [`Measuring::bracket`] counts them, less the readouts hidden under the next frame's
    /// exposure and plus the frames dropped (net, in `overlap_s`); and when its last frame reads
    /// out under the next move — whose first leg travels `next_travel_s` (0: no next move) —
    /// what follows its shutter, its readout and the dark frames of exposures not yet darked
    /// with the light off and on again, hidden as far as the move lasts.
    pub fn walked(&mut self, w: &Walked, m: &ExposureModel, bus: &BusModel, next_travel_s: f64) {
        let exposures: Vec<u32> = w.bracket.iter().map(|x| x.0).collect();
        let (dark_before, light_before) = (self.dark_s, self.light_s);
        let switched_on = !self.light_on;
        self.bracket(&exposures, 1.0, m, bus);
        if exposures.is_empty() {
            return;
        }
        let counted: f64 =
            exposures.iter().map(|&t| f64::from(t) * 1e-6 + m.frame_overhead_s).sum::<f64>();
        self.overlap_s += counted - (w.camera_s + w.after_s);
        if !w.last {
            return;
        }
        let mut after_shutter = w.after_s + (self.dark_s - dark_before);
        if self.light_s > light_before {
            // The off/on pair for the darks (not the first switch-on of the run).
            let first_on =
                if switched_on { bus.light_on_s(m.light_warm_up_s, m.ready_poll_s) } else { 0.0 };
            after_shutter += self.light_s - light_before - first_on;
        }
        self.overlap_s += after_shutter.min(next_travel_s.max(0.0));
    }

    /// Rig seconds so far.
    pub fn total_s(&self) -> f64 {
        self.exposure_s + self.readout_s + self.dark_s + self.light_s - self.overlap_s
    }
}

/// Rig time of `n` dark frames of `exposure_us`: one after the other, or started back to back
/// on a camera that overlaps exposures (`pipeline::FrameClock`, as `camera::Camera::capture_n`).
fn dark_set_s(exposure_us: u32, n: usize, m: &ExposureModel) -> f64 {
    let mut clock = FrameClock::new(m.frame_overhead_s, m.overlapped_exposure);
    let mut ready = 0.0;
    for _ in 0..n {
        ready = clock.start(f64::from(exposure_us) * 1e-6).1;
    }
    ready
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
        let overlap_s = measuring.overlap_s - calibration.overlap_s;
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
            overlap_s,
            bus_s,
            calibration_s,
            bring_up_s,
            total_s: lower_bound_s
                + camera_overhead_s
                + dark_s
                + light_s
                + bus_s
                + calibration_s
                + bring_up_s
                - overlap_s,
            lower_bound_s,
            exposure_model,
            bus_model: bus_model.clone(),
            basis,
            sentinels: 0,
        }
    }
}

impl Planner {
    /// The rig-time estimate of a fresh run measuring `poses` in order, the axes starting at
    /// `start_ticks`: bring-up, the white-reference step (its move from the start, its
    /// `WHITE_REPEATS` brackets), then the poses from the white reference's pose.
    pub fn estimate(&self, poses: &[Pose], start_ticks: &[i32]) -> Result<Estimate, PlanError> {
        self.estimate_with(poses, start_ticks, None)
    }

    /// As [`estimate`](Self::estimate); with a stored calibration (`gonio capture
    /// --calibration`) the run takes no white-reference step, and the brackets are forecast
    /// with the calibration's measured rig constant and frame overhead on any camera
    /// (`ExposureForecast::from_calibration`) — or, when no forecast can be made, every pose is
    /// assumed to take the calibration's white bracket. The basis says which, and what is
    /// assumed.
    pub fn estimate_with(
        &self,
        poses: &[Pose],
        start_ticks: &[i32],
        calibration: Option<&Calibration>,
    ) -> Result<Estimate, PlanError> {
        let Some(every) = self.config.capture.sentinel_every else {
            return self.estimate_visits(poses, poses, start_ticks, calibration);
        };
        let per_pose_s = match every {
            crate::config::SentinelEvery::Poses(_) => 0.0,
            crate::config::SentinelEvery::Minutes(_) => {
                let plain = self.estimate_visits(poses, poses, start_ticks, calibration)?;
                plain.total_s / poses.len().max(1) as f64
            }
        };
        use crate::config::{SENTINEL_FIRST_REPEATS as FIRST, SENTINEL_REPEATS as EACH};
        let pose = self.config.capture.sentinel_pose;
        let visits = sentinel::visits(poses, every, pose, (FIRST, EACH), per_pose_s);
        let mut e = self.estimate_visits(poses, &visits, start_ticks, calibration)?;
        e.sentinels = match visits.len() - poses.len() {
            0 => 0,
            extra => (extra - FIRST) / EACH + 1,
        };
        Ok(e)
    }

    /// The estimate of measuring `poses` by visiting `visits` in order (the poses with the
    /// sentinel poses among them).
    fn estimate_visits(
        &self,
        poses: &[Pose],
        visits: &[Pose],
        start_ticks: &[i32],
        calibration: Option<&Calibration>,
    ) -> Result<Estimate, PlanError> {
        let moves =
            |t: &Travel| Moves { moves: t.moves, travel_s: t.travel_s, settle_s: t.settle_s };
        let (cal_moves, t, pose_start) = match calibration {
            Some(_) => (Moves::default(), self.travel(visits, start_ticks)?, start_ticks.to_vec()),
            None => {
                let cal = self.travel(&[WHITE_POSE], start_ticks)?;
                (moves(&cal), self.travel(visits, &cal.end_ticks)?, cal.end_ticks)
            }
        };
        let mut model = self.exposure.clone();
        let mut m = Measuring::default();
        let stored = calibration.map(|cal| {
            let policy =
                self.forecast.as_ref().map_or_else(BracketPolicy::default, |f| f.policy.clone());
            (cal, ExposureForecast::from_calibration(&self.config, &policy, cal))
        });
        let forecast = match &stored {
            Some((_, Ok(f))) => Some(f),
            Some((_, Err(_))) => None,
            None => self.forecast.as_ref(),
        };
        let (calibration_m, basis) = match forecast {
            Some(f) => {
                model.source = if stored.is_some() { "calibration" } else { "forecast" }.into();
                model.frame_overhead_s = f.camera.frame_overhead_s;
                model.dark_frames_per_exposure = f.policy.dark_frames;
                // A stretch of brackets as the engine takes them: each starts where the one
                // before suggests, the stretch itself afresh (engine::calibrate, engine::run).
                // The poses' brackets overlap the next move (`next_travel`, empty for the
                // white reference's, which the engine measures in full).
                model.overlapped_exposure = f.camera.overlapped_exposure;
                // A stretch of brackets as the engine takes them: each starts where the one
                // before suggests, the stretch itself afresh (engine::calibrate, engine::run).
                // The poses' brackets are walked as the capture loop walks them, the previous
                // pose's exposures guessed (`next_travel`: what the next move hides; empty for
                // the white reference's, which the engine measures in full, frame by frame).
                let walk = |m: &mut Measuring,
                            brdf: &dyn gonio_brdf::Brdf,
                            stretch: &[Pose],
                            next_travel: &[f64]| {
                    let mut start = f.policy.initial_exposure_us;
                    let mut guess: Vec<u32> = Vec::new();
                    for (k, pose) in stretch.iter().enumerate() {
                        let b = match next_travel.get(k) {
                            Some(&t) => {
                                let w = f.walk(brdf, pose, start, &guess);
                                m.walked(&w, &model, &self.bus, t);
                                w.bracket
                            }
                            None => {
                                let b = f.bracket(brdf, pose, start);
                                let exposures: Vec<u32> = b.iter().map(|x| x.0).collect();
                                m.bracket(&exposures, 1.0, &model, &self.bus);
                                b
                            }
                        };
                        guess = b.iter().map(|x| x.0).collect();
                        start = crate::measure::next_start_us(&b).unwrap_or(start);
                    }
                };
                if stored.is_none() {
                    let white = gonio_brdf::Material::preset(WHITE_PRESET).map_err(|e| {
                        PlanError::BadSpec {
                            field: "white reference".into(),
                            message: e.to_string(),
                        }
                    })?;
                    walk(&mut m, &white, &[WHITE_POSE; WHITE_REPEATS], &[]);
                }
                let calibration_m = m.clone();
                let next_travel =
                    self.next_travel_s(visits, &pose_start, f.camera.shutter_known)?;
                walk(&mut m, &f.material, visits, &next_travel);
                let frames = m.frames - calibration_m.frames;
                model.frames_per_pose =
                    if visits.is_empty() { 0.0 } else { frames / visits.len() as f64 };
                model.mean_exposure_s = (m.exposure_s - calibration_m.exposure_s) / frames.max(1.0);
                let basis = match &stored {
                    None => format!(
                        "brackets forecast for {} on the simulated camera",
                        f.material_label
                    ),
                    Some((cal, _)) => format!(
                        "brackets forecast for {} with the stored calibration's rig constant \
                         ({:.3e} DN·sr/s); {}; no white-reference step (the capture reuses the \
                         calibration)",
                        f.material_label,
                        cal.rig_constant[1],
                        overhead_basis(cal, model.frame_overhead_s)
                    ),
                };
                (calibration_m, basis)
            }
            None => match &stored {
                Some((cal, Err(why))) => {
                    if cal.frame_overhead_s > 0.0 {
                        model.frame_overhead_s = cal.frame_overhead_s;
                    }
                    model.source = "calibration".into();
                    model.frames_per_pose = cal.exposures_us.len() as f64;
                    model.mean_exposure_s =
                        cal.exposures_us.iter().map(|&t| f64::from(t) * 1e-6).sum::<f64>()
                            / cal.exposures_us.len().max(1) as f64;
                    for _ in visits {
                        m.bracket(&cal.exposures_us, 1.0, &model, &self.bus);
                    }
                    let basis = format!(
                        "exposures assumed: every pose takes the stored calibration's white \
                         bracket ({:?} µs) — no forecast: {why}; {}; no white-reference step",
                        cal.exposures_us,
                        overhead_basis(cal, model.frame_overhead_s)
                    );
                    (Measuring::default(), basis)
                }
                _ => {
                    let mean_us = (model.mean_exposure_s * 1e6).round() as u32;
                    for _ in 0..WHITE_REPEATS {
                        m.bracket(&[mean_us], model.frames_per_pose, &model, &self.bus);
                    }
                    let calibration_m = m.clone();
                    for _ in visits {
                        m.bracket(&[mean_us], model.frames_per_pose, &model, &self.bus);
                    }
                    (calibration_m, format!("exposures assumed ({})", self.assumed_because))
                }
            },
        };
        Ok(Estimate::new(
            poses.len(),
            cal_moves,
            &calibration_m,
            moves(&t),
            &m,
            model,
            &self.bus,
            basis,
        ))
    }
}

impl Planner {
    /// Per visit, the travel of the first leg of the move that follows it (the last visit's
    /// is 0: no move follows): what the engine's overlapped readout can hide under.
    fn next_travel_s(
        &self,
        visits: &[Pose],
        start_ticks: &[i32],
        shutter_known: bool,
    ) -> Result<Vec<f64>, PlanError> {
        let mut cur = start_ticks.to_vec();
        let mut into = Vec::with_capacity(visits.len());
        for (index, pose) in visits.iter().enumerate() {
            let unreachable = |reason| PlanError::Unreachable { index, pose: *pose, reason };
            let next = self.kinematics.to_ticks(pose, &cur).map_err(unreachable)?;
            let route = self.kinematics.route(&self.motion, &cur, &next).map_err(unreachable)?;
            let first = route
                .legs
                .first()
                .map_or(0.0, |leg| self.motion.move_time(&cur, leg).travel.as_secs_f64());
            into.push(first);
            cur = route.legs.last().cloned().unwrap_or(next);
        }
        // The move into visit k + 1 follows visit k. Only a camera that says when its shutter
        // closes (the simulator's) reads out under it; a `command` camera's frame is done when
        // its program exits (`Camera::expose`), so nothing overlaps there.
        if into.is_empty() || !shutter_known {
            return Ok(vec![0.0; visits.len()]);
        }
        into.remove(0);
        into.push(0.0);
        Ok(into)
    }
}

/// How the frame overhead of an estimate with a stored calibration was found.
fn overhead_basis(cal: &Calibration, used_s: f64) -> String {
    if cal.frame_overhead_s > 0.0 {
        format!("frame overhead {:.1} ms measured at calibration", used_s * 1e3)
    } else {
        format!(
            "frame overhead assumed {:.1} ms (the calibration file predates measuring it)",
            used_s * 1e3
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{CameraBackend, RigConfig};
    use crate::plan::{GridSpec, StrategySpec};

    #[test]
    fn a_stored_calibration_drives_the_estimate_on_a_command_camera() {
        let mut c = RigConfig::default_rig();
        c.camera.backend = CameraBackend::Command;
        c.camera.command = Some("cam {exposure_us} {out}".into());
        c.camera.device.max_dn = 4095;
        let planner = crate::plan::Planner::new(&c);
        let spec = StrategySpec::Grid(GridSpec { in_plane: true, ..GridSpec::default() });
        let plan = planner.plan(&spec).unwrap();
        let home = planner.kinematics.home_ticks();
        let assumed = planner.estimate(&plan.poses, &home).unwrap();
        assert!(assumed.basis.contains("assumed"), "{}", assumed.basis);
        // The sim's K (1.5e5 · 1 W/sr / 0.25 m²) and a 31 ms overhead measured per frame.
        let mut cal = crate::measure::Calibration {
            rig_constant: [6e5; 3],
            rig_constant_std: [0.0; 3],
            white_signal_rate: [1.0; 3],
            white_signal_std: [0.0; 3],
            albedo: [0.99; 3],
            albedo_std: [0.0; 3],
            white_pose: WHITE_POSE,
            exposures_us: vec![625, 2500],
            frame_overhead_s: 0.031,
            when_unix_s: 0.0,
            pixel_map: None,
        };
        let e = planner.estimate_with(&plan.poses, &home, Some(&cal)).unwrap();
        assert_eq!(e.exposure_model.source, "calibration");
        assert!(e.basis.contains("stored calibration") && e.basis.contains("31.0 ms measured"));
        // No white step; every lit and dark frame pays the measured overhead.
        assert_eq!(e.calibration_s, 0.0);
        assert!((e.camera_overhead_s - e.frames as f64 * 0.031).abs() < 1e-9);
        // A calibration file from before the overhead was kept: it says the overhead is assumed.
        cal.frame_overhead_s = 0.0;
        let e = planner.estimate_with(&plan.poses, &home, Some(&cal)).unwrap();
        assert!(e.basis.contains("overhead assumed"), "{}", e.basis);
        // No expected material to forecast: every pose takes the white's bracket.
        let mut c2 = c.clone();
        c2.sim.material = "/nonexistent/material.toml".into();
        let p2 = crate::plan::Planner::new(&c2);
        let e = p2.estimate_with(&plan.poses, &home, Some(&cal)).unwrap();
        assert_eq!(e.frames, 2 * plan.poses.len());
        assert!((e.exposure_s - plan.poses.len() as f64 * 3125e-6).abs() < 1e-9);
        assert!(
            e.basis.contains("white bracket") && e.basis.contains("sim.material"),
            "{}",
            e.basis
        );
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
