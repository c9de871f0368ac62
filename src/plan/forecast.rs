//! The exposure forecast: which exposures a pose's bracket will take, found by running the
//! engine's own bracket search (`measure::BracketSearch`, judged by `measure::hdr::judge`) on the
//! frame the camera is expected to give — the expected material over the patch (centre, edges,
//! corners, as the config's geometry places them) times the rig's radiometric constant K, its
//! brightest pixel raised by the noise peak of a region of interest; K and the frame overhead
//! from a stored calibration when one is given. Owns only that prediction;
//! its cost in rig time is `estimate`'s, and the frames themselves the camera's.

use glam::DVec3;
use gonio_brdf::{Brdf, Material};

use crate::camera::{CameraInfo, Frame};
use crate::config::{CameraBackend, RigConfig};
use crate::measure::hdr::judge;
use crate::measure::pipeline::{FrameClock, Next, Walk};
use crate::measure::{
    BracketPolicy, BracketSearch, Calibration, DarkFrame, FrameState, MergeSettings,
};
use crate::pose::Pose;
use std::collections::{BTreeMap, VecDeque};

/// One forecast bracket: each lit frame's exposure (µs) and per-channel state, ascending.
pub type Bracket = Vec<(u32, [FrameState; 3])>;

/// A bracket as the capture loop walks it ([`ExposureForecast::walk`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Walked {
    /// The frames the search takes.
    pub bracket: Bracket,
    /// Frames started on a guess and not asked for, exposures µs (dropped, their time spent).
    pub spare_us: Vec<u32>,
    /// Its last frame reads out while the rig moves on (`pipeline::Next::Last`).
    pub last: bool,
    /// Seconds from the first frame's start until the rig may move: the last shutter closed
    /// (`last`), or the last frame read out.
    pub camera_s: f64,
    /// Seconds after that until the last frame is read out (`last`; else 0).
    pub after_s: f64,
}

/// What the planner knows of the camera and the sample for forecasting brackets.
#[derive(Clone, Debug)]
pub struct ExposureForecast {
    /// The camera as the measurement sees it (full scale, dark level, read noise, readout).
    pub camera: CameraInfo,
    /// K per channel, DN·sr/s: the signal rate of a BRDF of 1/sr at normal incidence
    /// (DESIGN.md §5; `measure::Calibration`).
    pub rig_constant: [f64; 3],
    /// The sample expected on the rig.
    pub material: Material,
    /// Name of the expected material, for the plan summary.
    pub material_label: String,
    pub policy: BracketPolicy,
    /// Where light and camera sit and how large the patch is, for the spread over the patch.
    pub patch: PatchGeometry,
    /// Electrons per DN (shot noise) and pixels in the region of interest, for the noise peak;
    /// `None`: no noise peak.
    pub noise: Option<(f64, u32)>,
    settings: MergeSettings,
    ladder: Vec<u32>,
}

impl ExposureForecast {
    /// The forecast for the built-in simulated camera (`camera.backend = "sim"`): the simulated
    /// sensor's data sheet (gain, full well, dark level, read noise, readout), the light's
    /// intensity at the configured setting, and the `[sim] material` as the expected sample.
    /// `Ok(None)` for other cameras, whose response the planner does not know; `Err` names
    /// what in the config stops the forecast.
    pub fn for_rig(config: &RigConfig, policy: &BracketPolicy) -> Result<Option<Self>, String> {
        if config.camera.backend != CameraBackend::Sim {
            return Ok(None);
        }
        let spec = crate::sim_spec::sim_spec(config).map_err(|e| e.to_string())?;
        let sensor = gonio_sim::SensorInfo::new(&spec.sensor, spec.noise);
        let camera = crate::camera::sim::info_of(&sensor);
        // The rig writes the setting in ‰ (rig::bringup); the light emits that fraction.
        let setting = (config.light.intensity.clamp(0.0, 1.0) * 1000.0).round() / 1000.0;
        let d_m = config.light.distance_mm * 1e-3;
        let k = sensor.gain * spec.light.intensity_w_sr * setting / (d_m * d_m);
        let patch = PatchGeometry::of(config);
        let mut f = Self::new(camera, [k; 3], spec.material, &config.sim.material, policy, patch);
        if sensor.noise {
            f.noise = Some((sensor.electrons_per_dn, sensor.width * sensor.height));
        }
        Ok(Some(f))
    }

