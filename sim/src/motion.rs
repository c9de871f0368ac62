//! Motion of one servo shaft: the X-series velocity profile (step, rectangular, triangular or
//! trapezoidal) from Profile Velocity/Acceleration, re-planned from the present position and
//! velocity when a new goal arrives, and evaluated lazily at any rig time (no ticking).
//! Units: motor ticks (continuous), ticks/s, ticks/s², rig seconds. Registers, quantization to
//! ticks and errors of the drive are the servo's business.

/// The profile shape, as Moving Status (123) bits 4–5 report it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProfileKind {
    /// Profile Velocity 0: as fast as the motor goes.
    Step = 0,
    /// Velocity set, acceleration 0: constant velocity.
    Rectangular = 1,
    /// Both set, the velocity is never reached.
    Triangular = 2,
    /// Both set, with a cruise at the profile velocity.
    Trapezoidal = 3,
}

/// Limits of one move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Cruise speed, ticks/s (> 0).
    pub v_max: f64,
    /// Acceleration, ticks/s²; `None` = instantaneous velocity changes.
    pub a_max: Option<f64>,
    /// True when Profile Velocity was 0 (reported as a step profile).
    pub step: bool,
}

/// One piece of constant acceleration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    t0: f64,
    dur: f64,
    p0: f64,
    v0: f64,
    a: f64,
}

impl Segment {
    fn at(&self, t: f64) -> (f64, f64) {
        let dt = (t - self.t0).clamp(0.0, self.dur);
        (self.p0 + self.v0 * dt + 0.5 * self.a * dt * dt, self.v0 + self.a * dt)
    }
}

/// Appends segments from the running end state.
struct Builder {
    segs: Vec<Segment>,
    t: f64,
    p: f64,
    v: f64,
}

impl Builder {
    fn push(&mut self, dur: f64, a: f64) {
        if dur > 0.0 && dur.is_finite() {
            let s = Segment { t0: self.t, dur, p0: self.p, v0: self.v, a };
            let (pe, ve) = s.at(self.t + dur);
            self.segs.push(s);
            self.t += dur;
            self.p = pe;
            self.v = ve;
        }
    }
}

/// A planned shaft trajectory: at most five segments, then rest at `target`.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    segments: Vec<Segment>,
    start: f64,
    target: f64,
    t_end: f64,
    kind: ProfileKind,
}

impl Trajectory {
    /// At rest at `p` from time `t` on.
    pub fn at_rest(t: f64, p: f64) -> Self {
        Trajectory { segments: Vec::new(), start: t, target: p, t_end: t, kind: ProfileKind::Step }
    }

