//! Readout under motion, per plan pose: the move there starts as soon as the previous pose's
//! last frame has closed its shutter, and that frame reads out (its darks taken, the sample
//! committed) while the rig moves; a bracket that turns out to want more frames is measured
//! again. The bracket guesses the previous pose's exposures (started back to back on a camera
//! that overlaps exposures). Owns the order of these steps; the steps are the rig's,
//! `measure`'s and `commit`'s.

use std::time::Instant;

use tokio::sync::watch;

use super::{commit, stopped, Session};
use crate::bus::BusCounters;
use crate::engine::{Command, EngineError, Outcome};
use crate::measure::{Calibration, PoseMeasurement, Stage, Unfinished};
use crate::pose::Pose;
use crate::rig::{RigError, Settled};

/// A measured pose whose last frame reads out while the rig moves on (readout under motion).
pub(super) struct Carried {
    index: usize,
    pose: Pose,
    settled: Settled,
    unfinished: Unfinished,
    bus_before: BusCounters,
}

/// One plan pose: the move there — during which the previous pose's last frame reads out,
/// its missing darks are taken and it is committed (`Carried`) — then its bracket up to the
/// shutter of its last frame (`measure_pose_overlapped`), which it leaves in `carry`, or
/// committed when its outcome could not be predicted. A previous pose whose bracket wanted
/// more than predicted is measured again: back there after this move, then here again.
/// `Some(outcome)` when stopped.
pub(super) async fn measure_index(
    s: &mut Session<'_>,
    calibration: &Calibration,
    carry: &mut Option<Carried>,
    next_exposure: &mut u32,
    index: usize,
    pose: &Pose,
    total: usize,
) -> Result<Option<Outcome>, EngineError> {
    let rx = s.control.subscribe();
    let bus_before = s.rig.bus().counters();
    let t_move = s.rig.now_s();
    let wall = Instant::now();
    let moving = match s.rig.start_move(pose).await {
        Ok(m) => m,
        Err(RigError::Stopped) => return Ok(Some(stopped(s.control.current()))),
        Err(e) => return Err(e.into()),
    };
    s.wall.motion_s += wall.elapsed().as_secs_f64();
    let mut redo = None;
    if let Some(c) = carry.take() {
        if moving.is_none() {
            // Nothing moves: the readout overlaps nothing.
            finish_here(s, calibration, c, next_exposure, total).await?;
        } else {
            match finish_moving(s, c, &rx).await {
                Ok(Ok((c, m))) => commit(s, calibration, next_exposure, &c, m, total)?,
                Ok(Err(c)) => redo = Some(c),
                Err(EngineError::Rig(RigError::Stopped)) => {
                    return Ok(Some(stopped(s.control.current())))
                }
                Err(e) => return Err(e),
            }
        }
    }
    let wall = Instant::now();
    let mut settled = match moving {
        Some(m) => match s.rig.finish_move(m, Some(&rx)).await {
            Ok(x) => x,
            Err(RigError::Stopped) => return Ok(Some(stopped(s.control.current()))),
            Err(e) => return Err(e.into()),
        },
        None => match s.rig.move_to(pose, Some(&rx)).await {
            Ok(x) => x,
            Err(RigError::Stopped) => return Ok(Some(stopped(s.control.current()))),
            Err(e) => return Err(e.into()),
        },
    };
    s.motion_s += s.rig.now_s() - t_move;
    s.wall.motion_s += wall.elapsed().as_secs_f64();
    s.polls += u64::from(settled.polls);
    if let Some(c) = redo {
        // The previous pose's bracket wanted more frames than predicted: measure it again
        // there, then come back.
        let message = format!(
            "plan index {}: the bracket wanted more frames than predicted; measured again",
            c.index
        );
        s.log("remeasured", &message, serde_json::json!({ "plan_index": c.index }));
        let back = match again(s, calibration, next_exposure, c, &rx, total).await? {
            Some(outcome) => return Ok(Some(outcome)),
            None => s.rig.move_to(pose, Some(&rx)).await,
        };
        settled = match back {
            Ok(x) => x,
            Err(RigError::Stopped) => return Ok(Some(stopped(s.control.current()))),
            Err(e) => return Err(e.into()),
        };
    }
    let t_measure = s.rig.now_s();
    let wall = Instant::now();
    let (camera, mut light) = s.rig.optics();
    let stage = crate::measure::measure_pose_overlapped(
        camera,
        &mut light,
        &s.policy,
        &mut s.darks,
        *next_exposure,
        &s.guess,
    )
    .await?;
    s.measure_s += s.rig.now_s() - t_measure;
    s.wall.measure_s += wall.elapsed().as_secs_f64();
    // Counted now, not at its commit (which may come during the next move): the sentinel
    // due before the next pose sees it.
    s.sentinels.note_pose();
    match stage {
        Stage::Done(m) => {
            let c = Done { index, pose: *pose, settled, bus_before };
            commit(s, calibration, next_exposure, &c, m, total)?;
        }
        Stage::Reading(unfinished) => {
            *carry = Some(Carried { index, pose: *pose, settled, unfinished, bus_before });
        }
    }
    Ok(None)
}