    /// The forecast with a stored calibration (`gonio calibrate --out`): its measured rig
    /// constant K and, when it has one, its measured frame overhead replace the data sheet's;
    /// the camera is the config's (the simulated sensor, or a command camera's `[camera]`
    /// settings: full scale, dark and read-noise hints), the expected sample `[sim] material`.
    /// `Err` names what stops it (an expected material that does not resolve).
    pub fn from_calibration(
        config: &RigConfig,
        policy: &BracketPolicy,
        cal: &Calibration,
    ) -> Result<Self, String> {
        let mut f = match Self::for_rig(config, policy)? {
            Some(f) => f,
            None => {
                let material = Material::resolve(&config.sim.material)
                    .map_err(|e| format!("the expected sample (sim.material): {e}"))?;
                let camera = config.camera.device.info("command".into());
                let label = &config.sim.material;
                Self::new(
                    camera,
                    cal.rig_constant,
                    material,
                    label,
                    policy,
                    PatchGeometry::of(config),
                )
            }
        };
        f.rig_constant = cal.rig_constant;
        if cal.frame_overhead_s > 0.0 {
            f.camera.frame_overhead_s = cal.frame_overhead_s;
        }
        Ok(f)
    }

    /// A forecast from a camera description, K and an expected material.
    pub fn new(
        camera: CameraInfo,
        rig_constant: [f64; 3],
        material: Material,
        material_label: &str,
        policy: &BracketPolicy,
        patch: PatchGeometry,
    ) -> Self {
        let settings = policy.merge_settings(camera.max_dn);
        Self {
            camera,
            rig_constant,
            material,
            material_label: material_label.to_string(),
            policy: policy.clone(),
            patch,
            noise: None,
            settings,
            ladder: policy.ladder(),
        }
    }

    /// The exposure ladder the brackets walk, µs.
    pub fn ladder(&self) -> &[u32] {
        &self.ladder
    }

    /// Expected signal rate above dark, DN/s per channel, of `brdf` at `pose` at the patch
    /// centre: r = K · f(ωi, ωo) · cos θi (zero for a light below the sample).
    pub fn signal_rate(&self, brdf: &dyn Brdf, pose: &Pose) -> [f64; 3] {
        self.rate_at(brdf, pose, 0.0, 0.0)
    }

    /// The expected rate at point (x, y) of the patch (metres from its centre): the light at
    /// its distance along ωi, the camera along ωo, r = K · d² · f(ωi', ωo') · cos θi' / r'².
    fn rate_at(&self, brdf: &dyn Brdf, pose: &Pose, x: f64, y: f64) -> [f64; 3] {
        let g = &self.patch;
        let p = DVec3::new(x, y, 0.0);
        let to_light = pose.wi() * g.light_distance_m - p;
        let r2 = to_light.length_squared();
        let wi = to_light.normalize_or_zero();
        let wo = (pose.wo() * g.camera_distance_m - p).normalize_or_zero();
        if wi.z <= 0.0 || wo.z <= 0.0 || r2 <= 0.0 {
            return [0.0; 3];
        }
        let e = g.light_distance_m * g.light_distance_m * wi.z / r2;
        let f = brdf.eval(wi, wo);
        std::array::from_fn(|c| self.rig_constant[c] * f[c].max(0.0) * e)
    }

    /// The bracket the engine takes of `brdf` at `pose` when it starts at the rung nearest
    /// `start_us`: the bracket search judging, at every rung it asks for, a 3 × 3 frame of the
    /// expected rates at the patch's centre, edge midpoints and corners, against the camera's
    /// dark level and read noise; per channel the brightest pixel is raised by the expected
    /// maximum of the region of interest's noise (√(2 ln N) standard deviations of N pixels).
    pub fn bracket(&self, brdf: &dyn Brdf, pose: &Pose, start_us: u32) -> Bracket {
        self.walk(brdf, pose, start_us, &[]).bracket
    }

