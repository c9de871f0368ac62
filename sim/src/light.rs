//! The simulated gonio light controller on gonio-protocol's device handler: LED On, Intensity
//! (‰), a linear warm-up ramp over Warm-up Time after switching on (Ready = 1 when done), and
//! the radiant intensity it emits at any rig time, lamp drift included (`drift_factor`: the
//! controller's registers do not see it, as a real one's do not). Rendering is the camera's.

use gonio_protocol::device::{Device, Memory};
use gonio_protocol::table::light as l;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::spec::LightDrift;

/// Rig seconds per hour.
const HOUR_S: f64 = 3600.0;

/// The random walk is a Brownian path sampled every `WALK_STEP_H` hours (36 s), linear between.
pub const WALK_STEP_H: f64 = 0.01;

/// Warm-up transient, %: A_w · exp(−t/τ_w) (t and τ_w in hours; 0 when A_w = 0).
pub fn warmup_term(d: &LightDrift, t_h: f64) -> f64 {
    if d.warmup_pct == 0.0 {
        return 0.0;
    }
    d.warmup_pct * (-t_h / d.warmup_h).exp()
}

/// Slow exponential, %: A_e · (1 − exp(−t/τ_e)) (hours; 0 when A_e = 0).
pub fn exponential_term(d: &LightDrift, t_h: f64) -> f64 {
    if d.exp_pct == 0.0 {
        return 0.0;
    }
    d.exp_pct * (1.0 - (-t_h / d.exp_h).exp())
}

/// Linear drift, %: r · t (r in %/h, t in hours).
pub fn linear_term(d: &LightDrift, t_h: f64) -> f64 {
    d.rate_pct_per_h * t_h
}

/// Random walk, %: W(t) = σ_w · √Δ · Σ_{j<k} z_j at the grid times t_k = k·Δ (Δ =
/// `WALK_STEP_H`, z_j standard normal drawn in order from a ChaCha8 stream seeded by `seed`),
/// linear between, W(0) = 0; so Var W(t_k) = σ_w² · t_k (σ_w in %/√h). A function of rig time
/// only: the same for a seed however often it is read.
pub fn walk_term(d: &LightDrift, t_h: f64) -> f64 {
    if d.walk_pct_per_sqrt_h == 0.0 || t_h <= 0.0 {
        return 0.0;
    }
    let x = t_h / WALK_STEP_H;
    let k = x.floor() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
    let mut w = 0.0;
    for _ in 0..k {
        w += rng.sample::<f64, _>(StandardNormal);
    }
    let next: f64 = rng.sample(StandardNormal);
    d.walk_pct_per_sqrt_h * WALK_STEP_H.sqrt() * (w + (x - k as f64) * next)
}

/// The drift factor 1 + Δ(t)/100 at rig time `t_s` (s since the rig started), Δ the sum of the
/// four terms above; never below 0. Exactly 1 when the drift is off.
pub fn drift_factor(d: &LightDrift, t_s: f64) -> f64 {
    if d.is_off() {
        return 1.0;
    }
    let t_h = t_s.max(0.0) / HOUR_S;
    let pct =
        warmup_term(d, t_h) + exponential_term(d, t_h) + linear_term(d, t_h) + walk_term(d, t_h);
    (1.0 + pct / 100.0).max(0.0)
}

/// One simulated light controller.
#[derive(Clone, Debug)]
pub struct Light {
    mem: Memory,
    now: f64,
    /// When the LED was switched on (rig s), if it is on.
    on_since: Option<f64>,
    /// Radiant intensity at full output, W/sr.
    full_w_sr: f64,
    /// How the output drifts over rig time.
    drift: LightDrift,
}

fn covers(addr: u16, len: u16, f: &gonio_protocol::table::Field) -> bool {
    addr <= f.addr && f.addr + f.size as u16 <= addr + len
}

impl Light {
    /// A light controller at power-on (LED off) with ID `id`, EEPROM baud `baud_code`.
    pub fn new(id: u8, baud_code: u8, full_w_sr: f64) -> Self {
        let mut mem = Memory::new(&l::LIGHT_CONTROLLER, id);
        mem.set(&l::BAUD_RATE, baud_code as i64);
        let mut s =
            Light { mem, now: 0.0, on_since: None, full_w_sr, drift: LightDrift::default() };
        s.refresh();
        s
    }

