//! Validation of a parsed rig config: every number finite and in range, soft limits inside the
//! servo's tick range, IDs and coordinates unique, profiles representable in servo units.
//! Reports the first problem with its field path; locating it in the text is `locate`'s job.

use gonio_protocol::table::x_series;

use super::types::{
    AxisConfig, AxisMode, CameraBackend, Coordinate, RigConfig, SentinelEvery, SimNoise,
};
use crate::camera::{CameraError, CommandCameraConfig};

/// The servo's Profile Velocity ceiling (Velocity Limit, control table 44) and the Profile
/// Acceleration register's range (control table 108).
const MAX_PV: u32 = x_series::VELOCITY_LIMIT.max as u32;
const MAX_PA: u32 = x_series::PROFILE_ACCELERATION.max as u32;

/// Baud rates an X-series servo can be set to (Baud Rate, control table 8).
pub const SERVO_BAUD_RATES: [u32; 8] =
    [9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000];

/// A value the config may not have: the field path and what is wrong with it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct Invalid {
    pub field: String,
    pub message: String,
}

fn bad(field: impl Into<String>, message: impl Into<String>) -> Invalid {
    Invalid { field: field.into(), message: message.into() }
}

/// `value` must be finite and within `[lo, hi]`.
fn in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if !value.is_finite() {
        return Err(bad(field, format!("must be a finite number, got {value}")));
    }
    if value < lo || value > hi {
        return Err(bad(field, format!("must be within {lo}…{hi}, got {value}")));
    }
    Ok(())
}

/// Largest distance (mm) a light, camera or sample may have: 100 m, far past any rig, well
/// short of where squares overflow.
const MAX_DISTANCE_MM: f64 = 1e5;
/// Longest exposure a camera may be given: one hour, in µs.
const MAX_EXPOSURE_US: f64 = 3.6e9;

/// `value` must be finite, > 0 and at most `hi`.
fn positive_up_to(field: &str, value: f64, hi: f64) -> Result<(), Invalid> {
    positive(field, value)?;
    if value > hi {
        return Err(bad(field, format!("must be at most {hi}, got {value}")));
    }
    Ok(())
}

/// `value` must be finite and > 0.
fn positive(field: &str, value: f64) -> Result<(), Invalid> {
    if !value.is_finite() || value <= 0.0 {
        return Err(bad(field, format!("must be a finite number > 0, got {value}")));
    }
    Ok(())
}