/// A pose measured, ready to commit.
pub(super) struct Done {
    pub(super) index: usize,
    pub(super) pose: Pose,
    pub(super) settled: Settled,
    pub(super) bus_before: BusCounters,
}

impl Carried {
    fn done(&self) -> Done {
        Done {
            index: self.index,
            pose: self.pose,
            settled: self.settled.clone(),
            bus_before: self.bus_before,
        }
    }
}

/// Finishes a carried pose while the rig moves, watching `control`: Abort or EStop stops the
/// motion at once. `Ok(Err(c))`: its bracket wants more frames (measure it again).
async fn finish_moving(
    s: &mut Session<'_>,
    c: Carried,
    control: &watch::Receiver<Command>,
) -> Result<Result<(Done, PoseMeasurement), Done>, EngineError> {
    let done = c.done();
    let mut rx = control.clone();
    let stop = |c: &Command| matches!(c, Command::Abort | Command::EStop);
    let wall = Instant::now();
    let finished = {
        let (camera, mut light) = s.rig.optics();
        tokio::select! {
            r = c.unfinished.finish(camera, &mut light, &mut s.darks) => Some(r),
            _ = rx.wait_for(stop) => None,
        }
    };
    s.wall.measure_s += wall.elapsed().as_secs_f64();
    match finished {
        None => {
            s.rig.stop_motion().await?;
            Err(RigError::Stopped.into())
        }
        Some(r) => Ok(match r? {
            Some(m) => Ok((done, m)),
            None => Err(done),
        }),
    }
}

/// Finishes a carried pose with the rig still at it (nothing to overlap) and commits it;
/// measured again in place when its bracket wants more frames.
pub(super) async fn finish_here(
    s: &mut Session<'_>,
    calibration: &Calibration,
    c: Carried,
    next_exposure: &mut u32,
    total: usize,
) -> Result<(), EngineError> {
    let done = c.done();
    let t = s.rig.now_s();
    let wall = Instant::now();
    let (camera, mut light) = s.rig.optics();
    let m = match c.unfinished.finish(camera, &mut light, &mut s.darks).await? {
        Some(m) => m,
        None => {
            crate::measure::measure_pose_from(
                camera,
                &mut light,
                &s.policy,
                &mut s.darks,
                *next_exposure,
            )
            .await?
        }
    };
    s.measure_s += s.rig.now_s() - t;
    s.wall.measure_s += wall.elapsed().as_secs_f64();
    commit(s, calibration, next_exposure, &done, m, total)
}

/// Moves back to a pose whose bracket wanted more frames and measures it in full (no
/// overlap), then commits it. `Some(outcome)` when stopped.
async fn again(
    s: &mut Session<'_>,
    calibration: &Calibration,
    next_exposure: &mut u32,
    c: Done,
    rx: &watch::Receiver<Command>,
    total: usize,
) -> Result<Option<Outcome>, EngineError> {
    let t_move = s.rig.now_s();
    let settled = match s.rig.move_to(&c.pose, Some(rx)).await {
        Ok(x) => x,
        Err(RigError::Stopped) => return Ok(Some(stopped(s.control.current()))),
        Err(e) => return Err(e.into()),
    };
    let t_measure = s.rig.now_s();
    s.motion_s += t_measure - t_move;
    s.polls += u64::from(settled.polls);
    let (camera, mut light) = s.rig.optics();
    let m = crate::measure::measure_pose_from(
        camera,
        &mut light,
        &s.policy,
        &mut s.darks,
        *next_exposure,
    )
    .await?;
    s.measure_s += s.rig.now_s() - t_measure;
    let done = Done { settled, ..c };
    commit(s, calibration, next_exposure, &done, m, total)?;
    Ok(None)
}