    /// The same light with its output drifting as `drift` says.
    pub fn with_drift(mut self, drift: LightDrift) -> Self {
        self.drift = drift;
        self
    }

    /// Sets the time of the instruction being handled (rig seconds).
    pub fn set_now(&mut self, t: f64) {
        self.now = t.max(self.now);
    }

    fn warmup_s(&self) -> f64 {
        self.mem.get(&l::WARM_UP_TIME) as f64 * 1e-3
    }

    /// Fraction of the set output emitted at `t` (0 off, ramping 0 → 1 over the warm-up).
    fn ramp(&self, t: f64) -> f64 {
        match self.on_since {
            None => 0.0,
            Some(t0) => {
                let w = self.warmup_s();
                if w <= 0.0 {
                    1.0
                } else {
                    ((t - t0) / w).clamp(0.0, 1.0)
                }
            }
        }
    }

    fn setting(&self) -> f64 {
        self.mem.get(&l::INTENSITY) as f64 / 1000.0
    }

    /// True when the LED is switched on.
    pub fn is_on(&self) -> bool {
        self.on_since.is_some()
    }

    /// Mean radiant intensity (W/sr) emitted over [t0, t1]: the exact mean of the ramp times
    /// the drift factor at the interval's middle (the drift moves over hours, an exposure
    /// lasts at most seconds: the product's mean differs from it at second order).
    pub fn mean_intensity(&self, t0: f64, t1: f64) -> f64 {
        let Some(on) = self.on_since else { return 0.0 };
        let w = self.warmup_s();
        let full =
            self.full_w_sr * self.setting() * drift_factor(&self.drift, 0.5 * (t0 + t1.max(t0)));
        if t1 <= t0 {
            return full * self.ramp(t0);
        }
        // ∫ clamp((t − on)/w, 0, 1) dt over [t0, t1], split at on and on + w.
        let integral = |t: f64| -> f64 {
            if w <= 0.0 {
                (t - on).max(0.0)
            } else if t <= on {
                0.0
            } else if t <= on + w {
                (t - on).powi(2) / (2.0 * w)
            } else {
                w / 2.0 + (t - on - w)
            }
        };
        full * (integral(t1) - integral(t0)) / (t1 - t0)
    }

    fn refresh(&mut self) {
        let r = self.ramp(self.now);
        self.mem.set(&l::READY, (self.is_on() && r >= 1.0) as i64);
        self.mem.set(&l::PRESENT_INTENSITY, (r * self.setting() * 1000.0).round() as i64);
    }
}

impl Device for Light {
    fn memory(&self) -> &Memory {
        &self.mem
    }
    fn memory_mut(&mut self) -> &mut Memory {
        &mut self.mem
    }

    fn before_read(&mut self, _addr: u16, _len: u16) {
        self.refresh();
    }

    fn after_write(&mut self, addr: u16, len: u16) {
        if covers(addr, len, &l::LED_ON) {
            let on = self.mem.get(&l::LED_ON) != 0;
            match (on, self.on_since) {
                (true, None) => self.on_since = Some(self.now),
                (false, Some(_)) => self.on_since = None,
                _ => {}
            }
        }
        self.refresh();
    }

    fn on_reboot(&mut self) {
        self.mem.reset_ram();
        self.on_since = None;
        self.refresh();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_up_ramp_mean_is_exact() {
        let mut light = Light::new(10, 3, 2.0);
        light.set_now(1.0);
        light.memory_mut().set(&l::LED_ON, 1);
        light.after_write(l::LED_ON.addr, 1);
        // Warm-up 50 ms: mean over the ramp is half, then full.
        assert!((light.mean_intensity(1.0, 1.05) - 1.0).abs() < 1e-12);
        assert!((light.mean_intensity(1.05, 2.0) - 2.0).abs() < 1e-12);
        assert!((light.mean_intensity(0.0, 1.0)).abs() < 1e-12);
        light.set_now(1.2);
        light.before_read(72, 1);
        assert_eq!(light.memory().get(&l::READY), 1);
        assert_eq!(light.memory().get(&l::PRESENT_INTENSITY), 1000);
    }
}

#[cfg(test)]
mod drift_tests {
    use super::*;

    fn lit(drift: LightDrift) -> Light {
        let mut light = Light::new(10, 3, 2.0).with_drift(drift);
        light.memory_mut().set(&l::LED_ON, 1);
        light.after_write(l::LED_ON.addr, 1);
        light
    }

