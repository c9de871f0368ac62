//! Bringing the rig up without moving it — ping, model check, latched hardware errors (REBOOT
//! only on request), operating mode, motion profile, Goal := Present, torque on — and the
//! whole-turn bookkeeping of extended-position axes: a REBOOT (or power cycle) loses the
//! multi-turn count, so Present Position comes back within one motor turn and must be put back
//! on the right turn before anything moves. Owns no motion (mover) and no status (mod).

use std::time::Duration;

use gonio_protocol::table::x_series;

use super::{Rig, RigError};
use crate::bus::{BusError, HardwareErrorBits};
use crate::config::AxisMode;
use crate::motion::TICKS_PER_REV;

/// One motor turn, ticks.
const TURN: i32 = TICKS_PER_REV as i32;
/// How far (ticks) outside the last move's span a rebooted axis may be found: the profile's
/// overshoot and a servo coasting after its torque dropped.
const SPAN_MARGIN: i32 = 256;
/// How far (degrees at the arm) outside its soft limits an axis may rest at bring-up (tick
/// rounding, sag) before the rig refuses to move it.
const REST_TOLERANCE_DEG: f64 = 1.0;
/// After a REBOOT the device restarts: wait this long, then ping until it answers.
const REBOOT_WAIT: Duration = Duration::from_millis(50);
const REBOOT_PINGS: u32 = 20;

/// Where an axis was before its multi-turn count was lost: the last Present Position read and
/// the last Goal Position commanded (ticks in the rig's frame). The axis is somewhere between.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LastKnown {
    pub ticks: Vec<i32>,
    pub goals: Vec<i32>,
}

