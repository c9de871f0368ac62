//! The rig clock: seconds of rig time on tokio's clock, optionally scaled (`--time-scale`).
//! In-process the scale is 1 and tests pause tokio's clock, so hours of rig time pass in seconds.
//! Owns only time keeping; what happens at a time is the devices' business. On a real-time
//! link ([`ExactTimer`]) a deadline is met to the microsecond, never early, instead of tokio's
//! whole milliseconds.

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

/// A timer that wakes at an exact rig time, never before it (a `timerfd` on the monotonic
/// clock, woken through tokio's reactor): what the pseudo-terminal uses to send replies when
/// the hardware would. Real time only: under a paused tokio clock use [`Clock::sleep_until`].
pub struct ExactTimer {
    fd: tokio::io::unix::AsyncFd<std::os::fd::OwnedFd>,
}

impl ExactTimer {
    /// A new timer. Must be called inside a tokio runtime.
    pub fn new() -> std::io::Result<Self> {
        use std::os::fd::FromRawFd;
        // SAFETY: a fresh descriptor, checked, then owned by `OwnedFd`.
        let fd = unsafe {
            let fd =
                libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_NONBLOCK | libc::TFD_CLOEXEC);
            if fd < 0 {
                return Err(std::io::Error::last_os_error());
            }
            std::os::fd::OwnedFd::from_raw_fd(fd)
        };
        // SAFETY: the descriptor is owned by the `AsyncFd` and neither closed nor replaced while
        // registered.
        Ok(ExactTimer { fd: unsafe { tokio::io::unix::AsyncFd::register(fd) }? })
    }

    /// Sleeps until rig time `t` of `clock` has passed (returns at once if it has).
    pub async fn sleep_until(&mut self, clock: &Clock, t: f64) -> std::io::Result<()> {
        use std::os::fd::AsRawFd;
        let target = clock.instant_at(t).into_std();
        // Read the std clock first: the absolute time below then errs late, never early.
        let now = std::time::Instant::now();
        let wait = target.saturating_duration_since(now);
        if wait.is_zero() {
            return Ok(());
        }
        // SAFETY: plain C structs filled before use; the descriptor is open.
        unsafe {
            let mut ts: libc::timespec = std::mem::zeroed();
            if libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            let ns = ts.tv_nsec as u64 + wait.subsec_nanos() as u64;
            let mut spec: libc::itimerspec = std::mem::zeroed();
            spec.it_value.tv_sec =
                ts.tv_sec + wait.as_secs() as libc::time_t + (ns / 1_000_000_000) as libc::time_t;
            spec.it_value.tv_nsec = (ns % 1_000_000_000) as _;
            let fd = self.fd.get_ref().as_raw_fd();
            if libc::timerfd_settime(fd, libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut()) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
        }
        loop {
            let mut guard = self.fd.readable().await?;
            let mut expirations = [0u8; 8];
            // SAFETY: reads at most 8 bytes into a valid buffer.
            let r = guard.try_io(|fd| {
                let n = unsafe { libc::read(fd.as_raw_fd(), expirations.as_mut_ptr().cast(), 8) };
                if n < 0 {
                    Err(std::io::Error::last_os_error())
                } else {
                    Ok(())
                }
            });
            match r {
                Ok(Ok(())) => return Ok(()),
                Ok(Err(e)) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Ok(Err(e)) => return Err(e),
                Err(_would_block) => {}
            }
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

    /// Real time: the exact timer never wakes before its deadline (a lower bound only; how
    /// late it wakes depends on the machine's load and is measured by the pty study).
    #[tokio::test]
    async fn exact_timer_is_never_early() {
        let c = Clock::new(1.0);
        let mut timer = ExactTimer::new().unwrap();
        for k in 1..40 {
            let t = c.now() + k as f64 * 37e-6;
            timer.sleep_until(&c, t).await.unwrap();
            let now = c.now();
            assert!(now >= t, "woke {} µs early", (t - now) * 1e6);
        }
        timer.sleep_until(&c, c.now() - 1.0).await.unwrap(); // past: at once
    }
}
