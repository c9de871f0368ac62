//! Move timing of X-series servos: the trapezoidal velocity profile from Profile Velocity and
//! Profile Acceleration (in the servo's units, at the motor), per axis and per move (all axes
//! move at once: the slowest decides) plus settling. Used by the planner's estimate and ordering
//! and by the engine's settle timeout. Does not talk to the bus or know poses.

use std::time::Duration;

use gonio_protocol::units::{ACCELERATION_UNIT_REV_MIN2, TICKS_PER_REV, VELOCITY_UNIT_RPM};

use crate::config::{AxisConfig, RigConfig};

/// One axis's motion as the servo executes it: the quantized profile registers and settling.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisMotion {
    /// Profile Velocity register value (0.229 rpm units).
    pub profile_velocity: u32,
    /// Profile Acceleration register value (214.577 rev/min² units); 0 = rectangular profile.
    pub profile_acceleration: u32,
    /// Wait after the axis stops.
    pub settle: Duration,
}

impl AxisMotion {
    /// The servo's motion for an axis of the config.
    pub fn from_config(axis: &AxisConfig) -> Self {
        AxisMotion {
            profile_velocity: axis.profile_velocity_units(),
            profile_acceleration: axis.profile_acceleration_units(),
            settle: Duration::from_secs_f64(axis.settle_ms.max(0.0) / 1000.0),
        }
    }

    /// Cruise speed v in motor ticks/s: PV · 0.229 rev/min · 4096 / 60.
    pub fn velocity_ticks_per_s(&self) -> f64 {
        self.profile_velocity as f64 * VELOCITY_UNIT_RPM * TICKS_PER_REV / 60.0
    }

    /// Acceleration a in motor ticks/s²: PA · 214.577 rev/min² · 4096 / 3600.
    pub fn accel_ticks_per_s2(&self) -> f64 {
        self.profile_acceleration as f64 * ACCELERATION_UNIT_REV_MIN2 * TICKS_PER_REV / 3600.0
    }

    /// Acceleration time t_a = v/a (≈ 64 · PV / PA ms, the e-manual's rule); zero for a
    /// rectangular profile.
    pub fn accel_time(&self) -> Duration {
        if self.profile_acceleration == 0 {
            return Duration::ZERO;
        }
        Duration::from_secs_f64(self.velocity_ticks_per_s() / self.accel_ticks_per_s2())
    }

    /// Profile time, seconds, to travel `distance` motor ticks (settling excluded).
    ///
    /// Trapezoid: d ≥ v²/a → t = d/v + v/a (accelerate for v/a, cruise, decelerate for v/a);
    /// triangle: d < v²/a → t = 2·√(d/a) (the velocity is never reached); rectangular (a = 0):
    /// t = d/v. A profile velocity of 0 ("full speed step") has no defined time and counts as
    /// the slowest legal profile velocity, 1 unit.
    pub fn profile_seconds(&self, distance: f64) -> f64 {
        let d = distance.abs();
        if d == 0.0 {
            return 0.0;
        }
        let v = self.velocity_ticks_per_s().max(VELOCITY_UNIT_RPM * TICKS_PER_REV / 60.0);
        if self.profile_acceleration == 0 {
            return d / v;
        }
        let a = self.accel_ticks_per_s2();
        if d >= v * v / a {
            d / v + v / a
        } else {
            2.0 * (d / a).sqrt()
        }
    }

    /// Distance travelled, motor ticks, `t` seconds after the start of a move of `distance`
    /// ticks (its sign ignored): the position along the same profile as
    /// [`profile_seconds`](Self::profile_seconds), clamped to [0, |distance|].
    ///
    /// Trapezoid (T = d/v + v/a, t_a = v/a): ½at² for t < t_a, ½at_a² + v(t − t_a) while
    /// cruising, d − ½a(T − t)² when braking; triangle (T = 2√(d/a)): ½at² to T/2, then
    /// d − ½a(T − t)²; rectangular: v·t.
    pub fn travelled(&self, distance: f64, t: f64) -> f64 {
        let d = distance.abs();
        let total = self.profile_seconds(d);
        if d == 0.0 || t >= total {
            return d;
        }
        if t <= 0.0 {
            return 0.0;
        }
        let v = self.velocity_ticks_per_s().max(VELOCITY_UNIT_RPM * TICKS_PER_REV / 60.0);
        if self.profile_acceleration == 0 {
            return (v * t).min(d);
        }
        let a = self.accel_ticks_per_s2();
        let t_a = if d >= v * v / a { v / a } else { total / 2.0 };
        let s = if t < t_a {
            0.5 * a * t * t
        } else if t <= total - t_a {
            0.5 * a * t_a * t_a + v * (t - t_a)
        } else {
            d - 0.5 * a * (total - t) * (total - t)
        };
        s.clamp(0.0, d)
    }

