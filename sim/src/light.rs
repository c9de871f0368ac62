//! The simulated gonio light controller on gonio-protocol's device handler: LED On, Intensity
//! (‰), a linear warm-up ramp over Warm-up Time after switching on (Ready = 1 when done), and
//! the radiant intensity it emits at any rig time. Rendering with it is the camera's business.

use gonio_protocol::device::{Device, Memory};
use gonio_protocol::table::light as l;

/// One simulated light controller.
#[derive(Clone, Debug)]
pub struct Light {
    mem: Memory,
    now: f64,
    /// When the LED was switched on (rig s), if it is on.
    on_since: Option<f64>,
    /// Radiant intensity at full output, W/sr.
    full_w_sr: f64,
}

fn covers(addr: u16, len: u16, f: &gonio_protocol::table::Field) -> bool {
    addr <= f.addr && f.addr + f.size as u16 <= addr + len
}

impl Light {
    /// A light controller at power-on (LED off) with ID `id`, EEPROM baud `baud_code`.
    pub fn new(id: u8, baud_code: u8, full_w_sr: f64) -> Self {
        let mut mem = Memory::new(&l::LIGHT_CONTROLLER, id);
        mem.set(&l::BAUD_RATE, baud_code as i64);
        let mut s = Light { mem, now: 0.0, on_since: None, full_w_sr };
        s.refresh();
        s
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

    /// Mean radiant intensity (W/sr) emitted over [t0, t1] (the exact mean of the ramp).
    pub fn mean_intensity(&self, t0: f64, t1: f64) -> f64 {
        let Some(on) = self.on_since else { return 0.0 };
        let w = self.warmup_s();
        let full = self.full_w_sr * self.setting();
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
