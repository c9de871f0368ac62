//! Unit conversions between raw X-series values and physical units: position ticks (4096 per
//! revolution) ↔ degrees, Profile Velocity (0.229 rpm) ↔ deg/s, Profile Acceleration
//! (214.577 rev/min²) ↔ deg/s². Motor shaft units only; gear ratios are the rig's business.

/// Position ticks per motor revolution.
pub const TICKS_PER_REV: f64 = 4096.0;
/// Degrees per tick (360 / 4096 ≈ 0.088°).
pub const DEG_PER_TICK: f64 = 360.0 / TICKS_PER_REV;
/// One Profile Velocity / Velocity Limit unit in rpm.
pub const VELOCITY_UNIT_RPM: f64 = 0.229;
/// One Profile Velocity unit in deg/s: 0.229 rev/min × 360°/rev ÷ 60 s/min = 1.374 deg/s.
pub const VELOCITY_UNIT_DEG_S: f64 = VELOCITY_UNIT_RPM * 360.0 / 60.0;
/// One Profile Acceleration unit in rev/min².
pub const ACCELERATION_UNIT_REV_MIN2: f64 = 214.577;
/// One Profile Acceleration unit in deg/s²: 214.577 rev/min² × 360°/rev ÷ 3600 s²/min²
/// = 21.4577 deg/s².
pub const ACCELERATION_UNIT_DEG_S2: f64 = ACCELERATION_UNIT_REV_MIN2 * 360.0 / 3600.0;

/// Rounds half away from zero and saturates to i32 (no_std has no `f64::round`).
fn round_i32(x: f64) -> i32 {
    let r = if x >= 0.0 { x + 0.5 } else { x - 0.5 };
    r as i32 // `as` saturates; NaN gives 0
}

/// Ticks → degrees of motor rotation: deg = ticks × 360 / 4096.
pub fn ticks_to_deg(ticks: f64) -> f64 {
    ticks * DEG_PER_TICK
}

/// Degrees → ticks, unrounded: ticks = deg × 4096 / 360.
pub fn deg_to_ticks(deg: f64) -> f64 {
    deg / DEG_PER_TICK
}

/// Degrees → the nearest tick (half away from zero, saturating).
pub fn deg_to_ticks_round(deg: f64) -> i32 {
    round_i32(deg_to_ticks(deg))
}

/// Profile Velocity units → deg/s (× 1.374).
pub fn velocity_units_to_deg_s(units: f64) -> f64 {
    units * VELOCITY_UNIT_DEG_S
}

/// deg/s → Profile Velocity units, unrounded.
pub fn deg_s_to_velocity_units(deg_s: f64) -> f64 {
    deg_s / VELOCITY_UNIT_DEG_S
}

/// Profile Acceleration units → deg/s² (× 21.4577).
pub fn acceleration_units_to_deg_s2(units: f64) -> f64 {
    units * ACCELERATION_UNIT_DEG_S2
}

/// deg/s² → Profile Acceleration units, unrounded.
pub fn deg_s2_to_acceleration_units(deg_s2: f64) -> f64 {
    deg_s2 / ACCELERATION_UNIT_DEG_S2
}

/// deg/s → the nearest Profile Velocity unit (≥ 0 callers' business; saturating).
pub fn deg_s_to_velocity_units_round(deg_s: f64) -> i32 {
    round_i32(deg_s_to_velocity_units(deg_s))
}

/// deg/s² → the nearest Profile Acceleration unit (saturating).
pub fn deg_s2_to_acceleration_units_round(deg_s2: f64) -> i32 {
    round_i32(deg_s2_to_acceleration_units(deg_s2))
}
