//! Bringing the rig up without moving it — ping, model check, latched hardware errors (REBOOT
//! only on request), operating mode, motion profile, Goal := Present, torque on — and the
//! whole-turn bookkeeping of extended-position axes: a REBOOT loses the multi-turn count, so
//! Present Position comes back within one motor turn and is put back on the turn the servo
//! reported just before the REBOOT, before anything moves. Owns no motion (mover) and no
//! status (mod).

use std::time::Duration;

use gonio_protocol::table::x_series;

use super::{Rig, RigError};
use crate::bus::{BusError, HardwareErrorBits};
use crate::config::AxisMode;
use gonio_protocol::units::TICKS_PER_REV;

/// One motor turn, ticks.
const TURN: i32 = TICKS_PER_REV as i32;
/// How far (degrees at the arm) outside its soft limits an axis may rest at bring-up (tick
/// rounding, sag) before the rig refuses to move it.
const REST_TOLERANCE_DEG: f64 = 1.0;
/// After a REBOOT the device restarts: wait this long, then ping until it answers.
const REBOOT_WAIT: Duration = Duration::from_millis(50);
const REBOOT_PINGS: u32 = 20;

impl Rig {
    /// Brings the rig up without moving it: pings every axis and the light, checks models,
    /// fixes operating mode (torque off only when it must change), sets the motion profile,
    /// sets Goal Position := Present Position and enables torque (holding where it is).
    ///
    /// A latched hardware error is an error naming the axis unless `reboot_alerted`, in which
    /// case that servo is REBOOTed first (an explicit user request, e.g. `--resume`). Its
    /// Present Position is read just before (a servo with a latched error still answers reads,
    /// Alert set) and, for an extended-position axis, restored afterwards to that motor turn
    /// (the REBOOT resets it to within one turn). An axis resting outside its soft limits is an
    /// error, and nothing moves.
    pub async fn prepare(&mut self, reboot_alerted: bool) -> Result<(), RigError> {
        let axes = self.config.axes.clone();
        // Per rebooted axis, its Present Position (servo frame) just before the REBOOT.
        let mut before_reboot: Vec<Option<i32>> = vec![None; axes.len()];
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
                let (data, _) = self
                    .bus
                    .read_with_alert(axis.id, x_series::PRESENT_POSITION.addr, 4)
                    .await
                    .map_err(|e| self.axis_error(e))?;
                let at = data.get(..4).and_then(|b| b.try_into().ok()).map(i32::from_le_bytes);
                let at = at.ok_or_else(|| {
                    RigError::Config(format!("{}: short Present Position reply", axis.name))
                })?;
                self.reboot_and_wait(axis.id).await?;
                before_reboot[i] = Some(at);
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
            if let (Some(at), AxisMode::Extended) = (before_reboot[i], axes[i].mode) {
                // Whole turns between the reading before and after: the count the REBOOT lost.
                let lost = ((at - r) as f64 / f64::from(TURN)).round() as i32 * TURN;
                if lost != 0 {
                    tracing::info!("{}: multi-turn count restored ({lost:+} ticks)", axes[i].name);
                }
                self.turns[i] += lost;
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
        self.publish_status(&[]);
        Ok(())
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

    /// Refuses to bring up a rig with an axis resting outside its soft limits (the first move
    /// would start from a place the config says the axis cannot be).
    fn check_resting(&self, present: &[i32]) -> Result<(), RigError> {
        for (i, (&t, a)) in present.iter().zip(&self.config.axes).enumerate() {
            let deg = self.kin.tick_to_angle(i, t);
            if deg < a.soft_min_deg - REST_TOLERANCE_DEG
                || deg > a.soft_max_deg + REST_TOLERANCE_DEG
            {
                let hint = if a.mode == AxisMode::Extended {
                    " (an extended-position servo forgets its motor turn when it is \
                     power-cycled or rebooted by other software)"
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