    /// The least time, seconds, an axis moving toward a goal `distance` motor ticks away can
    /// take to reach it: cruising at v, then braking at a (the tail of the trapezoid). Within
    /// the braking distance v²/2a: t = √(2d/a); beyond it: (d − v²/2a)/v + v/a; rectangular
    /// profile (a = 0): d/v. What a poll that found the axis short of its goal waits for.
    pub fn braking_seconds(&self, distance: f64) -> f64 {
        let d = distance.abs();
        let v = self.velocity_ticks_per_s().max(VELOCITY_UNIT_RPM * TICKS_PER_REV / 60.0);
        if self.profile_acceleration == 0 {
            return d / v;
        }
        let a = self.accel_ticks_per_s2();
        let brake = v * v / (2.0 * a);
        if d <= brake {
            (2.0 * d / a).sqrt()
        } else {
            (d - brake) / v + v / a
        }
    }

    /// Profile time of a move between two motor positions (settling excluded).
    pub fn move_time(&self, from_ticks: i32, to_ticks: i32) -> Duration {
        Duration::from_secs_f64(self.profile_seconds(to_ticks as f64 - from_ticks as f64))
    }
}

/// The time of one whole move: every axis starts at once, the slowest decides.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MoveTime {
    /// The slowest axis's profile time.
    pub travel: Duration,
    /// The longest settle time among the axes that moved (zero when nothing moved).
    pub settle: Duration,
}

impl MoveTime {
    /// Travel plus settle.
    pub fn total(&self) -> Duration {
        self.travel + self.settle
    }
}

/// Motion of every axis of a rig, in config order (the order of every tick vector).
#[derive(Clone, Debug, PartialEq)]
pub struct MotionModel {
    pub axes: Vec<AxisMotion>,
}

impl MotionModel {
    pub fn new(config: &RigConfig) -> Self {
        MotionModel { axes: config.axes.iter().map(AxisMotion::from_config).collect() }
    }

    /// Profile time of axis `axis` moving between two motor positions.
    pub fn axis_move_time(&self, axis: usize, from_ticks: i32, to_ticks: i32) -> Duration {
        self.axes.get(axis).map_or(Duration::ZERO, |a| a.move_time(from_ticks, to_ticks))
    }

    /// The least time, seconds, before every axis at `present` can be at its goal in `goals`
    /// (the slowest axis's [`AxisMotion::braking_seconds`]).
    pub fn braking_seconds(&self, present: &[i32], goals: &[i32]) -> f64 {
        self.axes
            .iter()
            .zip(present.iter().zip(goals))
            .map(|(axis, (&p, &g))| axis.braking_seconds(f64::from(g) - f64::from(p)))
            .fold(0.0, f64::max)
    }

    /// Time of the move `from` → `to` (tick vectors in axis order; extra entries are ignored).
    pub fn move_time(&self, from: &[i32], to: &[i32]) -> MoveTime {
        let mut travel = 0.0f64;
        let mut settle = Duration::ZERO;
        for ((axis, &f), &t) in self.axes.iter().zip(from).zip(to) {
            if f != t {
                travel = travel.max(axis.profile_seconds(t as f64 - f as f64));
                settle = settle.max(axis.settle);
            }
        }
        MoveTime { travel: Duration::from_secs_f64(travel), settle }
    }
}

#[cfg(test)]
mod tests {
    //! Closed forms in revolutions: v = PV·0.229/60 rev/s, a = PA·214.577/3600 rev/s².
    use super::*;