    /// The bracket as the engine's capture loop walks it (`measure_pose_overlapped`, the
    /// walk of `measure::pipeline`), starting at the rung nearest `start_us`, with `guess` (the
    /// previous pose's exposures) started with the first frame where the camera overlaps
    /// exposures; and the camera's time for it (`pipeline::FrameClock`).
    pub fn walk(&self, brdf: &dyn Brdf, pose: &Pose, start_us: u32, guess: &[u32]) -> Walked {
        let h = 0.5 * self.patch.size_m;
        let rates: Vec<[f64; 3]> = [-h, 0.0, h]
            .iter()
            .flat_map(|&y| [-h, 0.0, h].map(|x| (x, y)))
            .map(|(x, y)| self.rate_at(brdf, pose, x, y))
            .collect();
        let p = &self.policy;
        let start = BracketPolicy::rung_near(&self.ladder, start_us);
        let search =
            BracketSearch::new(self.ladder.clone(), start, p.min_valid_frames, p.max_frames);
        let overlapped = self.camera.overlapped_exposure;
        let guess = if overlapped {
            crate::measure::pipeline::worth_guessing(guess, self.camera.frame_overhead_s)
        } else {
            Vec::new()
        };
        let mut walk = Walk::new(self.ladder.clone(), search, &guess, true);
        let mut clock = FrameClock::new(self.camera.frame_overhead_s, overlapped);
        let dark_dn = self.camera.dark_hint_dn.unwrap_or(0.0);
        let read_noise = self.camera.read_noise_dn.unwrap_or(0.0);
        let full = f64::from(self.camera.max_dn);
        let mut judged = BTreeMap::new();
        let mut judge_at = |rung: usize| {
            let t_us = self.ladder[rung];
            let frame = self.frame(&rates, f64::from(t_us) * 1e-6, dark_dn, read_noise, full);
            let dark = DarkFrame::hint(t_us, [dark_dn; 3], [read_noise; 3]);
            let j = judge(&frame, &dark, &self.settings);
            judged.insert(rung, j);
            j
        };
        let mut in_flight = VecDeque::new();
        let mut started = Vec::new();
        let (last, after_s) = loop {
            match walk.step() {
                Next::Start(rungs) => {
                    for r in rungs {
                        in_flight.push_back(clock.start(f64::from(self.ladder[r]) * 1e-6));
                        started.push(r);
                    }
                }
                Next::Read(r) => {
                    let (_, ready) = in_flight.pop_front().unwrap_or_default();
                    clock.wait_until(ready);
                    walk.record(r, judge_at(r));
                }
                Next::Last(r) => {
                    let (closed, ready) = in_flight.pop_front().unwrap_or_default();
                    clock.wait_until(closed);
                    walk.record(r, judge_at(r));
                    walk.settle();
                    break (true, ready - closed);
                }
                Next::Done => break (false, 0.0),
            }
        };
        let taken: Vec<usize> = walk.taken().collect();
        let bracket = taken.iter().map(|&r| (self.ladder[r], judged[&r].states)).collect();
        let spare_us =
            started.iter().filter(|r| !taken.contains(r)).map(|&r| self.ladder[r]).collect();
        Walked { bracket, spare_us, last, camera_s: clock.now_s, after_s }
    }

    /// The expected 3 × 3 frame of `rates` exposed for `t_s`, DN.
    fn frame(&self, rates: &[[f64; 3]], t_s: f64, dark: f64, read: f64, full: f64) -> Frame {
        let mut dn: Vec<[f64; 3]> = rates.iter().map(|r| r.map(|x| x * t_s)).collect();
        if let Some((e_per_dn, pixels)) = self.noise {
            let z = (2.0 * f64::from(pixels.max(2)).ln()).sqrt();
            for c in 0..3 {
                let peak = (0..dn.len()).max_by(|&a, &b| dn[a][c].total_cmp(&dn[b][c]));
                if let Some(i) = peak {
                    let s = dn[i][c].max(0.0);
                    dn[i][c] += z * (s / e_per_dn + read * read).sqrt();
                }
            }
        }
        let mut frame = Frame::new(3, 3);
        for (px, v) in frame.pixels_mut().zip(&dn) {
            px.0 = v.map(|x| (dark + x).round().clamp(0.0, full) as u16);
        }
        frame
    }
}