    /// Plans a move to `target` from position `p0` and velocity `v0` at time `t`: brake first
    /// if moving away or unable to stop in time (overshoot and come back), otherwise accelerate
    /// to the cruise speed (or as far as the distance allows) and decelerate to rest.
    pub fn plan(t: f64, p0: f64, v0: f64, target: f64, lim: Limits) -> Self {
        let v_max = if lim.v_max.is_finite() && lim.v_max > 0.0 { lim.v_max } else { 1.0 };
        let mut b = Builder { segs: Vec::with_capacity(5), t, p: p0, v: v0 };
        let a = match lim.a_max {
            Some(a) if a.is_finite() && a > 0.0 => a,
            _ => {
                let d = target - p0;
                let kind = if lim.step { ProfileKind::Step } else { ProfileKind::Rectangular };
                if d != 0.0 {
                    b.v = d.signum() * v_max;
                    b.push(d.abs() / v_max, 0.0);
                }
                return Self::finish(b.segs, t, target, kind);
            }
        };
        // Brake when moving away from the target or when the stopping distance overshoots it.
        let d = target - b.p;
        if b.v != 0.0 && (b.v * d < 0.0 || b.v * b.v / (2.0 * a) > d.abs()) {
            let v = b.v;
            b.push(v.abs() / a, -v.signum() * a);
            b.v = 0.0;
        }
        let d = target - b.p;
        if d == 0.0 && b.v == 0.0 {
            return Self::finish(b.segs, t, target, ProfileKind::Triangular);
        }
        let s = if d != 0.0 { d.signum() } else { b.v.signum() };
        let (dist, u) = (d.abs(), (b.v * s).max(0.0));
        let mut kind = ProfileKind::Trapezoidal;
        if u > v_max {
            // Faster than the new cruise speed: slow to it first (its stop still fits).
            b.push((u - v_max) / a, -s * a);
            let left = (target - b.p).abs();
            let cruise = (left - v_max * v_max / (2.0 * a)).max(0.0) / v_max;
            b.push(cruise, 0.0);
            b.push(v_max / a, -s * a);
        } else {
            let v_peak = ((2.0 * a * dist + u * u) / 2.0).sqrt();
            if v_peak <= v_max {
                kind = ProfileKind::Triangular;
                b.push((v_peak - u) / a, s * a);
                b.push(v_peak / a, -s * a);
            } else {
                let ramp = (v_max * v_max - u * u) / (2.0 * a) + v_max * v_max / (2.0 * a);
                b.push((v_max - u) / a, s * a);
                b.push((dist - ramp) / v_max, 0.0);
                b.push(v_max / a, -s * a);
            }
        }
        Self::finish(b.segs, t, target, kind)
    }

    fn finish(segments: Vec<Segment>, start: f64, target: f64, kind: ProfileKind) -> Self {
        let t_end = segments.last().map_or(start, |s| s.t0 + s.dur);
        Trajectory { segments, start, target, t_end, kind }
    }

    /// Position (ticks) and velocity (ticks/s) at rig time `t`; exactly `target` at rest.
    pub fn state(&self, t: f64) -> (f64, f64) {
        if t >= self.t_end {
            return (self.target, 0.0);
        }
        match self.segments.iter().find(|s| t < s.t0 + s.dur) {
            Some(s) => s.at(t),
            None => (self.target, 0.0),
        }
    }

    /// True while the profile is in progress at `t`.
    pub fn in_progress(&self, t: f64) -> bool {
        t < self.t_end
    }

    /// When the move started and when it ends (rig seconds).
    pub fn span(&self) -> (f64, f64) {
        (self.start, self.t_end)
    }

    /// Where the move ends (ticks).
    pub fn target(&self) -> f64 {
        self.target
    }

    /// The profile shape (Moving Status bits 4–5).
    pub fn kind(&self) -> ProfileKind {
        self.kind
    }

