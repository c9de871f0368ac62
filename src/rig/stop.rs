//! Stopping the rig: every axis at once in one Sync Write (Profile Acceleration 0 so the servo
//! does not brake through its profile, Goal Position := Present Position, torque kept on), then
//! reading the devices' own registers back until every axis is still, and putting the profile
//! back. Owns the stop and its read-back; moving (mover) and bring-up (bringup) are elsewhere.

use std::time::Duration;

use gonio_protocol::table::x_series;
use serde::Serialize;

use super::{Rig, RigError};
use crate::motion::AxisMotion;

/// Profile Acceleration (108), Profile Velocity (112) and Goal Position (116): one Sync Write.
const STOP_ADDR: u16 = x_series::PROFILE_ACCELERATION.addr;
const STOP_LEN: u16 = x_series::GOAL_POSITION.addr + 4 - STOP_ADDR;
/// Goal Position (116) through Present Position (132..136), Moving (122) between: one Sync Read.
const READ_ADDR: u16 = x_series::GOAL_POSITION.addr;
const READ_LEN: u16 = x_series::PRESENT_POSITION.addr + 4 - READ_ADDR;
/// Read-back interval (rig time) while an axis still moves after the stop.
const READ_EVERY: Duration = Duration::from_millis(2);

/// One axis as the read-back after a stop found it (the device's registers, rig frame).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AxisStop {
    pub name: String,
    pub id: u8,
    pub goal_ticks: i32,
    pub present_ticks: i32,
    pub position_deg: f64,
    /// Moving (122) at the last read.
    pub moving: bool,
    /// Moving at the first read after the stop (the stop caught the axis in motion).
    pub moving_at_stop: bool,
}

/// What [`Rig::hold_still`] read back.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StopReport {
    pub axes: Vec<AxisStop>,
    /// Every axis reported still (false: `within` passed first).
    pub still: bool,
    /// Rig time of the read that found every axis still (or of the last read), seconds.
    pub still_rig_s: f64,
    /// Read-backs it took.
    pub reads: u32,
}

impl Rig {
    /// Stops all motion now with one Sync Write to every axis: Profile Acceleration 0, the
    /// axis's Profile Velocity, Goal Position := Present Position. With acceleration 0 the servo
    /// stops at once instead of braking through its profile (at 30°/s and 60°/s² that ramp is
    /// 0.5 s and 7.5° past the stop point, then back); torque stays on, so the arms hold.
    /// [`Rig::hold_still`] puts the profile back once the axes are still, and bring-up sets it
    /// before any later move. Best effort on a failing bus: when the group read fails each axis
    /// is read alone; an axis whose position cannot be read gets its torque dropped instead (a
    /// servo with a latched shutdown error has none already). The first error is returned after
    /// every axis was dealt with.
    pub async fn stop_motion(&mut self) -> Result<(), RigError> {
        let ids = self.ids.clone();
        let mut first_err = None;
        let raw: Vec<Option<i32>> =
            match self.bus.sync_read_i32(x_series::PRESENT_POSITION.addr, &ids).await {
                Ok(r) => r.into_iter().map(|(_, v)| Some(v)).collect(),
                Err(e) => {
                    first_err = Some(self.axis_error(e));
                    let mut each = Vec::with_capacity(ids.len());
                    for &id in &ids {
                        // A servo with a latched error still reports where it is.
                        let r = self.bus.read_with_alert(id, x_series::PRESENT_POSITION.addr, 4);
                        let v = r.await.ok().and_then(|(d, _)| d.get(..4)?.try_into().ok());
                        each.push(v.map(i32::from_le_bytes));
                    }
                    each
                }
            };
        let entries: Vec<(u8, Vec<u8>)> = ids
            .iter()
            .zip(&raw)
            .zip(&self.config.axes)
            .filter_map(|((&id, r), axis)| {
                let goal = (*r)?;
                let pv = AxisMotion::from_config(axis).profile_velocity;
                let mut data = Vec::with_capacity(usize::from(STOP_LEN));
                data.extend_from_slice(&0u32.to_le_bytes());
                data.extend_from_slice(&pv.to_le_bytes());
                data.extend_from_slice(&goal.to_le_bytes());
                Some((id, data))
            })
            .collect();
        if let Err(e) = self.bus.sync_write(STOP_ADDR, STOP_LEN, &entries).await {
            first_err.get_or_insert(self.axis_error(e));
        }
        for (i, r) in raw.iter().enumerate() {
            match r {
                Some(v) => {
                    self.ticks[i] = self.servo_to_rig_ticks(i, *v);
                    self.goals[i] = self.ticks[i];
                }
                None => {
                    // Cannot hold it where it is: let it go rather than leave a goal pending.
                    // (A latched alert makes the reply an error even though the write happens.)
                    let _ = self.bus.write_u8(ids[i], x_series::TORQUE_ENABLE.addr, 0).await;
                }
            }
        }
        self.publish_status(&[]);
        first_err.map_or(Ok(()), Err)
    }

