//! The async measurement of one pose over a `Camera` and a `Light`: walk the bracket with the
//! light on, take any missing dark frames with the light off, re-judge, extend if needed, merge.
//! Also the white-reference calibration built on it. Pure logic lives in `bracket`/`hdr`.

use std::collections::{BTreeMap, BTreeSet};

use tokio::time::{Duration, Instant};

use super::bracket::BracketSearch;
use super::calibration::Calibration;
use super::dark::DarkCache;
use super::datacheck::check_linearity;
use super::hdr::{judge, merge, Exposed, FrameState, Judgement, MergeSettings};
use super::policy::BracketPolicy;
use super::{Light, MeasureError, PoseMeasurement};
use crate::camera::{Camera, CameraInfo, Frame};
use crate::pose::Pose;

async fn set_light<L: Light>(light: &mut L, on: bool) -> Result<(), MeasureError> {
    light.set_on(on).await.map_err(|e| MeasureError::Light(Box::new(e)))
}

/// Measures the pose the rig is at, starting the bracket at `policy.initial_exposure_us`.
pub async fn measure_pose<L: Light>(
    camera: &mut Camera,
    light: &mut L,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
) -> Result<PoseMeasurement, MeasureError> {
    measure_pose_from(camera, light, policy, darks, policy.initial_exposure_us).await
}

/// Measures the pose the rig is at, starting the bracket at the ladder rung nearest `start_us`
/// (e.g. the previous pose's `next_start_us()`).
///
/// Steps: light on; capture rung by rung as `BracketSearch` asks, judging each frame against the
/// best dark known so far; light off and take `policy.dark_frames` dark frames for every rung used
/// that has no fresh cached dark; light on; re-judge with the measured darks and the bracket's
/// linearity (`rejudge`) and capture more if the bracket now wants more; merge (`hdr::merge`).
/// Leaves the light on. Terminates: every round but the last captures a frame, at most
/// `max_frames` lit frames, and one dark measurement per rung used.
pub async fn measure_pose_from<L: Light>(
    camera: &mut Camera,
    light: &mut L,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    start_us: u32,
) -> Result<PoseMeasurement, MeasureError> {
    policy.validate()?;
    let began = Instant::now();
    let info = camera.info();
    let th = policy.merge_settings(info.max_dn);
    let ladder = policy.ladder();
    let start = BracketPolicy::rung_near(&ladder, start_us);
    let mut search =
        BracketSearch::new(ladder.clone(), start, policy.min_valid_frames, policy.max_frames);
    let max_age = policy.dark_max_age_s.map(Duration::from_secs_f64);
    let mut frames: BTreeMap<usize, Frame> = BTreeMap::new();
    let mut darks_measured: BTreeSet<usize> = BTreeSet::new();
    let mut dark_frames = 0;

    let mut overhead = Overhead::default();
    set_light(light, true).await?;
    loop {
        while let Some(rung) = search.next_rung() {
            let shot = Instant::now();
            let frame = camera.capture(ladder[rung]).await?;
            overhead.add(shot.elapsed(), ladder[rung], 1);
            if let Some(first) = frames.values().next() {
                if first.dimensions() != frame.dimensions() {
                    return Err(MeasureError::FrameSize {
                        expected: first.dimensions(),
                        found: frame.dimensions(),
                    });
                }
            }
            let dark = darks.estimate(ladder[rung], info.dark_hint_dn, info.read_noise_dn);
            search.record(rung, judge(&frame, &dark, &th));
            frames.insert(rung, frame);
        }
        let missing: Vec<usize> = frames
            .keys()
            .copied()
            .filter(|&r| !darks_measured.contains(&r) && !darks.is_fresh(ladder[r], max_age))
            .collect();
        if !missing.is_empty() {
            set_light(light, false).await?;
            for &r in &missing {
                let shots = Instant::now();
                darks.measure(camera, ladder[r], policy.dark_frames).await?;
                overhead.add(shots.elapsed(), ladder[r], policy.dark_frames.max(1));
                dark_frames += policy.dark_frames;
                darks_measured.insert(r);
            }
            set_light(light, true).await?;
        }
        rejudge(&mut search, &frames, darks, &ladder, &th, &info);
        if search.next_rung().is_none() {
            break;
        }
    }

    let mut exposed = Vec::with_capacity(frames.len());
    for (&r, frame) in &frames {
        // Every rung used has a dark now: measured above, or fresh in the cache.
        let dark = darks.get(ladder[r]).ok_or(MeasureError::NoFrames)?;
        exposed.push(Exposed { exposure_us: ladder[r], frame, dark });
    }
    let merged = merge(&exposed, &th)?;
    let exposures_us: Vec<u32> = exposed.iter().map(|e| e.exposure_us).collect();
    Ok(PoseMeasurement {
        signal_rate: merged.signal_rate,
        std: merged.std,
        flags: merged.flags,
        frames: exposures_us.len(),
        frame_states: exposures_us.iter().copied().zip(merged.states.iter().copied()).collect(),
        exposures_us,
        dark_frames,
        valid_frames: merged.valid_frames,
        patch_spread: merged.patch_spread,
        frame_overhead_s: overhead.per_frame_s(),
        rig_time: began.elapsed(),
        budget_inputs: merged.inputs,
    })
}

