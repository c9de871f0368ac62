//! A measured pose into the run: its value and uncertainty budget (and its cells') from the
//! measurement, committed with its logged events in one transaction — one fsync — then its
//! events emitted. Owns that step; the measurement is `measure`'s, the rows `store`'s.

use std::time::Instant;

use super::pose::Done;
use super::{delta, log_to, Session};
use crate::bus::BusCounters;
use crate::engine::{EngineError, Event};
use crate::measure::{Calibration, PoseMeasurement};
use crate::sample::{flags, Sample};

/// The sample of a measured pose committed to the run file with its cells and its logged
/// events in one transaction (one fsync), then its events emitted.
pub(super) fn commit(
    s: &mut Session<'_>,
    calibration: &Calibration,
    next_exposure: &mut u32,
    c: &Done,
    m: PoseMeasurement,
    total: usize,
) -> Result<(), EngineError> {
    let (index, pose, settled) = (c.index, &c.pose, &c.settled);
    s.exposure_s += m.exposures_us.iter().map(|&t| f64::from(t) * 1e-6).sum::<f64>();
    s.frames += m.frames;
    s.dark_frames += m.dark_frames;
    *next_exposure = m.next_start_us().unwrap_or(*next_exposure);
    s.guess.clone_from(&m.exposures_us);
    let t_value = Instant::now();
    // What the run's log records of this pose, committed with it.
    let mut logged: Vec<(&str, String, serde_json::Value)> = Vec::new();
    let mut f = [0.0; 3];
    let mut budget = crate::measure::Budget::default();
    let mut sample_flags = m.flags;
    match calibration.brdf_at(&m, &settled.actual) {
        Ok((v, _)) => {
            f = v;
            let angles = crate::measure::AngleModel::from_config(s.rig.config());
            budget = crate::measure::budget::of(&m, calibration, &settled.actual, f, &angles);
            sample_flags |= crate::measure::budget::flags(&m)
                | crate::measure::budget::angle_flags(&angles, &settled.actual, f, &budget);
        }
        Err(e) => {
            sample_flags |= flags::NO_VALUE;
            logged.push(("warning", format!("plan index {index}: {e}"), serde_json::Value::Null));
        }
    }
    let sample = Sample {
        plan_index: index as u32,
        nominal: *pose,
        measured: settled.actual,
        brdf: f,
        std: budget.independent(),
        flags: sample_flags,
        rig_time_s: s.rig_offset + s.rig_time(),
        budget,
    };
    let cell_samples = match &s.cells {
        Some(cells) => {
            let angles = crate::measure::AngleModel::from_config(s.rig.config());
            let t = sample.rig_time_s;
            cells.samples(&m, calibration, index as u32, pose, &settled.actual, t, &angles)?
        }
        None => Vec::new(),
    };
    let bus_trouble = bus_trouble(index, delta(s.rig.bus().counters(), c.bus_before));
    logged.extend(bus_trouble.clone());
    let t_store = Instant::now();
    s.wall.value_s += (t_store - t_value).as_secs_f64();
    s.store.atomically(|store| {
        store.commit_pose(&sample, &cell_samples)?;
        for (kind, message, data) in &logged {
            log_to(store, kind, message, data);
        }
        Ok(())
    })?;
    let done = s.store.measured_count()? as usize;
    s.wall.store_s += t_store.elapsed().as_secs_f64();
    if let Some((_, message, _)) = bus_trouble {
        s.emit(Event::Warning { message });
    }
    if sample_flags != 0 {
        let message =
            format!("plan index {index}: {}", crate::measure::describe_flags(sample_flags));
        s.emit(Event::Warning { message });
    }
    let rig_time_s = s.rig_time();
    let eta_rig_s = if done > 0 { rig_time_s / done as f64 * (total - done) as f64 } else { 0.0 };
    s.emit(Event::Sample(sample));
    s.emit(Event::Progress {
        done,
        total,
        rig_time_s,
        wall_time_s: s.wall_start.elapsed().as_secs_f64(),
        eta_rig_s,
    });
    Ok(())
}

/// The `bus_retry` event of the retries and timeouts one pose needed, when it needed any
/// (logged with the pose, and reported as a warning).
fn bus_trouble(index: usize, d: BusCounters) -> Option<(&'static str, String, serde_json::Value)> {
    if d.retries == 0 && d.timeouts == 0 {
        return None;
    }
    let message = format!(
        "plan index {index}: {} bus retries ({} timeouts, {} CRC errors, {} other framing errors)",
        d.retries, d.timeouts, d.crc_errors, d.decode_errors
    );
    Some(("bus_retry", message, serde_json::json!({ "plan_index": index, "bus": d })))
}