    #[test]
    fn off_is_exactly_the_undrifted_intensity() {
        let off = LightDrift { seed: 99, warmup_h: 1.0, exp_h: 2.0, ..LightDrift::default() };
        assert!(off.is_off());
        for t in [0.0, 1.0, 3600.0, 1e6] {
            assert_eq!(drift_factor(&off, t), 1.0);
        }
        // The ramp's means (50 ms warm-up from t = 0, 2 W/sr), and bit for bit those of a light
        // given no drift at all (the factor is exactly 1).
        let light = lit(off);
        let plain = lit(LightDrift::default());
        for (t0, t1, want) in [(0.0, 0.05, 1.0), (0.05, 7200.0, 2.0), (0.01, 0.03, 0.8)] {
            assert!((light.mean_intensity(t0, t1) - want).abs() < 1e-12);
            assert_eq!(light.mean_intensity(t0, t1), plain.mean_intensity(t0, t1));
        }
    }

    #[test]
    fn warm_up_exponential_and_rate_follow_their_closed_forms() {
        let warm = LightDrift { warmup_pct: 1.5, warmup_h: 0.1, ..LightDrift::default() };
        let e = std::f64::consts::E;
        assert!((drift_factor(&warm, 0.0) - 1.015).abs() < 1e-15);
        assert!((drift_factor(&warm, 360.0) - (1.0 + 0.015 / e)).abs() < 1e-15);
        let slow = LightDrift { exp_pct: -2.0, exp_h: 3.0, ..LightDrift::default() };
        assert!((drift_factor(&slow, 3.0 * 3600.0 * 2f64.ln()) - 0.99).abs() < 1e-14);
        assert!((drift_factor(&slow, 1e9) - 0.98).abs() < 1e-14);
        let rate = LightDrift { rate_pct_per_h: 2.0, ..LightDrift::default() };
        assert!((drift_factor(&rate, 1800.0) - 1.01).abs() < 1e-15);
        // The terms add: the sum at 1 h, each from its formula.
        let all = LightDrift { rate_pct_per_h: 2.0, ..warm.clone() };
        let all = LightDrift { exp_pct: -2.0, exp_h: 3.0, ..all };
        let want =
            1.0 + (1.5 * (-10.0f64).exp() - 2.0 * (1.0 - (-1.0f64 / 3.0).exp()) + 2.0) / 100.0;
        assert!((drift_factor(&all, 3600.0) - want).abs() < 1e-15);
        // The light emits it: 2 W/sr × the factor at the exposure's middle, after the ramp.
        let light = lit(rate);
        assert!((light.mean_intensity(1799.0, 1801.0) - 2.02).abs() < 1e-12);
    }

    #[test]
    fn the_walk_is_a_function_of_rig_time_and_seed() {
        let d = LightDrift { walk_pct_per_sqrt_h: 0.3, seed: 7, ..LightDrift::default() };
        let times = [10.0, 5000.0, 36.0, 1234.5, 20_000.0];
        let forward: Vec<f64> = times.iter().map(|&t| drift_factor(&d, t)).collect();
        let backward: Vec<f64> = times.iter().rev().map(|&t| drift_factor(&d, t)).collect();
        let again: Vec<f64> = backward.into_iter().rev().collect();
        assert_eq!(forward, again);
        let other = LightDrift { seed: 8, ..d.clone() };
        assert_ne!(drift_factor(&other, 5000.0), drift_factor(&d, 5000.0));
        assert_eq!(walk_term(&d, 0.0), 0.0);
        // Continuous across a grid point, linear between two.
        let (a, b) = (walk_term(&d, 0.05), walk_term(&d, 0.06));
        assert!((walk_term(&d, 0.055) - 0.5 * (a + b)).abs() < 1e-12);
        assert!((walk_term(&d, 0.05 + 1e-12) - a).abs() < 1e-9);
        // Var W(1 h) = σ² over seeds: 400 seeds, the sample variance within ±25 % (3.5 sd).
        let n = 400;
        let w: Vec<f64> =
            (0..n).map(|s| walk_term(&LightDrift { seed: s, ..d.clone() }, 1.0)).collect();
        let mean = w.iter().sum::<f64>() / n as f64;
        let var = w.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        assert!((var / 0.09 - 1.0).abs() < 0.25, "variance {var} vs 0.09");
    }
}