    /// The sign of the last motion (+1, −1, or 0 for no motion).
    pub fn direction(&self) -> f64 {
        self.segments
            .iter()
            .rev()
            .find_map(|s| {
                let (_, ve) = s.at(s.t0 + s.dur);
                let v = if s.v0 != 0.0 { s.v0 } else { ve };
                (v != 0.0).then(|| v.signum())
            })
            .unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lim(v: f64, a: f64) -> Limits {
        Limits { v_max: v, a_max: Some(a), step: false }
    }

    /// Closed forms from rest: trapezoid T = D/v + v/a when D ≥ v²/a, else triangle 2√(D/a).
    #[test]
    fn move_time_from_rest_matches_closed_form() {
        for &(d, v, a) in
            &[(1000.0, 500.0, 1000.0), (100.0, 500.0, 1000.0), (-3000.0, 800.0, 4000.0)]
        {
            let tr = Trajectory::plan(0.0, 0.0, 0.0, d, lim(v, a));
            let dd: f64 = f64::abs(d);
            let want = if dd >= v * v / a { dd / v + v / a } else { 2.0 * (dd / a).sqrt() };
            let (_, t_end) = tr.span();
            assert!((t_end - want).abs() < 1e-9, "d {d}: {t_end} vs {want}");
            assert_eq!(tr.state(t_end + 1.0), (d, 0.0));
            assert!((tr.state(t_end - 1e-9).0 - d).abs() < 1e-3);
        }
    }

    #[test]
    fn replan_moving_away_brakes_then_returns() {
        let l = lim(1000.0, 2000.0);
        let first = Trajectory::plan(0.0, 0.0, 0.0, 4000.0, l);
        let (p, v) = first.state(1.0); // cruising at +1000
        assert!((v - 1000.0).abs() < 1e-9);
        let back = Trajectory::plan(1.0, p, v, 0.0, l);
        // Brake 0.5 s (250 ticks further), then a 3-ticks-per... move of p + 250 back to 0.
        let peak = p + 250.0;
        let (pp, vv) = back.state(1.5);
        assert!((pp - peak).abs() < 1e-9 && vv.abs() < 1e-9);
        let dist: f64 = peak;
        let want = 1.5 + dist / 1000.0 + 1000.0 / 2000.0;
        assert!((back.span().1 - want).abs() < 1e-9);
        // Position is continuous and never beyond the braking peak.
        let mut t = 1.0;
        while t < back.span().1 {
            assert!(back.state(t).0 <= peak + 1e-9);
            t += 0.01;
        }
    }

    #[test]
    fn rectangular_and_step_profiles() {
        let r = Trajectory::plan(
            2.0,
            100.0,
            0.0,
            600.0,
            Limits { v_max: 250.0, a_max: None, step: false },
        );
        assert_eq!(r.kind(), ProfileKind::Rectangular);
        assert!((r.span().1 - 4.0).abs() < 1e-12);
        assert!((r.state(3.0).0 - 350.0).abs() < 1e-9);
        let s =
            Trajectory::plan(0.0, 0.0, 0.0, -10.0, Limits { v_max: 10.0, a_max: None, step: true });
        assert_eq!((s.kind(), s.direction()), (ProfileKind::Step, -1.0));
    }

    #[test]
    fn overspeed_replan_slows_then_cruises() {
        let fast = lim(2000.0, 1000.0);
        let tr = Trajectory::plan(0.0, 0.0, 0.0, 1e6, fast);
        let (p, v) = tr.state(3.0);
        let slow = Trajectory::plan(3.0, p, v, p + 20000.0, lim(500.0, 1000.0));
        assert_eq!(slow.state(slow.span().1), (p + 20000.0, 0.0));
        let (_, v2) = slow.state(3.0 + 1.5 + 1.0);
        assert!((v2 - 500.0).abs() < 1e-9, "{v2}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]

        /// Any chain of re-plans: position continuous, speed within the larger of the cruise
        /// speed and the speed it started with, each plan ending at rest exactly on its target.
        #[test]
        fn replans_are_continuous_and_bounded(
            goals in proptest::collection::vec((-5000.0f64..5000.0, 0.01f64..2.0), 1..6),
            v in 50.0f64..3000.0,
            a in 100.0f64..20000.0,
        ) {
            let l = lim(v, a);
            let mut tr = Trajectory::at_rest(0.0, 0.0);
            let mut t = 0.0;
            for (goal, after) in goals {
                let (p, v0) = tr.state(t);
                let next = Trajectory::plan(t, p, v0, goal, l);
                let (p1, v1) = next.state(t);
                proptest::prop_assert!((p1 - p).abs() < 1e-6 && (v1 - v0).abs() < 1e-6);
                let bound = v.max(v0.abs()) + 1e-6;
                let (_, end) = next.span();
                let mut s = t;
                while s < end {
                    let (_, vs) = next.state(s);
                    proptest::prop_assert!(vs.abs() <= bound, "speed {} > {}", vs, bound);
                    s += (end - t) / 50.0;
                }
                proptest::prop_assert_eq!(next.state(end), (goal, 0.0));
                tr = next;
                t += after;
            }
        }
    }
}
