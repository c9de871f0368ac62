//! The white-reference step of a run: ask the operator for the white reference (the
//! simulator mounts it through its API), move to the calibration pose, measure it
//! `WHITE_REPEATS` times and combine the measurements, ask for the sample back; and the same
//! step on its own (`gonio calibrate`). Owns the step's sequence and the waits for the operator
//! (light off, nothing moving, abort honoured); the pose and repeats are `measure::white`'s, the
//! radiometry `measure`'s (`measure_pose`, `Calibration::from_white`).

use tokio::sync::broadcast;

use super::{Command, Event, JobControl};
use crate::measure::{self, BracketPolicy, Calibration, DarkCache, PoseMeasurement};
use crate::operator::{Operator, Step};
use crate::rig::{Rig, RigError};

use super::EngineError;

pub use crate::measure::white::{WHITE_POSE, WHITE_REPEATS};

/// Measures the white reference and returns the calibration: the operator mounts it (asked
/// with the light off and nothing moving), the rig measures it at `WHITE_POSE`, the operator
/// puts the sample back. An operator that acts at once (the simulator) also puts the sample
/// back after a failed measurement; a person is not kept waiting for a failed job. Abort or
/// e-stop during a wait or the move stops motion and returns `RigError::Stopped`.
pub async fn white_reference(
    rig: &mut Rig,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    control: &JobControl,
    events: &broadcast::Sender<Event>,
    operator: &mut dyn Operator,
) -> Result<Calibration, EngineError> {
    let albedo = rig.config().sample.white_reference_albedo;
    ask(rig, operator, Step::MountWhiteReference, control, events).await?;
    let result = measure_white(rig, policy, darks, albedo, control).await;
    if result.is_ok() || operator.immediate() {
        ask(rig, operator, Step::MountSample, control, events).await?;
    }
    result
}

/// `gonio calibrate`: the white-reference step on its own, on a rig opened for it. Refused
/// before anything moves when `operator` cannot perform the steps; the light is off after.
pub async fn calibrate(
    rig: &mut Rig,
    operator: &mut dyn Operator,
    control: &JobControl,
    events: &broadcast::Sender<Event>,
) -> Result<Calibration, EngineError> {
    operator.ready(Step::MountWhiteReference)?;
    rig.prepare(true).await?;
    let policy = BracketPolicy::default();
    let mut darks = DarkCache::default();
    let result = white_reference(rig, &policy, &mut darks, control, events, operator).await;
    if result.is_err() {
        if let Err(e) = rig.stop_motion().await {
            tracing::warn!("could not stop motion after an error: {e}");
        }
    }
    let off = light_off(rig).await;
    let cal = result?;
    off?;
    Ok(cal)
}

/// Asks `operator` to do `step` and waits — light off, no motion command sent — until it is
/// done, or the job is aborted or e-stopped (`RigError::Stopped`).
async fn ask(
    rig: &mut Rig,
    operator: &mut dyn Operator,
    step: Step,
    control: &JobControl,
    events: &broadcast::Sender<Event>,
) -> Result<(), EngineError> {
    let mut rx = control.subscribe();
    if matches!(*rx.borrow(), Command::Abort | Command::EStop) {
        return Err(RigError::Stopped.into());
    }
    light_off(rig).await?;
    // Nobody is waited for when the operator acts at once (the simulator): no wait to report.
    let reported = !operator.immediate();
    if reported {
        let instruction = step.instruction().to_string();
        let _ = events.send(Event::WaitingForOperator { step, instruction });
    }
    tokio::select! {
        r = operator.perform(step) => r?,
        _ = rx.wait_for(|c| matches!(c, Command::Abort | Command::EStop)) => {
            return Err(RigError::Stopped.into());
        }
    }
    if reported {
        let _ = events.send(Event::OperatorDone { step });
    }
    Ok(())
}

/// Switches the light off (and says so when it cannot).
pub(super) async fn light_off(rig: &mut Rig) -> Result<(), EngineError> {
    let (_, mut light) = rig.optics();
    measure::Light::set_on(&mut light, false)
        .await
        .map_err(|e| EngineError::Io(format!("switching the light off: {e}")))
}

async fn measure_white(
    rig: &mut Rig,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    albedo: f64,
    control: &JobControl,
) -> Result<Calibration, EngineError> {
    let rx = control.subscribe();
    let settled = rig.move_to(&WHITE_POSE, Some(&rx)).await?;
    let (camera, mut light) = rig.optics();
    let mut ms = Vec::with_capacity(WHITE_REPEATS);
    let mut start = policy.initial_exposure_us;
    for _ in 0..WHITE_REPEATS {
        let m = measure::measure_pose_from(camera, &mut light, policy, darks, start).await?;
        start = m.next_start_us().unwrap_or(start);
        ms.push(m);
    }
    let combined = combine(&ms).ok_or(EngineError::Measure(measure::MeasureError::NoFrames))?;
    let angles = measure::AngleModel::from_config(rig.config());
    let mut cal = Calibration::from_white(&combined, settled.actual, [albedo; 3], [0.0; 3])
        .map_err(measure::MeasureError::from)?
        .with_white_angle_std(angles.theta_i_total_std().to_degrees());
    if let Some(cells) = measure::cells::Cells::of(rig.config())? {
        cal.pixel_map = cells.check_map(&combined, &settled.actual);
    }
    Ok(cal)
}

