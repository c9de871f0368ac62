//! Moving the rig to a pose: kinematics (every soft limit and rule checked before any Goal
//! Position is sent), one Sync Write for all axes, a sleep through the travel the motion model
//! predicts (the first poll timed to reach the servos as the trapezoid ends: `first_poll_s`),
//! then polling Moving and Present Position by Sync Read until still (the next poll when the
//! farthest axis can have braked to its goal; a timeout derived from the move's estimate), and
//! settling counted from the poll that found the axes still. Owns no radiometry.

use std::time::Duration;

use gonio_protocol::table::x_series;
use tokio::sync::watch;

use super::{Rig, RigError};
use crate::control::Command;
use crate::pose::Pose;

/// Moving (122) through Present Position (132..136) in one Sync Read.
const POLL_ADDR: u16 = x_series::MOVING.addr;
const POLL_LEN: u16 = x_series::PRESENT_POSITION.addr + 4 - x_series::MOVING.addr;
/// The controller's timers wake on whole milliseconds (tokio's timer wheel): a sleep ends at
/// the first tick at or after its deadline.
pub const TIMER_TICK: Duration = Duration::from_millis(1);
/// Least interval between two polls of one leg (the second when the first found an axis moving).
const POLL_EVERY: Duration = Duration::from_millis(2);
/// A leg's first poll reaches the servos this long after the slowest axis's trapezoid ends:
/// far above the rounding of the two profile computations (the controller's and the servo's,
/// ~1e-12 s), far below a poll (~3 ms). A poll that still finds an axis moving costs one more.
pub const POLL_MARGIN: Duration = Duration::from_micros(20);
/// Wire bytes of a Sync Write (header, ID, length, instruction, address, data length, CRC)
/// and per axis (ID + 4 data bytes); of a Sync Read before its one byte per ID (Protocol 2.0).
const SYNC_WRITE_BYTES: usize = 14;
const SYNC_WRITE_PER_AXIS: usize = 5;
const SYNC_READ_BYTES: usize = 14;
/// A settled axis is within this many ticks of its goal.
const TOLERANCE_TICKS: i32 = 2;

/// Where a move ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Settled {
    /// Present positions after settling, config order.
    pub ticks: Vec<i32>,
    /// The pose the encoders show (the value's angles).
    pub actual: Pose,
    /// The motion model's estimate of the move (travel + settle), seconds.
    pub estimate_s: f64,
    /// Sync Reads it took to see the move finish.
    pub polls: u32,
}

/// A move under way ([`Rig::start_move`]): its first leg's Goal Position is sent; the rig may
/// do other work (read a frame out, take dark frames) until [`Rig::finish_move`].
#[derive(Debug)]
pub struct Moving {
    /// The leg in flight.
    leg: Leg,
    /// Legs still to go after it.
    rest: std::vec::IntoIter<Vec<i32>>,
}

/// One leg sent: its targets and timing.
#[derive(Debug)]
struct Leg {
    targets: Vec<i32>,
    mv: crate::motion::MoveTime,
    /// Rig time the Sync Write went out.
    start: f64,
    /// Rig time the travel is predicted to end at the latest (the Sync Write on the wire and
    /// through the adapter + the travel).
    travel_end: f64,
    /// Rig time the first poll is sent ([`first_poll_s`] after `start`).
    first_poll: f64,
}

/// When a leg's first poll is sent, seconds after its Sync Write of the goals (`axes` of
/// them) was handed to the port: it reaches the servos [`POLL_MARGIN`] after the travel ends,
/// both counted from the goals' arrival — the goals' wire time + the travel − the poll's wire
/// time + the margin. Both packets cross the same adapter one after the other, so its latency
/// delays both alike and cancels; where it does not, the poll finds an axis moving and the
/// next one waits for it (`Rig::settle_leg`). Settling still counts from the latest moment the
/// poll that finds the axes still can have reached them (its wire time + the adapter latency).
pub fn first_poll_s(timing: &crate::bus::BusTiming, axes: usize, travel_s: f64) -> f64 {
    let goals = timing.wire_time(SYNC_WRITE_BYTES + SYNC_WRITE_PER_AXIS * axes);
    let poll = timing.wire_time(poll_bytes(axes));
    goals.as_secs_f64() + travel_s - poll.as_secs_f64() + POLL_MARGIN.as_secs_f64()
}

/// Wire bytes of the poll (a Sync Read of Moving..Present Position) of `axes` servos.
fn poll_bytes(axes: usize) -> usize {
    SYNC_READ_BYTES + axes
}

