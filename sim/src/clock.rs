//! The rig clock: seconds of rig time on tokio's clock, optionally scaled (`--time-scale`).
//! In-process the scale is 1 and tests pause tokio's clock, so hours of rig time pass in seconds.
//! Owns only time keeping; what happens at a time is the devices' business.

use std::time::Duration;
use tokio::time::Instant;

/// tokio's timers fire on whole milliseconds; a deadline closer than this is not slept for.
pub const TIMER_RESOLUTION_S: f64 = 1e-3;

/// Rig time: `(tokio now − origin) × scale`, in seconds.
#[derive(Clone, Copy, Debug)]
pub struct Clock {
    origin: Instant,
    scale: f64,
}

impl Clock {
    /// A clock whose rig time starts at 0 now and runs `scale` times faster than tokio's clock.
    /// A non-finite or non-positive scale is taken as 1.
    pub fn new(scale: f64) -> Self {
        let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
        Clock { origin: Instant::now(), scale }
    }

    /// The time scale (rig seconds per tokio second).
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Rig seconds since the clock started.
    pub fn now(&self) -> f64 {
        self.origin.elapsed().as_secs_f64() * self.scale
    }

    /// The tokio instant at rig time `t` (clamped at the origin).
    pub fn instant_at(&self, t: f64) -> Instant {
        let wall = (t / self.scale).max(0.0);
        self.origin + Duration::from_secs_f64(if wall.is_finite() { wall } else { 0.0 })
    }

    /// Sleeps until rig time `t` (tokio rounds up to its millisecond timer resolution).
    pub async fn sleep_until(&self, t: f64) {
        tokio::time::sleep_until(self.instant_at(t)).await;
    }

    /// Sleeps until at most one timer tick before rig time `t` and never after it: what the
    /// bus uses to deliver bytes at `t` while keeping its own exact timeline (tokio's
    /// millisecond rounding would otherwise add up to 1 ms to every transaction).
    pub async fn sleep_until_about(&self, t: f64) {
        let early = t - TIMER_RESOLUTION_S * self.scale;
        if early > self.now() {
            tokio::time::sleep_until(self.instant_at(early)).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(start_paused = true)]
    async fn paused_clock_advances_exactly_and_scales() {
        let c = Clock::new(1.0);
        c.sleep_until(2.5).await;
        assert!((c.now() - 2.5).abs() < 1.5e-3, "{}", c.now());
        let fast = Clock::new(10.0);
        tokio::time::sleep(Duration::from_secs(1)).await;
        assert!((fast.now() - 10.0).abs() < 1e-9, "{}", fast.now());
    }

    #[tokio::test(start_paused = true)]
    async fn sleep_until_about_is_never_late() {
        let c = Clock::new(1.0);
        for k in 1..50 {
            let t = k as f64 * 0.000_37 + 0.01;
            c.sleep_until_about(t).await;
            let now = c.now();
            assert!(now <= t + 1e-9 && now >= t - 1e-3 - 1e-9, "t {t} now {now}");
        }
    }
}