/// Where the light and the camera sit and the patch they see, metres (from the rig config).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatchGeometry {
    pub light_distance_m: f64,
    pub camera_distance_m: f64,
    /// Edge of the square patch.
    pub size_m: f64,
}

impl PatchGeometry {
    /// The config's light and camera distances and sample size.
    pub fn of(config: &RigConfig) -> Self {
        PatchGeometry {
            light_distance_m: config.light.distance_mm * 1e-3,
            camera_distance_m: config.camera.distance_mm * 1e-3,
            size_m: config.sample.size_mm * 1e-3,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_brdf::models::Lambert;

    /// A noise-free camera: full scale 4000 DN (saturation at 0.95 × = 3800), dark 100 DN, read
    /// noise 2 DN (noise floor 10 × 2 = 20 DN), on a point-sized patch.
    fn forecast(rate_at_normal: f64) -> (ExposureForecast, Material) {
        let camera = CameraInfo {
            backend: "test".into(),
            max_dn: 4000,
            dark_hint_dn: Some(100.0),
            read_noise_dn: Some(2.0),
            frame_overhead_s: 0.02,
            shutter_known: true,
            overlapped_exposure: false,
        };
        let kd = 0.5;
        let k = rate_at_normal / (kd / std::f64::consts::PI);
        let patch = PatchGeometry { light_distance_m: 0.5, camera_distance_m: 0.5, size_m: 0.0 };
        let f = ExposureForecast::new(
            camera,
            [k; 3],
            Material::Lambert(Lambert { kd: [kd; 3] }),
            "test",
            &BracketPolicy::default(),
            patch,
        );
        let m = f.material.clone();
        (f, m)
    }

    fn exposures(rate: f64, pose: &Pose) -> Vec<u32> {
        let (f, m) = forecast(rate);
        f.bracket(&m, pose, f.policy.initial_exposure_us).iter().map(|x| x.0).collect()
    }

    #[test]
    fn signal_rate_is_k_f_cos_theta_i() {
        let (f, m) = forecast(1e5);
        let p = Pose::new(60.0, 0.0, 20.0, 90.0);
        let r = f.signal_rate(&m, &p);
        assert!((r[0] - 1e5 * 0.5).abs() < 1e-6, "{r:?}");
    }

    #[test]
    fn brackets_follow_the_ladder_rules_worked_by_hand() {
        // Ladder 20, 39, 156, 625, 2500, 10 000, 40 000, 160 000, 640 000, 2 000 000 µs; start
        // at 10 ms. Rates in DN/s above dark at normal incidence.
        let normal = Pose::new(0.0, 0.0, 30.0, 0.0);
        // 1e5: 10 ms → 1000 DN valid, headroom 3700/1000 = 3.7 < 4 (no way up), floor margin
        // 50 → 2.5 ms: 250 DN valid. Two valid frames.
        assert_eq!(exposures(1e5, &normal), [2500, 10_000]);
        // 5e4: 10 ms → 500 DN, headroom 7.4 → 40 ms: 2000 DN valid.
        assert_eq!(exposures(5e4, &normal), [10_000, 40_000]);
        // 1e7: 10 ms, 2.5 ms and 625 µs saturate; 156 µs → 1560 DN valid (headroom 2.4);
        // 39 µs → 390 DN valid.
        assert_eq!(exposures(1e7, &normal), [39, 156, 625, 2500, 10_000]);
        // Black: the bracket climbs to the longest exposure.
        assert_eq!(exposures(0.0, &normal), [10_000, 40_000, 160_000, 640_000, 2_000_000]);
    }

    #[test]
    fn a_calibration_forecasts_a_command_camera_as_the_data_sheet_does_the_sim() {
        // The calibration's K equal to the simulated sensor's data-sheet K, and a command
        // camera described as the sim's sensor: the same brackets (the validated forecast).
        let mut config = RigConfig::default_rig();
        let policy = BracketPolicy::default();
        let sim = ExposureForecast::for_rig(&config, &policy).unwrap().unwrap();
        config.camera.backend = CameraBackend::Command;
        config.camera.command = Some("cam {exposure_us} {out}".into());
        config.camera.device.max_dn = sim.camera.max_dn;
        config.camera.device.dark_hint_dn = sim.camera.dark_hint_dn;
        config.camera.device.read_noise_dn = sim.camera.read_noise_dn;
        assert!(ExposureForecast::for_rig(&config, &policy).unwrap().is_none());
        let white = |k, overhead| Calibration {
            rig_constant: k,
            rig_constant_std: [0.0; 3],
            white_signal_rate: [1.0; 3],
            white_signal_std: [0.0; 3],
            albedo: [0.99; 3],
            albedo_std: [0.0; 3],
            white_pose: Pose::new(30.0, 0.0, 0.0, 0.0),
            exposures_us: vec![2500, 10_000],
            frame_overhead_s: overhead,
            when_unix_s: 0.0,
            pixel_map: None,
        };
        let cmd =
            ExposureForecast::from_calibration(&config, &policy, &white(sim.rig_constant, 0.031))
                .unwrap();
        assert_eq!(cmd.camera.frame_overhead_s, 0.031);
        let m = &sim.material;
        for pose in [Pose::new(20.0, 0.0, 20.0, 180.0), Pose::new(-50.0, 0.0, 70.0, 0.0)] {
            let states = |f: &ExposureForecast| {
                f.bracket(m, &pose, 10_000).iter().map(|x| x.0).collect::<Vec<_>>()
            };
            // Without the noise peak (a command camera's shot noise is not known) a frame the
            // peak would saturate may be judged valid; brackets differ by at most that rung.
            let (a, b) = (states(&sim), states(&cmd));
            assert!(a.iter().filter(|t| !b.contains(t)).count() <= 1, "{a:?} vs {b:?}");
        }
        // A 4× brighter rig (K × 4): every exposure a rung (×4) shorter, for a valid bracket.
        let bright = ExposureForecast::from_calibration(
            &config,
            &policy,
            &white(sim.rig_constant.map(|k| 4.0 * k), 0.0),
        )
        .unwrap();
        let pose = Pose::new(-50.0, 0.0, 70.0, 0.0);
        let a: Vec<u32> = cmd.bracket(m, &pose, 10_000).iter().map(|x| x.0).collect();
        let b: Vec<u32> = bright.bracket(m, &pose, 2500).iter().map(|x| x.0).collect();
        let rung = |t: &u32| cmd.ladder().iter().position(|r| r == t).unwrap();
        let down: Vec<u32> = a.iter().map(|t| cmd.ladder()[rung(t) - 1]).collect();
        assert!(a.len() >= 2 && rung(&a[0]) > 3, "{a:?}");
        assert_eq!(b, down, "{a:?} vs {b:?}");
    }

    #[test]
    fn the_noise_peak_can_saturate_a_frame_whose_mean_does_not() {
        // 9.4e4 DN/s for 40 ms → 3760 DN, below the 3800 DN threshold; with shot noise at 5 e⁻/DN over 1024 pixels the peak is
        // 3760 + √(2 ln 1024) · √(3760/5 + 4) ≈ 3760 + 3.72 · 27.5 ≈ 3862 ≥ 3800: saturated.
        let (mut f, m) = forecast(9.4e4);
        let p = Pose::new(0.0, 0.0, 30.0, 0.0);
        let quiet = f.bracket(&m, &p, 40_000);
        assert_eq!(quiet.first().map(|x| x.1[0]), Some(FrameState::Valid), "{quiet:?}");
        f.noise = Some((5.0, 1024));
        let noisy = f.bracket(&m, &p, 40_000);
        assert_eq!(
            noisy.iter().find(|x| x.0 == 40_000).map(|x| x.1[0]),
            Some(FrameState::Saturated)
        );
    }
}