pub fn validate(c: &RigConfig) -> Result<(), Invalid> {
    in_range("min_separation_deg", c.min_separation_deg, 0.0, 179.0)?;
    in_range("max_theta_deg", c.max_theta_deg, 1.0, 90.0)?;

    if c.bus.port.trim().is_empty() {
        return Err(bad("bus.port", "must be \"sim\" or a device path, got an empty string"));
    }
    if !SERVO_BAUD_RATES.contains(&c.bus.baud) {
        return Err(bad(
            "bus.baud",
            format!("{} is not an X-series baud rate (one of {:?})", c.bus.baud, SERVO_BAUD_RATES),
        ));
    }
    in_range("bus.adapter_latency_ms", c.bus.adapter_latency_ms, 0.0, 1000.0)?;
    in_range("bus.return_delay_us", c.bus.return_delay_us, 0.0, 508.0)?;
    if c.bus.retries > 100 {
        return Err(bad("bus.retries", format!("must be at most 100, got {}", c.bus.retries)));
    }

    if c.axes.is_empty() {
        return Err(bad("axis", "the rig has no [[axis]]"));
    }
    for (i, a) in c.axes.iter().enumerate() {
        validate_axis(&format!("axis[{i}]"), a)?;
        for (j, b) in c.axes[..i].iter().enumerate() {
            if a.id == b.id {
                return Err(bad(
                    format!("axis[{i}].id"),
                    format!("ID {} is already axis[{j}]'s", a.id),
                ));
            }
            if a.name == b.name {
                return Err(bad(
                    format!("axis[{i}].name"),
                    format!("`{}` is already axis[{j}]'s", a.name),
                ));
            }
            if a.coordinate == b.coordinate {
                return Err(bad(
                    format!("axis[{i}].coordinate"),
                    format!("{} is already set by axis[{j}] (`{}`)", a.coordinate, b.name),
                ));
            }
        }
        if a.id == c.light.id {
            return Err(bad(
                format!("axis[{i}].id"),
                format!("ID {} is the light controller's", a.id),
            ));
        }
    }
    for needed in [Coordinate::ThetaI, Coordinate::ThetaO] {
        if c.axis_for(needed).is_none() {
            return Err(bad("axis", format!("no axis sets {needed}; the rig needs one")));
        }
    }

    if c.light.id > 252 {
        return Err(bad("light.id", format!("must be 0…252, got {}", c.light.id)));
    }
    in_range("light.intensity", c.light.intensity, 0.0, 1.0)?;
    positive_up_to("light.distance_mm", c.light.distance_mm, MAX_DISTANCE_MM)?;

    positive_up_to("camera.distance_mm", c.camera.distance_mm, MAX_DISTANCE_MM)?;
    positive_up_to("camera.exposure_min_us", c.camera.exposure_min_us, MAX_EXPOSURE_US)?;
    positive_up_to("camera.exposure_max_us", c.camera.exposure_max_us, MAX_EXPOSURE_US)?;
    if c.camera.exposure_max_us < c.camera.exposure_min_us {
        return Err(bad(
            "camera.exposure_max_us",
            format!(
                "{} µs is below exposure_min_us = {} µs",
                c.camera.exposure_max_us, c.camera.exposure_min_us
            ),
        ));
    }
    validate_camera_device(c)?;

    positive_up_to("sample.size_mm", c.sample.size_mm, MAX_DISTANCE_MM)?;
    in_range("sample.white_reference_albedo", c.sample.white_reference_albedo, 1e-3, 1.0)?;
    positive("sample.calibration_max_age_h", c.sample.calibration_max_age_h)?;

    if c.sim.material.trim().is_empty() {
        return Err(bad("sim.material", "must name a preset or a material file"));
    }
    if let SimNoise::Level(l) = c.sim.noise {
        in_range("sim.noise", l, 0.0, 1e3)?;
    }
    if let Some((field, why)) = c.sim.light_drift.problem() {
        return Err(bad(format!("sim.light_drift.{field}"), why));
    }
    validate_capture(c)?;
    validate_measure(c)
}

/// `[measure]`: 1 ≤ cells ≤ `MAX_CELLS` (whether the region of interest has a pixel per cell
/// is the measurement's check, `measure::cells`).
fn validate_measure(c: &RigConfig) -> Result<(), Invalid> {
    let n = c.measure.cells;
    if !(1..=super::types::MAX_CELLS).contains(&n) {
        return Err(bad(
            "measure.cells",
            format!("{n} must lie in [1, {}] (cells along a side)", super::types::MAX_CELLS),
        ));
    }
    Ok(())
}

/// `[capture]`: a sentinel period of ≥ 1 pose or a positive number of minutes (at most a
/// week), and a sentinel pose with angles in range (reachability is checked against the rig
/// before a capture moves, like the plan's poses).
fn validate_capture(c: &RigConfig) -> Result<(), Invalid> {
    match c.capture.sentinel_every {
        Some(SentinelEvery::Poses(0)) => {
            return Err(bad("capture.sentinel_every", "must be at least 1 pose"));
        }
        Some(SentinelEvery::Minutes(m)) => {
            positive_up_to("capture.sentinel_every", m, 7.0 * 24.0 * 60.0)?;
        }
        _ => {}
    }
    if let Some((field, v, why)) = crate::pose::pose_problem(&c.capture.sentinel_pose) {
        return Err(bad(format!("capture.sentinel_pose.{field}"), format!("{v}: {why}")));
    }
    Ok(())
}

