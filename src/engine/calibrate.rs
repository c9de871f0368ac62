//! The white-reference step of a run: mount (simulator) or ask for (hardware) the white
//! reference, move to the calibration pose, measure it `WHITE_REPEATS` times and combine the
//! measurements, restore the sample. Owns the step's sequence; the pose and repeats are
//! `measure::white`'s, the radiometry `measure`'s (`measure_pose`, `Calibration::from_white`).

use tokio::sync::watch;

use super::Command;
use crate::measure::{self, BracketPolicy, Calibration, DarkCache, PoseMeasurement};
use crate::rig::{Rig, RigError};

use super::EngineError;

pub use crate::measure::white::{WHITE_POSE, WHITE_PRESET, WHITE_REPEATS};

/// Measures the white reference and returns the calibration. On the simulator the white
/// reference is mounted through its API and the sample put back afterwards; on hardware the
/// user is asked (on stderr/stdin) to place it, and to put the sample back — refused with a
/// clear error, before anything moves, when stdin is not a terminal. Abort or e-stop
/// during the move to the white pose stops motion and returns `RigError::Stopped`.
pub async fn white_reference(
    rig: &mut Rig,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    control: &watch::Receiver<Command>,
) -> Result<Calibration, EngineError> {
    let albedo = rig.config().sample.white_reference_albedo;
    swap_white(rig, true)?;
    let result = measure_white(rig, policy, darks, albedo, control).await;
    swap_white(rig, false)?;
    result
}

async fn measure_white(
    rig: &mut Rig,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    albedo: f64,
    control: &watch::Receiver<Command>,
) -> Result<Calibration, EngineError> {
    let settled = rig.move_to(&WHITE_POSE, Some(control)).await?;
    let (camera, mut light) = rig.optics();
    let mut ms = Vec::with_capacity(WHITE_REPEATS);
    let mut start = policy.initial_exposure_us;
    for _ in 0..WHITE_REPEATS {
        let m = measure::measure_pose_from(camera, &mut light, policy, darks, start).await?;
        start = m.next_start_us().unwrap_or(start);
        ms.push(m);
    }
    let combined = combine(&ms).ok_or(EngineError::Measure(measure::MeasureError::NoFrames))?;
    let cal = Calibration::from_white(&combined, settled.actual, [albedo; 3], [0.0; 3])
        .map_err(measure::MeasureError::from)?;
    Ok(cal)
}

/// Independent measurements of one pose as one: per channel the inverse-variance weighted mean
/// rate and its standard error 1/√Σ(1/σ²) (plain mean and σ/√n where an error is 0); flags
/// of any; frames summed; the fewest valid frames; the first measurement's exposures.
pub fn combine(ms: &[PoseMeasurement]) -> Option<PoseMeasurement> {
    let first = ms.first()?;
    let mut out = first.clone();
    for c in 0..3 {
        let weighted = ms.iter().all(|m| m.std[c] > 0.0 && m.std[c].is_finite());
        let (rate, std) = if weighted {
            let w: f64 = ms.iter().map(|m| m.std[c].powi(-2)).sum();
            let r = ms.iter().map(|m| m.signal_rate[c] * m.std[c].powi(-2)).sum::<f64>() / w;
            (r, w.sqrt().recip())
        } else {
            let n = ms.len() as f64;
            let r = ms.iter().map(|m| m.signal_rate[c]).sum::<f64>() / n;
            (r, ms.iter().map(|m| m.std[c]).fold(0.0, f64::max) / n.sqrt())
        };
        out.signal_rate[c] = rate;
        out.std[c] = std;
        out.valid_frames[c] = ms.iter().map(|m| m.valid_frames[c]).min().unwrap_or(0);
    }
    out.flags = ms.iter().fold(0, |f, m| f | m.flags);
    out.frames = ms.iter().map(|m| m.frames).sum();
    out.dark_frames = ms.iter().map(|m| m.dark_frames).sum();
    out.rig_time = ms.iter().map(|m| m.rig_time).sum();
    Some(out)
}

fn swap_white(rig: &mut Rig, white: bool) -> Result<(), EngineError> {
    match rig.sim() {
        Some(sim) => {
            let what =
                if white { WHITE_PRESET.to_string() } else { rig.config().sim.material.clone() };
            sim.mount_resolved(&what).map_err(|e| EngineError::Rig(RigError::Sim(e.to_string())))
        }
        None => {
            use std::io::IsTerminal;
            let what = if white { "the white reference" } else { "the sample" };
            // Without an operator at a terminal (the daemon, a pipe) nobody can swap the
            // reference: calibrating whatever is on the stage would scale the run wrongly.
            let no_operator = || {
                EngineError::Io(format!(
                    "calibration needs an operator to place {what}, and stdin is not a terminal; \
                     run `gonio capture` in a terminal for a rig without a simulator"
                ))
            };
            if !std::io::stdin().is_terminal() {
                return Err(no_operator());
            }
            eprintln!("gonio: place {what} on the stage and press Enter");
            let mut line = String::new();
            let read = std::io::stdin().read_line(&mut line);
            match read {
                Ok(0) => Err(no_operator()),
                Ok(_) => Ok(()),
                Err(e) => Err(EngineError::Io(format!("reading the operator's Enter: {e}"))),
            }
        }
    }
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
}