/// Judges every frame again with the best darks known (measured ones by now), then the
/// bracket's linearity (`datacheck::check_linearity`): a frame it demotes is recorded as
/// nonlinear with no headroom in that channel, so the search looks below it instead.
fn rejudge(
    search: &mut BracketSearch,
    frames: &BTreeMap<usize, Frame>,
    darks: &DarkCache,
    ladder: &[u32],
    th: &MergeSettings,
    info: &CameraInfo,
) {
    let known: Vec<_> = frames
        .keys()
        .map(|&r| darks.estimate(ladder[r], info.dark_hint_dn, info.read_noise_dn))
        .collect();
    let exposed: Vec<Exposed<'_>> = frames
        .iter()
        .zip(&known)
        .map(|((&r, frame), dark)| Exposed { exposure_us: ladder[r], frame, dark })
        .collect();
    let mut judged: Vec<Judgement> = exposed.iter().map(|e| judge(e.frame, e.dark, th)).collect();
    let mut states: Vec<[FrameState; 3]> = judged.iter().map(|j| j.states).collect();
    check_linearity(&exposed, &mut states, th.noise_bin_px);
    for ((&r, j), s) in frames.keys().zip(&mut judged).zip(&states) {
        for (c, state) in s.iter().enumerate() {
            if *state == FrameState::Nonlinear {
                j.states[c] = FrameState::Nonlinear;
                j.headroom[c] = j.headroom[c].min(1.0);
            }
        }
        search.record(r, *j);
    }
}

/// Rig time the camera took beyond the exposures, over every frame of a measurement.
#[derive(Default)]
struct Overhead {
    beyond_s: f64,
    frames: usize,
}

impl Overhead {
    /// `n` frames of `exposure_us` that took `took` in all.
    fn add(&mut self, took: Duration, exposure_us: u32, n: usize) {
        self.beyond_s += took.as_secs_f64() - n as f64 * f64::from(exposure_us) * 1e-6;
        self.frames += n;
    }

    /// Mean seconds per frame beyond its exposure (0 without frames; never negative).
    fn per_frame_s(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            (self.beyond_s / self.frames as f64).max(0.0)
        }
    }
}

/// Calibrates against the white reference the rig has mounted and placed at `white_pose`
/// (actual encoder angles): measures it like any pose and builds the `Calibration`
/// (`Calibration::from_white`). Returns the measurement too, for the event log.
pub async fn calibrate<L: Light>(
    camera: &mut Camera,
    light: &mut L,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    white_pose: Pose,
    albedo: [f64; 3],
    albedo_std: [f64; 3],
) -> Result<(Calibration, PoseMeasurement), MeasureError> {
    let m = measure_pose(camera, light, policy, darks).await?;
    let cal = Calibration::from_white(&m, white_pose, albedo, albedo_std)?;
    Ok((cal, m))
}