impl Moving {
    /// Rig time the first leg's travel is predicted to end.
    pub fn travel_end_s(&self) -> f64 {
        self.leg.travel_end
    }
}

impl Rig {
    /// Moves to `pose` and waits until every axis is still at its goal; returns the actual
    /// pose. Unreachable poses are refused before anything is sent. While waiting, `control`
    /// is watched: Abort or EStop stops all motion at once and returns [`RigError::Stopped`].
    ///
    /// A move whose direct path would pass the light and camera closer than
    /// `min_separation_deg` goes in legs (`kinematics::path::route`), each a move of its own.
    pub async fn move_to(
        &mut self,
        pose: &Pose,
        control: Option<&watch::Receiver<Command>>,
    ) -> Result<Settled, RigError> {
        match self.start_move(pose).await? {
            Some(moving) => self.finish_move(moving, control).await,
            None => Ok(Settled {
                actual: self.kin.to_pose(&self.ticks),
                ticks: self.ticks.clone(),
                estimate_s: 0.0,
                polls: 0,
            }),
        }
    }

    /// Starts the move to `pose` as [`Rig::move_to`] does — every check first, then the first
    /// leg's Sync Write — and returns at once (`None`: no leg, nothing to do). The caller
    /// must end it with [`Rig::finish_move`] (or stop the rig); whatever it does meanwhile
    /// must not need the rig still.
    pub async fn start_move(&mut self, pose: &Pose) -> Result<Option<Moving>, RigError> {
        let targets = self.kin.to_ticks(pose, &self.ticks)?;
        let route = self.kin.route(&self.motion, &self.ticks, &targets)?;
        if route.legs.len() > 1 {
            tracing::info!(
                legs = route.legs.len(),
                closest_deg = route.closest_deg,
                "the direct move passes too close to the light: moving in legs"
            );
        }
        let mut legs = route.legs.into_iter();
        let Some(first) = legs.next() else {
            return Ok(None);
        };
        let leg = self.send_leg(first).await?;
        Ok(Some(Moving { leg, rest: legs }))
    }

    /// Ends a move [`Rig::start_move`] began: waits through the first leg's travel (unless it
    /// is over), polls until still, settles; then the remaining legs, each in full. `control`
    /// as in [`Rig::move_to`].
    pub async fn finish_move(
        &mut self,
        moving: Moving,
        control: Option<&watch::Receiver<Command>>,
    ) -> Result<Settled, RigError> {
        let Moving { leg, rest } = moving;
        let mut settled = self.settle_leg(leg, control).await?;
        let (mut polls, mut estimate_s) = (settled.polls, settled.estimate_s);
        for targets in rest {
            let leg = self.send_leg(targets).await?;
            settled = self.settle_leg(leg, control).await?;
            polls += settled.polls;
            estimate_s += settled.estimate_s;
        }
        Ok(Settled { polls, estimate_s, ..settled })
    }

    /// One simultaneous move of every axis to `targets` (already checked): the Sync Write.
    async fn send_leg(&mut self, targets: Vec<i32>) -> Result<Leg, RigError> {
        let mv = self.motion.move_time(&self.ticks, &targets);
        let entries: Vec<(u8, i32)> = (0..self.ids.len())
            .map(|i| (self.ids[i], self.rig_to_servo_ticks(i, targets[i])))
            .collect();
        self.bus
            .sync_write_i32(x_series::GOAL_POSITION.addr, &entries)
            .await
            .map_err(|e| self.axis_error(e))?;
        self.goals = targets.clone();
        let start = self.now_s();
        // The servos start once the Sync Write is on the wire; sleep through the travel the
        // model predicts from then, so that one poll usually finds the move over.
        let timing = self.bus.timing();
        let n = self.ids.len();
        let on_wire =
            timing.wire_time(SYNC_WRITE_BYTES + SYNC_WRITE_PER_AXIS * n) + timing.adapter_latency;
        let travel_end = start + on_wire.as_secs_f64() + mv.travel.as_secs_f64();
        let first_poll = start + first_poll_s(&timing, n, mv.travel.as_secs_f64());
        Ok(Leg { targets, mv, start, travel_end, first_poll })
    }