impl Rig {
    /// Brings the rig up without moving it: pings every axis and the light, checks models,
    /// fixes operating mode (torque off only when it must change), sets the motion profile,
    /// sets Goal Position := Present Position and enables torque (holding where it is).
    ///
    /// A latched hardware error is an error naming the axis unless `reboot_alerted`, in which
    /// case that servo is REBOOTed first (an explicit user request, e.g. `--resume`). A
    /// rebooted extended-position axis is put back on its motor turn from where the rig last
    /// knew it ([`Rig::last_known`], or [`Rig::set_last_known`] from a run file); when that
    /// leaves more than one turn possible inside the soft limits it is an error, and nothing
    /// moves. An axis resting outside its soft limits is an error too.
    pub async fn prepare(&mut self, reboot_alerted: bool) -> Result<(), RigError> {
        let axes = self.config.axes.clone();
        let mut rebooted = vec![false; axes.len()];
        for (i, axis) in axes.iter().enumerate() {
            let info = self.bus.ping(axis.id).await.map_err(|e| self.axis_error(e))?;
            if gonio_protocol::table::table_for_model(info.model)
                .is_none_or(|t| t.name.contains("Light"))
            {
                return Err(RigError::WrongDevice {
                    id: axis.id,
                    found: info
                        .model_name()
                        .map_or(format!("model {}", info.model), str::to_string),
                    expected: "an X-series servo",
                });
            }
            let hw = match self.bus.read_u8(axis.id, x_series::HARDWARE_ERROR_STATUS.addr).await {
                Ok(v) => v,
                Err(BusError::HardwareAlert { bits, .. }) => bits.0,
                Err(e) => return Err(self.axis_error(e)),
            };
            if hw != 0 {
                let alert = BusError::HardwareAlert {
                    id: axis.id,
                    bits: HardwareErrorBits(hw),
                    error: None,
                };
                if !reboot_alerted {
                    return Err(self.axis_error(alert));
                }
                tracing::warn!("{}: rebooting to clear hardware error {hw:#04x}", axis.name);
                self.reboot_and_wait(axis.id).await?;
                rebooted[i] = true;
            }
            let mode = match axis.mode {
                AxisMode::Position => x_series::MODE_POSITION,
                AxisMode::Extended => x_series::MODE_EXTENDED_POSITION,
            };
            let err = |rig: &Rig, e| rig.axis_error(e);
            let current = self
                .bus
                .read_u8(axis.id, x_series::OPERATING_MODE.addr)
                .await
                .map_err(|e| err(self, e))?;
            if current != mode {
                self.bus
                    .write_u8(axis.id, x_series::TORQUE_ENABLE.addr, 0)
                    .await
                    .map_err(|e| err(self, e))?;
                self.bus
                    .write_u8(axis.id, x_series::OPERATING_MODE.addr, mode)
                    .await
                    .map_err(|e| err(self, e))?;
            }
            let m = crate::motion::AxisMotion::from_config(axis);
            self.bus
                .write_u32(axis.id, x_series::PROFILE_ACCELERATION.addr, m.profile_acceleration)
                .await
                .map_err(|e| err(self, e))?;
            self.bus
                .write_u32(axis.id, x_series::PROFILE_VELOCITY.addr, m.profile_velocity)
                .await
                .map_err(|e| err(self, e))?;
        }
        let light = self.config.light.id;
        self.bus.ping(light).await.map_err(|e| self.axis_error(e))?;
        let permille = (self.config.light.intensity.clamp(0.0, 1.0) * 1000.0).round() as u16;
        self.bus
            .write_u16(light, gonio_protocol::table::light::INTENSITY.addr, permille)
            .await
            .map_err(|e| self.axis_error(e))?;

        // Where the axes are, in the servos' own frame; then back on their turns.
        let ids = self.ids.clone();
        let raw: Vec<i32> = self
            .bus
            .sync_read_i32(x_series::PRESENT_POSITION.addr, &ids)
            .await
            .map_err(|e| self.axis_error(e))?
            .into_iter()
            .map(|(_, v)| v)
            .collect();
        for (i, &r) in raw.iter().enumerate() {
            if rebooted[i] && axes[i].mode == AxisMode::Extended {
                self.turns[i] = self.recover_turn(i, r)?;
            }
        }
        let present: Vec<i32> = raw.iter().zip(&self.turns).map(|(r, t)| r + t).collect();
        self.check_resting(&present)?;
        // Hold where we are: goal := present (the servos' frame), then torque on.
        let entries: Vec<(u8, i32)> = ids.iter().copied().zip(raw.iter().copied()).collect();
        self.bus
            .sync_write_i32(x_series::GOAL_POSITION.addr, &entries)
            .await
            .map_err(|e| self.axis_error(e))?;
        for &id in &ids {
            self.bus
                .write_u8(id, x_series::TORQUE_ENABLE.addr, 1)
                .await
                .map_err(|e| self.axis_error(e))?;
        }
        self.torque = true;
        self.ticks = present.clone();
        self.goals = present;
        self.known = true;
        self.publish_status(&[]);
        Ok(())
    }

    /// Where the rig last knew its axes (after any read or move this session), for the run
    /// file: a later process that must REBOOT a servo uses it to find the servo's turn.
    pub fn last_known(&self) -> Option<LastKnown> {
        self.known.then(|| LastKnown { ticks: self.ticks.clone(), goals: self.goals.clone() })
    }

    /// Tells a freshly opened rig where its axes were when an earlier session ended (from the
    /// run file), so that a REBOOT in [`Rig::prepare`] can restore the multi-turn count.
    /// Ignored when the lengths do not match the rig's axes or this session has read them.
    pub fn set_last_known(&mut self, last: LastKnown) {
        let n = self.ids.len();
        if !self.known && last.ticks.len() == n && last.goals.len() == n {
            self.reference = Some(last);
        }
    }

    /// REBOOT `id` and wait until it answers again.
    async fn reboot_and_wait(&mut self, id: u8) -> Result<(), RigError> {
        self.bus.reboot(id).await.map_err(|e| self.axis_error(e))?;
        let mut last = None;
        for _ in 0..REBOOT_PINGS {
            self.sleep(REBOOT_WAIT).await;
            match self.bus.ping(id).await {
                Ok(_) => return Ok(()),
                Err(e) => last = Some(e),
            }
        }
        Err(match last {
            Some(e) => self.axis_error(e),
            None => RigError::Config(format!("ID {id} did not come back after REBOOT")),
        })
    }