    fn axis(pv: u32, pa: u32) -> AxisMotion {
        AxisMotion { profile_velocity: pv, profile_acceleration: pa, settle: Duration::ZERO }
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-12)
    }

    #[test]
    fn acceleration_time_is_64_pv_over_pa_ms() {
        for (pv, pa) in [(66, 8), (44, 6), (200, 50), (1, 1)] {
            let t = axis(pv, pa).accel_time().as_secs_f64() * 1000.0;
            let rule = 64.0 * pv as f64 / pa as f64;
            // The e-manual's 64 is 0.229·60000/214.577 = 64.03.
            assert!(close(t, rule, 1e-3), "PV {pv} PA {pa}: {t} ms vs {rule} ms");
        }
    }

    #[test]
    fn trapezoid_and_triangle_closed_forms() {
        let m = axis(66, 8);
        let v = 66.0 * 0.229 / 60.0; // rev/s
        let a = 8.0 * 214.577 / 3600.0; // rev/s²
                                        // One motor turn: longer than v²/a = 0.133 rev → trapezoid d/v + v/a.
        let long = m.profile_seconds(4096.0);
        assert!(close(long, 1.0 / v + v / a, 1e-12), "{long}");
        assert!(close(long, 4.4981, 1e-4), "{long}");
        // 100 ticks = 0.0244 rev < v²/a → triangle 2√(d/a).
        let d = 100.0 / 4096.0;
        assert!(close(m.profile_seconds(100.0), 2.0 * (d / a).sqrt(), 1e-12));
        // Continuous where the two meet, d = v²/a.
        let edge = v * v / a * 4096.0;
        let (below, above) =
            (m.profile_seconds(edge * (1.0 - 1e-9)), m.profile_seconds(edge * (1.0 + 1e-9)));
        assert!(close(below, above, 1e-6), "{below} vs {above}");
        assert!(close(above, 2.0 * v / a, 1e-6));
        // Direction does not matter; no distance, no time.
        assert_eq!(m.move_time(0, 4096), m.move_time(4096, 0));
        assert_eq!(m.profile_seconds(0.0), 0.0);
    }

    #[test]
    fn the_position_along_a_move_follows_the_profile() {
        let m = axis(66, 8);
        let a = m.accel_ticks_per_s2();
        for d in [100.0, 4096.0] {
            let total = m.profile_seconds(d);
            assert_eq!((m.travelled(d, 0.0), m.travelled(-d, total)), (0.0, d));
            // Symmetric profile: half way in time is half way in distance.
            assert!(close(m.travelled(d, total / 2.0), d / 2.0, 1e-9), "{d}");
            // Accelerating from rest: ½at².
            let t = 0.01;
            assert!(close(m.travelled(d, t), 0.5 * a * t * t, 1e-9));
            // Monotone.
            let mut last = 0.0;
            for k in 0..=200 {
                let s = m.travelled(d, total * k as f64 / 200.0);
                assert!(s >= last - 1e-9, "{d} {k}");
                last = s;
            }
        }
        let r = axis(50, 0);
        let v = r.velocity_ticks_per_s();
        assert!(close(r.travelled(2048.0, 0.1), v * 0.1, 1e-12));
    }

    #[test]
    fn braking_time_is_the_tail_of_the_trapezoid() {
        let m = axis(66, 8);
        let (v, a) = (m.velocity_ticks_per_s(), m.accel_ticks_per_s2());
        // The last d ticks of a long move take the profile's braking time: a move of D ticks
        // is at D − d when T − t_left remains.
        let long = 4096.0;
        let total = m.profile_seconds(long);
        for d in [1.0, 50.0, v * v / (2.0 * a), 2000.0] {
            let left = m.braking_seconds(d);
            let at = m.travelled(long, total - left);
            assert!(close(long - at, d, 1e-6), "{d}: {at}");
        }
        assert_eq!(m.braking_seconds(0.0), 0.0);
        assert!(close(
            axis(50, 0).braking_seconds(100.0),
            100.0 / axis(50, 0).velocity_ticks_per_s(),
            1e-12
        ));
        let rig = MotionModel { axes: vec![m.clone(), axis(44, 6)] };
        let both = rig.braking_seconds(&[0, 0], &[30, 3000]);
        assert_eq!(both, m.braking_seconds(30.0).max(axis(44, 6).braking_seconds(3000.0)));
    }

    #[test]
    fn rectangular_profile_without_acceleration() {
        let m = axis(50, 0);
        let v = 50.0 * 0.229 / 60.0;
        assert!(close(m.profile_seconds(2048.0), 0.5 / v, 1e-12));
        assert_eq!(m.accel_time(), Duration::ZERO);
    }

    #[test]
    fn config_units_and_gear() {
        let rig = RigConfig::default_rig();
        // Light arm: 30 °/s at a 3:1 arm = 90 °/s = 15 rpm at the motor = 65.5 → 66 units;
        // 60 °/s² → 180 °/s² = 1800 rev/min² = 8.39 → 8 units.
        assert_eq!(rig.axes[0].profile_velocity_units(), 66);
        assert_eq!(rig.axes[0].profile_acceleration_units(), 8);
        // Turntable (1:1): 60 °/s = 10 rpm = 43.7 → 44; 120 °/s² = 1200 rev/min² = 5.59 → 6.
        assert_eq!(rig.axes[2].profile_velocity_units(), 44);
        assert_eq!(rig.axes[2].profile_acceleration_units(), 6);
    }

    #[test]
    fn a_move_takes_the_slowest_axis_and_the_moving_axes_settle() {
        let rig = RigConfig::default_rig();
        let m = MotionModel::new(&rig);
        let arm = m.axis_move_time(0, 0, 1000);
        let table = m.axis_move_time(2, 0, 3000);
        let t = m.move_time(&[0, 1024, 0], &[1000, 1024, 3000]);
        assert_eq!(t.travel, arm.max(table));
        // Light arm settles 200 ms, turntable 150 ms; the camera arm (200 ms) did not move.
        assert_eq!(t.settle, Duration::from_millis(200));
        let t = m.move_time(&[0, 1024, 0], &[0, 1024, 3000]);
        assert_eq!(t.settle, Duration::from_millis(150));
        assert_eq!(m.move_time(&[5, 6, 7], &[5, 6, 7]), MoveTime::default());
    }
}