/// The command backend's part of `[camera]`: the command line (for `backend = "command"`) and
/// every setting, checked by the camera's own rules (`CommandCameraConfig::check`).
fn validate_camera_device(c: &RigConfig) -> Result<(), Invalid> {
    let named = |e: CameraError| match e {
        CameraError::BadConfig { field, reason } => bad(format!("camera.{field}"), reason),
        CameraError::BadCommand(reason) => bad("camera.command", reason),
        other => bad("camera", other.to_string()),
    };
    match (&c.camera.backend, &c.camera.command) {
        (CameraBackend::Command, None) => {
            Err(bad("camera.command", "backend \"command\" needs a command line"))
        }
        (CameraBackend::Command, Some(cmd)) if !cmd.contains("{out}") => {
            Err(bad("camera.command", "must contain the {out} placeholder"))
        }
        (CameraBackend::Command, Some(cmd)) => {
            let device =
                CommandCameraConfig { command: cmd.clone(), settings: c.camera.device.clone() };
            device.check().map_err(named)
        }
        (CameraBackend::Sim, _) => c.camera.device.check().map_err(named),
    }
}

fn validate_axis(p: &str, a: &AxisConfig) -> Result<(), Invalid> {
    if a.name.trim().is_empty() {
        return Err(bad(format!("{p}.name"), "must not be empty"));
    }
    if a.id > 252 {
        return Err(bad(format!("{p}.id"), format!("must be 0…252, got {}", a.id)));
    }
    positive(&format!("{p}.ticks_per_deg"), a.ticks_per_deg)?;
    in_range(&format!("{p}.repeatability_deg"), a.repeatability_deg, 0.0, 10.0)?;
    in_range(&format!("{p}.backlash_deg"), a.backlash_deg, 0.0, 10.0)?;
    if a.sign != 1 && a.sign != -1 {
        return Err(bad(format!("{p}.sign"), format!("must be 1 or -1, got {}", a.sign)));
    }
    let (lo, hi) = a.mode.tick_range();
    let mode = match a.mode {
        AxisMode::Position => "position",
        AxisMode::Extended => "extended",
    };
    if (a.zero_ticks as i64) < lo || (a.zero_ticks as i64) > hi {
        return Err(bad(
            format!("{p}.zero_ticks"),
            format!("{} is outside the servo's {mode}-mode range {lo}…{hi}", a.zero_ticks),
        ));
    }
    let span = if a.coordinate.is_azimuth() { 360.0 * 256.0 } else { 180.0 };
    in_range(&format!("{p}.soft_min_deg"), a.soft_min_deg, -span, span)?;
    in_range(&format!("{p}.soft_max_deg"), a.soft_max_deg, -span, span)?;
    if a.soft_min_deg >= a.soft_max_deg {
        return Err(bad(
            format!("{p}.soft_max_deg"),
            format!("{} is not above soft_min_deg = {}", a.soft_max_deg, a.soft_min_deg),
        ));
    }
    for (field, deg) in [("soft_min_deg", a.soft_min_deg), ("soft_max_deg", a.soft_max_deg)] {
        let ticks = a.zero_ticks as f64 + a.sign as f64 * deg * a.ticks_per_deg;
        if ticks < lo as f64 || ticks > hi as f64 {
            return Err(bad(
                format!("{p}.{field}"),
                format!(
                    "{deg}° is motor position {ticks:.0}, outside the servo's {mode}-mode range \
                     {lo}…{hi} (zero_ticks {}, {} ticks/°)",
                    a.zero_ticks, a.ticks_per_deg
                ),
            ));
        }
    }
    positive(&format!("{p}.profile_velocity_deg_s"), a.profile_velocity_deg_s)?;
    let pv = a.profile_velocity_units();
    if !(1..=MAX_PV).contains(&pv) {
        return Err(bad(
            format!("{p}.profile_velocity_deg_s"),
            format!(
                "{} °/s at the arm is {pv} Profile Velocity units at the motor; the servo takes \
                 1…{}",
                a.profile_velocity_deg_s, MAX_PV
            ),
        ));
    }
    in_range(&format!("{p}.profile_accel_deg_s2"), a.profile_accel_deg_s2, 0.0, f64::MAX)?;
    let pa = a.profile_acceleration_units();
    if a.profile_accel_deg_s2 > 0.0 && !(1..=MAX_PA).contains(&pa) {
        return Err(bad(
            format!("{p}.profile_accel_deg_s2"),
            format!(
                "{} °/s² at the arm is {pa} Profile Acceleration units at the motor; the servo \
                 takes 1…{} (or 0 for a rectangular profile)",
                a.profile_accel_deg_s2, MAX_PA
            ),
        ));
    }
    in_range(&format!("{p}.settle_ms"), a.settle_ms, 0.0, 60_000.0)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::config::{default_config_toml, RigConfig};

    #[test]
    fn calibration_max_age_defaults_to_a_day_and_must_be_positive() {
        let without: String = default_config_toml()
            .lines()
            .filter(|l| !l.starts_with("calibration_max_age_h"))
            .map(|l| format!("{l}\n"))
            .collect();
        let c = RigConfig::from_toml_str(&without, "rig.toml").unwrap();
        assert_eq!(c.sample.calibration_max_age_h, 24.0);
        for bad in ["0.0", "-1.0", "nan"] {
            let text = default_config_toml()
                .replace("calibration_max_age_h = 24.0", &format!("calibration_max_age_h = {bad}"));
            assert_ne!(text, default_config_toml());
            let e = RigConfig::from_toml_str(&text, "rig.toml").unwrap_err().to_string();
            assert!(e.contains("sample.calibration_max_age_h") && e.contains("rig.toml"), "{e}");
        }
    }
}