    /// The turn offset (ticks, a multiple of 4096; rig ticks = servo ticks + offset) of axis
    /// `i` that a REBOOT left reading `raw`: the one that puts it inside the span of the last
    /// move (last read … last goal, with margin) — nearest the last read position — or, without
    /// a known position, the only one inside the soft limits.
    fn recover_turn(&self, i: usize, raw: i32) -> Result<i32, RigError> {
        let name = self.config.axes[i].name.clone();
        let span = if self.known {
            Some((self.ticks[i], self.goals[i]))
        } else {
            self.reference.as_ref().map(|r| (r.ticks[i], r.goals[i]))
        };
        let (lo, hi) = self.soft_tick_range(i);
        if let Some((at, goal)) = span {
            let (a, b) = (at.min(goal) - SPAN_MARGIN, at.max(goal) + SPAN_MARGIN);
            let k = ((at - raw) as f64 / f64::from(TURN)).round() as i32;
            let best = (k - 2..=k + 2)
                .map(|k| k * TURN)
                .filter(|off| (a..=b).contains(&(raw + off)))
                .min_by_key(|off| (raw + off - at).abs());
            if let Some(off) = best {
                tracing::info!("{name}: multi-turn count restored after REBOOT ({off:+} ticks)");
                return Ok(off);
            }
        }
        let k_min = ((lo - raw) as f64 / f64::from(TURN)).ceil() as i32;
        let k_max = ((hi - raw) as f64 / f64::from(TURN)).floor() as i32;
        match k_max - k_min {
            0 => Ok(k_min * TURN),
            d if d < 0 => Err(RigError::Config(format!(
                "{name}: after REBOOT it reads {:.2}°, no whole number of motor turns puts that \
                 inside its soft limits; nothing moved",
                self.kin.tick_to_angle(i, raw)
            ))),
            _ => {
                let options: Vec<String> = (k_min..=k_max)
                    .map(|k| format!("{:.2}°", self.kin.tick_to_angle(i, raw + k * TURN)))
                    .collect();
                Err(RigError::Config(format!(
                    "{name}: its multi-turn count was lost (REBOOT) and the rig does not know \
                     where it was: it could be at any of {}; nothing moved — bring it near its \
                     zero by hand, power-cycle it and start again",
                    options.join(", ")
                )))
            }
        }
    }

    /// The soft limits of axis `i` in rig ticks (ascending).
    pub(super) fn soft_tick_range(&self, i: usize) -> (i32, i32) {
        let a = &self.config.axes[i];
        let sign = if a.sign < 0 { -1.0 } else { 1.0 };
        let t = |deg: f64| a.zero_ticks as f64 + sign * deg * a.ticks_per_deg;
        let (t1, t2) = (t(a.soft_min_deg), t(a.soft_max_deg));
        (t1.min(t2).ceil() as i32, t1.max(t2).floor() as i32)
    }

    /// Refuses to bring up a rig with an axis resting outside its soft limits (the first move
    /// would start from a place the config says the axis cannot be).
    fn check_resting(&self, present: &[i32]) -> Result<(), RigError> {
        for (i, (&t, a)) in present.iter().zip(&self.config.axes).enumerate() {
            let deg = self.kin.tick_to_angle(i, t);
            if deg < a.soft_min_deg - REST_TOLERANCE_DEG
                || deg > a.soft_max_deg + REST_TOLERANCE_DEG
            {
                let hint = if a.mode == AxisMode::Extended {
                    " (an extended-position servo that was power-cycled or rebooted away from \
                     this process forgets its motor turn)"
                } else {
                    ""
                };
                return Err(RigError::Config(format!(
                    "{} (ID {}) rests at {deg:.2}°, outside its soft limits {}°…{}°{hint}; \
                     nothing moved — move it inside its range by hand",
                    a.name, a.id, a.soft_min_deg, a.soft_max_deg
                )));
            }
        }
        Ok(())
    }
}
