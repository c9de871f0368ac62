//! The async measurement of one pose over a `Camera` and a `Light`: walk the bracket with the
//! light on, take any missing dark frames with the light off, re-judge, extend if needed, merge.
//! Also the white-reference calibration built on it. Pure logic lives in `bracket`/`hdr`.

use std::collections::{BTreeMap, BTreeSet};

use tokio::time::{Duration, Instant};

use super::bracket::BracketSearch;
use super::calibration::Calibration;
use super::dark::DarkCache;
use super::hdr::{judge, merge, Exposed};
use super::policy::BracketPolicy;
use super::{Light, MeasureError, PoseMeasurement};
use crate::camera::{Camera, Frame};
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
/// that has no fresh cached dark; light on; re-judge with the measured darks and capture more if
/// the bracket now wants more; merge (`hdr::merge`). Leaves the light on. Terminates: at most
/// `max_frames` lit frames and one dark measurement per rung used.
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

    set_light(light, true).await?;
    loop {
        while let Some(rung) = search.next_rung() {
            let frame = camera.capture(ladder[rung]).await?;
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
        if missing.is_empty() {
            break;
        }
        set_light(light, false).await?;
        for &r in &missing {
            darks.measure(camera, ladder[r], policy.dark_frames).await?;
            dark_frames += policy.dark_frames;
            darks_measured.insert(r);
        }
        set_light(light, true).await?;
        for (&r, f) in &frames {
            let dark = darks.estimate(ladder[r], info.dark_hint_dn, info.read_noise_dn);
            search.record(r, judge(f, &dark, &th));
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
        rig_time: began.elapsed(),
    })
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