#[cfg(test)]
mod bounds_tests {
    use super::*;

    #[test]
    fn distances_and_exposures_have_an_upper_bound() {
        let mut c = RigConfig::default_rig();
        c.light.distance_mm = 1e300;
        assert_eq!(validate(&c).unwrap_err().field, "light.distance_mm");
        let mut c = RigConfig::default_rig();
        c.camera.exposure_max_us = 1e12;
        let e = validate(&c).unwrap_err();
        assert!(e.field == "camera.exposure_max_us" && e.message.contains("at most"), "{e}");
        assert!(validate(&RigConfig::default_rig()).is_ok());
    }
}

#[cfg(test)]
mod capture_tests {
    use crate::config::{default_config_toml, RigConfig, SentinelEvery, DEFAULT_SENTINEL_POSE};

    fn with(table: &str) -> Result<RigConfig, String> {
        let text = format!("{}\n[capture]\n{table}\n", default_config_toml());
        RigConfig::from_toml_str(&text, "rig.toml").map_err(|e| e.to_string())
    }

    #[test]
    fn sentinel_every_takes_poses_or_minutes_and_names_the_field() {
        let c = RigConfig::default_rig();
        assert_eq!(
            (c.capture.sentinel_every, c.capture.sentinel_pose),
            (None, DEFAULT_SENTINEL_POSE)
        );
        assert_eq!(
            with("sentinel_every = 20").unwrap().capture.sentinel_every,
            Some(SentinelEvery::Poses(20))
        );
        assert_eq!(
            with("sentinel_every = \"20 poses\"").unwrap().capture.sentinel_every,
            Some(SentinelEvery::Poses(20))
        );
        assert_eq!(
            with("sentinel_every = \"15 min\"").unwrap().capture.sentinel_every,
            Some(SentinelEvery::Minutes(15.0))
        );
        for (bad, needle) in [
            ("sentinel_every = 0", "capture.sentinel_every"),
            ("sentinel_every = -3", "not a number of poses"),
            ("sentinel_every = \"0 min\"", "capture.sentinel_every"),
            ("sentinel_every = \"soon\"", "\"soon\""),
            (
                "sentinel_pose = { theta_i_deg = 40.0, phi_i_deg = 0.0, theta_o_deg = nan, phi_o_deg = 0.0 }",
                "capture.sentinel_pose.theta_o_deg",
            ),
        ] {
            let e = with(bad).unwrap_err();
            assert!(e.contains(needle) && e.contains("rig.toml"), "{bad}: {e}");
        }
        // The default serializes without a [capture] table; a set one round-trips.
        let c = with("sentinel_every = \"15 min\"").unwrap();
        let text = toml::to_string(&c).unwrap();
        assert!(!toml::to_string(&RigConfig::default_rig()).unwrap().contains("[capture]"));
        assert_eq!(RigConfig::from_toml_str(&text, "again").unwrap(), c);
    }
}