/// Repeated measurements of one pose as one: per channel the inverse-variance weighted mean
/// rate (plain mean where an error is 0); flags of any; frames summed; the fewest valid frames;
/// the first measurement's exposures.
///
/// Its standard error. Each repeat's σ_i holds its dark frames' share d_i
/// (`budget_inputs.dark_std`). Repeats of one bracket (the same exposures) subtract the same
/// cached darks (`DarkCache`), so that share is common to them and does not average away:
///
///   σ² = Σ w_i² (σ_i² − d_i²) / W² + (Σ w_i d_i / W)²,   w_i = 1/σ_i², W = Σ w_i,
///
/// and the combined dark share is Σ w_i d_i / W. Repeats of different brackets have darks of
/// their own: d_i is then independent too, σ = 1/√W. (Plain mean: σ_max/√n, the dark share
/// likewise.)
pub fn combine(ms: &[PoseMeasurement]) -> Option<PoseMeasurement> {
    let first = ms.first()?;
    let mut out = first.clone();
    let shared_darks = ms.iter().all(|m| m.exposures_us == first.exposures_us);
    for c in 0..3 {
        let weighted = ms.iter().all(|m| m.std[c] > 0.0 && m.std[c].is_finite());
        let n = ms.len() as f64;
        let w: Vec<f64> =
            ms.iter().map(|m| if weighted { m.std[c].powi(-2) } else { 1.0 }).collect();
        let total: f64 = w.iter().sum();
        let rate = ms.iter().zip(&w).map(|(m, w)| w * m.signal_rate[c]).sum::<f64>() / total;
        let dark = |m: &PoseMeasurement| m.budget_inputs.dark_std[c].clamp(0.0, m.std[c]);
        let (std, dark_std) = if !weighted {
            let worst = ms.iter().map(|m| m.std[c]).fold(0.0, f64::max);
            let d = ms.iter().map(dark).fold(0.0, f64::max);
            if shared_darks {
                (((worst * worst - d * d) / n + d * d).sqrt(), d)
            } else {
                (worst / n.sqrt(), d / n.sqrt())
            }
        } else if shared_darks {
            let own: f64 = ms
                .iter()
                .zip(&w)
                .map(|(m, w)| w * w * (m.std[c].powi(2) - dark(m).powi(2)))
                .sum::<f64>()
                / (total * total);
            let d = ms.iter().zip(&w).map(|(m, w)| w * dark(m)).sum::<f64>() / total;
            ((own + d * d).sqrt(), d)
        } else {
            let d2 = ms.iter().zip(&w).map(|(m, w)| (w * dark(m)).powi(2)).sum::<f64>();
            (total.sqrt().recip(), d2.sqrt() / total)
        };
        out.signal_rate[c] = rate;
        out.std[c] = std;
        out.budget_inputs.dark_std[c] = dark_std;
        out.valid_frames[c] = ms.iter().map(|m| m.valid_frames[c]).min().unwrap_or(0);
    }
    out.flags = ms.iter().fold(0, |f, m| f | m.flags);
    out.frames = ms.iter().map(|m| m.frames).sum();
    out.dark_frames = ms.iter().map(|m| m.dark_frames).sum();
    out.rig_time = ms.iter().map(|m| m.rig_time).sum();
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn m(rate: f64, std: f64) -> PoseMeasurement {
        PoseMeasurement {
            signal_rate: [rate; 3],
            std: [std; 3],
            flags: 0,
            exposures_us: vec![1000, 4000],
            frames: 2,
            dark_frames: 4,
            valid_frames: [2; 3],
            patch_spread: [0.0; 3],
            budget_inputs: Default::default(),
            frame_states: Vec::new(),
            frame_overhead_s: 0.0,
            rig_time: Duration::from_millis(50),
        }
    }

    #[test]
    fn combining_is_the_inverse_variance_mean() {
        // 10 ± 1 and 13 ± 2: weights 1 and 1/4 → (10 + 13/4)/(5/4) = 10.6, σ = 1/√1.25.
        let c = combine(&[m(10.0, 1.0), m(13.0, 2.0)]).unwrap();
        assert!((c.signal_rate[1] - 10.6).abs() < 1e-12);
        assert!((c.std[2] - 1.25f64.sqrt().recip()).abs() < 1e-12);
        assert_eq!((c.frames, c.dark_frames, c.rig_time), (4, 8, Duration::from_millis(100)));
        // Eight equal measurements: σ/√8.
        let c = combine(&vec![m(5.0, 0.8); 8]).unwrap();
        assert!((c.std[0] - 0.8 / 8f64.sqrt()).abs() < 1e-12);
        assert!(combine(&[]).is_none());
    }

    #[test]
    fn a_dark_shared_by_the_repeats_does_not_average_away() {
        // Eight repeats of one bracket, σ 0.8 each of which 0.3 is the (shared) dark's:
        // σ² = (0.8² − 0.3²)/8 + 0.3².
        let mut one = m(5.0, 0.8);
        one.budget_inputs.dark_std = [0.3; 3];
        let c = combine(&vec![one.clone(); 8]).unwrap();
        let want = ((0.64 - 0.09) / 8.0 + 0.09f64).sqrt();
        assert!((c.std[1] - want).abs() < 1e-12, "{} vs {want}", c.std[1]);
        assert!((c.budget_inputs.dark_std[0] - 0.3).abs() < 1e-12);
        // Repeats of different brackets have their own darks: all of σ averages, 0.8/√2.
        let mut other = one.clone();
        other.exposures_us = vec![2000, 8000];
        let c = combine(&[one, other]).unwrap();
        assert!((c.std[2] - 0.8 / 2f64.sqrt()).abs() < 1e-12);
        assert!((c.budget_inputs.dark_std[2] - 0.3 / 2f64.sqrt()).abs() < 1e-12);
    }
}