    /// The rest of a leg: sleep through the predicted travel, poll until still (a poll that
    /// finds an axis short of its goal is followed by one timed for when the farthest axis can
    /// have braked to it, at least `POLL_EVERY` later), settle from the latest moment the
    /// servos can have sampled the poll that found them still.
    async fn settle_leg(
        &mut self,
        leg: Leg,
        control: Option<&watch::Receiver<Command>>,
    ) -> Result<Settled, RigError> {
        let Leg { targets, mv, start, travel_end: _, first_poll } = leg;
        let timeout = mv.total() * 2 + Duration::from_secs(2);
        let timing = self.bus.timing();
        let n = self.ids.len();
        let arrive =
            |bytes: usize| (timing.wire_time(bytes) + timing.adapter_latency).as_secs_f64();
        self.sleep_until(first_poll, control).await?;
        let ids = self.ids.clone();
        let mut polls = 0;
        // The latest moment the servos can have sampled the poll that first finds them still:
        // the move ended before it, so settling counts from it.
        let mut sampled;
        loop {
            let sent = self.now_s();
            sampled = sent + arrive(poll_bytes(n));
            let replies = self
                .bus
                .sync_read(POLL_ADDR, POLL_LEN, &ids)
                .await
                .map_err(|e| self.axis_error(e))?;
            polls += 1;
            let mut still = true;
            for (i, (_, data)) in replies.iter().enumerate() {
                let moving = data.first().copied().unwrap_or(1) != 0;
                let off = usize::from(x_series::PRESENT_POSITION.addr - POLL_ADDR);
                let present = data
                    .get(off..off + 4)
                    .and_then(|b| b.try_into().ok())
                    .map(i32::from_le_bytes)
                    .ok_or_else(|| RigError::Sim(format!("short poll reply from ID {}", ids[i])))?;
                let present = self.servo_to_rig_ticks(i, present);
                self.ticks[i] = present;
                if moving || (present - targets[i]).abs() > TOLERANCE_TICKS {
                    still = false;
                }
            }
            self.publish_status(&[]);
            if still {
                break;
            }
            if self.now_s() - start > timeout.as_secs_f64() {
                let i =
                    (0..ids.len()).max_by_key(|&i| (self.ticks[i] - targets[i]).abs()).unwrap_or(0);
                return Err(RigError::NotSettled {
                    axis: self.axis_name(ids[i]),
                    id: ids[i],
                    present: self.ticks[i],
                    goal: targets[i],
                    timeout,
                });
            }
            // Sampled no earlier than `sent` + its wire time, the axes need at least the
            // braking time from there: the next poll reaches them then (wire times cancel).
            let left = self.motion.braking_seconds(&self.ticks, &targets);
            let next = (sent + left + POLL_MARGIN.as_secs_f64())
                .max(self.now_s() + POLL_EVERY.as_secs_f64());
            self.sleep_until(next, control).await?;
        }
        if !mv.settle.is_zero() {
            self.sleep_until(sampled + mv.settle.as_secs_f64(), control).await?;
        }
        Ok(Settled {
            actual: self.kin.to_pose(&self.ticks),
            ticks: self.ticks.clone(),
            estimate_s: mv.total().as_secs_f64(),
            polls,
        })
    }

    /// Sleeps until rig time `t` (seconds, [`Rig::now_s`]), watching `control` as
    /// [`Rig::sleep_watching`] does; returns at once when `t` has passed.
    async fn sleep_until(
        &mut self,
        t: f64,
        control: Option<&watch::Receiver<Command>>,
    ) -> Result<(), RigError> {
        let d = t - self.now_s();
        if d > 0.0 {
            self.sleep_watching(Duration::from_secs_f64(d), control).await?;
        }
        Ok(())
    }

    /// Sleeps `d` on the rig's clock unless Abort or EStop arrives; then stops all motion.
    async fn sleep_watching(
        &mut self,
        d: Duration,
        control: Option<&watch::Receiver<Command>>,
    ) -> Result<(), RigError> {
        let d = d.div_f64(self.time_scale);
        let Some(rx) = control else {
            tokio::time::sleep(d).await;
            return Ok(());
        };
        let mut rx = rx.clone();
        let stop = |c: &Command| matches!(c, Command::Abort | Command::EStop);
        if stop(&rx.borrow()) {
            self.stop_motion().await?;
            return Err(RigError::Stopped);
        }
        tokio::select! {
            _ = tokio::time::sleep(d) => Ok(()),
            r = rx.wait_for(stop) => {
                if r.is_ok() {
                    self.stop_motion().await?;
                    return Err(RigError::Stopped);
                }
                tokio::time::sleep(d).await;
                Ok(())
            }
        }
    }
}
