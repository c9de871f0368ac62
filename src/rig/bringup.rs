//! Bringing the rig up without moving it — ping, model check, latched hardware errors (REBOOT
//! only on request), operating mode, motion profile, Goal := Present, torque on — and the
//! whole-turn bookkeeping of extended-position axes: a REBOOT loses the multi-turn count, so
//! Present Position comes back within one motor turn and is put back on the turn the servo
//! reported just before the REBOOT, before anything moves. Owns no motion (mover) and no
//! status (mod).

use std::time::Duration;

use gonio_protocol::table::x_series;

use super::{Rig, RigError};
use crate::bus::{BusClient, BusError, HardwareErrorBits};
use crate::config::{AxisConfig, AxisMode};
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
        let mut before_reboot: Vec<Option<i32>> = Vec::with_capacity(axes.len());
        for axis in &axes {
            self.check_model(axis).await?;
            before_reboot.push(self.clear_latched_error(axis, reboot_alerted).await?);
            self.set_mode_and_profile(axis).await?;
        }
        self.bring_up_light().await?;
        // A device slower to answer than the config says would time out every reply.
        let devices: Vec<u8> = axes.iter().map(|a| a.id).chain([self.config.light.id]).collect();
        self.wire(async |b| b.check_return_delay(&devices).await).await?;
        // Where the axes are, in the servos' own frame; then back on their turns.
        let ids = self.ids.clone();
        let raw: Vec<i32> = self
            .wire(async |b| b.sync_read_i32(x_series::PRESENT_POSITION.addr, &ids).await)
            .await?
            .into_iter()
            .map(|(_, v)| v)
            .collect();
        self.restore_turns(&raw, &before_reboot);
        let present: Vec<i32> = raw.iter().zip(&self.turns).map(|(r, t)| r + t).collect();
        self.check_resting(&present)?;
        self.hold_here(&raw).await?;
        self.ticks = present.clone();
        self.goals = present;
        self.publish_status(&[]);
        Ok(())
    }

    /// One bus call, its error named by the axis (or light) it concerns — the one place the
    /// rig maps bus errors.
    pub(super) async fn wire<T>(
        &mut self,
        call: impl AsyncFnOnce(&mut BusClient) -> Result<T, BusError>,
    ) -> Result<T, RigError> {
        let result = call(&mut self.bus).await;
        result.map_err(|e| self.axis_error(e))
    }

    /// Pings the axis and refuses a device that is not an X-series servo.
    async fn check_model(&mut self, axis: &AxisConfig) -> Result<(), RigError> {
        let info = self.wire(async |b| b.ping(axis.id).await).await?;
        if gonio_protocol::table::table_for_model(info.model)
            .is_none_or(|t| t.name.contains("Light"))
        {
            return Err(RigError::WrongDevice {
                id: axis.id,
                found: info.model_name().map_or(format!("model {}", info.model), str::to_string),
                expected: "an X-series servo",
            });
        }
        Ok(())
    }

    /// A latched hardware error: an error naming the axis, or (when `reboot_alerted`) a REBOOT
    /// that clears it. Returns the Present Position read just before the REBOOT, if any.
    async fn clear_latched_error(
        &mut self,
        axis: &AxisConfig,
        reboot_alerted: bool,
    ) -> Result<Option<i32>, RigError> {
        let hw = match self.bus.read_u8(axis.id, x_series::HARDWARE_ERROR_STATUS.addr).await {
            Ok(v) => v,
            Err(BusError::HardwareAlert { bits, .. }) => bits.0,
            Err(e) => return Err(self.axis_error(e)),
        };
        if hw == 0 {
            return Ok(None);
        }
        if !reboot_alerted {
            let bits = HardwareErrorBits(hw);
            return Err(self.axis_error(BusError::HardwareAlert {
                id: axis.id,
                bits,
                error: None,
            }));
        }
        tracing::warn!("{}: rebooting to clear hardware error {hw:#04x}", axis.name);
        let (data, _) = self
            .wire(async |b| b.read_with_alert(axis.id, x_series::PRESENT_POSITION.addr, 4).await)
            .await?;
        let at = data.get(..4).and_then(|b| b.try_into().ok()).map(i32::from_le_bytes);
        let at = at.ok_or_else(|| {
            RigError::Config(format!("{}: short Present Position reply", axis.name))
        })?;
        self.reboot_and_wait(axis.id).await?;
        Ok(Some(at))
    }

    /// The axis's operating mode (torque off only when it must change) and motion profile.
    async fn set_mode_and_profile(&mut self, axis: &AxisConfig) -> Result<(), RigError> {
        let id = axis.id;
        let mode = match axis.mode {
            AxisMode::Position => x_series::MODE_POSITION,
            AxisMode::Extended => x_series::MODE_EXTENDED_POSITION,
        };
        let current =
            self.wire(async |b| b.read_u8(id, x_series::OPERATING_MODE.addr).await).await?;
        if current != mode {
            self.wire(async |b| b.write_u8(id, x_series::TORQUE_ENABLE.addr, 0).await).await?;
            self.wire(async |b| b.write_u8(id, x_series::OPERATING_MODE.addr, mode).await).await?;
        }
        let m = crate::motion::AxisMotion::from_config(axis);
        let (pa, pv) = (m.profile_acceleration, m.profile_velocity);
        self.wire(async |b| b.write_u32(id, x_series::PROFILE_ACCELERATION.addr, pa).await).await?;
        self.wire(async |b| b.write_u32(id, x_series::PROFILE_VELOCITY.addr, pv).await).await
    }

    /// Pings the light controller and sets its intensity (in ‰ of full power).
    async fn bring_up_light(&mut self) -> Result<(), RigError> {
        let light = self.config.light.id;
        self.wire(async |b| b.ping(light).await).await?;
        let permille = (self.config.light.intensity.clamp(0.0, 1.0) * 1000.0).round() as u16;
        let addr = gonio_protocol::table::light::INTENSITY.addr;
        self.wire(async |b| b.write_u16(light, addr, permille).await).await
    }

    /// Puts every rebooted extended-position axis back on the motor turn it reported before
    /// the REBOOT: the whole turns between the two readings are the count the REBOOT lost.
    fn restore_turns(&mut self, raw: &[i32], before_reboot: &[Option<i32>]) {
        for (i, &r) in raw.iter().enumerate() {
            let axis = &self.config.axes[i];
            if let (Some(at), AxisMode::Extended) = (before_reboot[i], axis.mode) {
                let lost = ((at - r) as f64 / f64::from(TURN)).round() as i32 * TURN;
                if lost != 0 {
                    tracing::info!("{}: multi-turn count restored ({lost:+} ticks)", axis.name);
                }
                self.turns[i] += lost;
            }
        }
    }

    /// Holds every axis where it is: Goal Position := Present (`raw`, the servos' frame) in
    /// one Sync Write, then torque on.
    async fn hold_here(&mut self, raw: &[i32]) -> Result<(), RigError> {
        let ids = self.ids.clone();
        let entries: Vec<(u8, i32)> = ids.iter().copied().zip(raw.iter().copied()).collect();
        self.wire(async |b| b.sync_write_i32(x_series::GOAL_POSITION.addr, &entries).await).await?;
        for &id in &ids {
            self.wire(async |b| b.write_u8(id, x_series::TORQUE_ENABLE.addr, 1).await).await?;
        }
        self.torque = true;
        Ok(())
    }

    /// REBOOT `id` and wait until it answers again.
    async fn reboot_and_wait(&mut self, id: u8) -> Result<(), RigError> {
        self.wire(async |b| b.reboot(id).await).await?;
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