    /// After [`Rig::stop_motion`]: reads Goal Position, Moving and Present Position back from
    /// every servo (one Sync Read; the devices' registers, not the rig's bookkeeping) every
    /// 2 ms of rig time until no axis moves or `within` of rig time has passed, then writes each
    /// axis's Profile Acceleration back (no Goal Position is written: nothing moves).
    pub async fn hold_still(&mut self, within: Duration) -> Result<StopReport, RigError> {
        let ids = self.ids.clone();
        let start = self.now_s();
        let mut first: Option<Vec<bool>> = None;
        let mut reads = 0;
        loop {
            let replies = self
                .bus
                .sync_read(READ_ADDR, READ_LEN, &ids)
                .await
                .map_err(|e| self.axis_error(e))?;
            // The servos sampled before their replies came back: an upper bound of when.
            let sampled = self.now_s();
            reads += 1;
            let mut axes = Vec::with_capacity(ids.len());
            for (i, (id, data)) in replies.iter().enumerate() {
                let field = |addr: u16, len: usize| {
                    let off = usize::from(addr - READ_ADDR);
                    data.get(off..off + len)
                        .ok_or_else(|| RigError::Sim(format!("short read-back reply from ID {id}")))
                };
                let i32_at = |addr| -> Result<i32, RigError> {
                    let b = field(addr, 4)?;
                    Ok(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                };
                let goal = self.servo_to_rig_ticks(i, i32_at(x_series::GOAL_POSITION.addr)?);
                let present = self.servo_to_rig_ticks(i, i32_at(x_series::PRESENT_POSITION.addr)?);
                let moving = field(x_series::MOVING.addr, 1)?[0] != 0;
                self.ticks[i] = present;
                self.goals[i] = goal;
                axes.push(AxisStop {
                    name: self.axis_name(*id),
                    id: *id,
                    goal_ticks: goal,
                    present_ticks: present,
                    position_deg: self.kin.tick_to_angle(i, present),
                    moving,
                    moving_at_stop: moving,
                });
            }
            let at_stop = first.get_or_insert_with(|| axes.iter().map(|a| a.moving).collect());
            for (a, m) in axes.iter_mut().zip(at_stop.iter()) {
                a.moving_at_stop = *m;
            }
            let still = axes.iter().all(|a| !a.moving);
            if still || self.now_s() - start >= within.as_secs_f64() {
                self.publish_status(&[]);
                if still {
                    self.restore_profile().await?;
                }
                return Ok(StopReport { axes, still, still_rig_s: sampled, reads });
            }
            self.sleep(READ_EVERY).await;
        }
    }

    /// Profile Acceleration of every axis as the config sets it (one Sync Write; no goal).
    async fn restore_profile(&mut self) -> Result<(), RigError> {
        let entries: Vec<(u8, [u8; 4])> = self
            .config
            .axes
            .iter()
            .map(|a| (a.id, AxisMotion::from_config(a).profile_acceleration.to_le_bytes()))
            .collect();
        self.bus
            .sync_write(x_series::PROFILE_ACCELERATION.addr, 4, &entries)
            .await
            .map_err(|e| self.axis_error(e))
    }
}
