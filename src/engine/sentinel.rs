//! Sentinel poses (`[capture] sentinel_every`): the schedule — right after calibration (resumed:
//! before the session's first pose), every N poses or M minutes of rig time, at the end — and
//! the step: back to the fixed sentinel pose, measured like a sample, committed to the run's
//! series (`store::sentinels`). The correction is `store::drift`'s, the loop's order `run`'s.

use tokio::sync::broadcast;

use super::{combine, EngineError, Event, JobControl};
use crate::config::{RigConfig, SentinelEvery, SENTINEL_FIRST_REPEATS, SENTINEL_REPEATS};
use crate::measure::{self, BracketPolicy, Calibration, DarkCache};
use crate::pose::Pose;
use crate::rig::Rig;
use crate::sample::flags;
use crate::store::{drift, RunStore, Sentinel};

/// The sentinel schedule of one capture session.
#[derive(Clone, Debug)]
pub(super) struct Sentinels {
    every: Option<SentinelEvery>,
    pose: Pose,
    /// This session's number (one more than the run's last sentinel's).
    session: u32,
    next_seq: u32,
    /// Run rig time of this session's last sentinel; `None` before its first.
    last_s: Option<f64>,
    /// Poses measured since then.
    poses_since: usize,
}

/// What taking a sentinel needs from the capture session.
pub(super) struct Step<'a> {
    pub rig: &'a mut Rig,
    pub policy: &'a BracketPolicy,
    pub darks: &'a mut DarkCache,
    pub calibration: &'a Calibration,
    pub control: &'a JobControl,
    pub store: &'a RunStore,
    pub events: &'a broadcast::Sender<Event>,
    /// The bracket's first exposure; updated as after a pose.
    pub next_exposure: &'a mut u32,
    /// Run rig time = `offset_s + rig.now_s() − start_s`.
    pub start_s: f64,
    pub offset_s: f64,
}

impl Sentinels {
    /// The schedule `config` asks for, continuing the run's series in `store`.
    pub fn new(config: &RigConfig, store: &RunStore) -> Result<Self, EngineError> {
        let last = store.sentinels()?.pop();
        Ok(Sentinels {
            every: config.capture.sentinel_every,
            pose: config.capture.sentinel_pose,
            session: last.as_ref().map_or(0, |s| s.session + 1),
            next_seq: last.as_ref().map_or(0, |s| s.seq + 1),
            last_s: None,
            poses_since: 0,
        })
    }

    /// Where a resumed run's clock goes on: the rig time of its latest sample or sentinel
    /// (0 for a new run).
    pub fn run_clock_s(store: &RunStore) -> Result<f64, EngineError> {
        let sentinels = store.sentinels()?.into_iter().map(|s| s.rig_time_s);
        let samples = store.samples_raw()?.into_iter().map(|s| s.rig_time_s);
        Ok(sentinels.chain(samples).fold(0.0, f64::max))
    }

    /// With sentinels on, the sentinel pose must be reachable, like every plan pose, before
    /// anything moves.
    pub fn check(rig: &Rig) -> Result<(), EngineError> {
        let c = &rig.config().capture;
        if c.sentinel_every.is_none() {
            return Ok(());
        }
        let kin = rig.kinematics();
        kin.to_ticks(&c.sentinel_pose, &kin.home_ticks()).map(|_| ()).map_err(|reason| {
            EngineError::Plan(format!(
                "[capture] sentinel_pose {:?} is unreachable: {reason} (nothing moved)",
                c.sentinel_pose
            ))
        })
    }

    /// A sentinel is due before the next pose (at run rig time `now_s`): the session's first,
    /// or N poses / M minutes after the last.
    pub fn due(&self, now_s: f64) -> bool {
        let Some(every) = self.every else { return false };
        match (self.last_s, every) {
            (None, _) => true,
            (Some(_), SentinelEvery::Poses(n)) => self.poses_since >= n as usize,
            (Some(last), SentinelEvery::Minutes(m)) => now_s - last >= m * 60.0,
        }
    }

    /// The closing sentinel is due: this session took one and measured poses since.
    pub fn closing_due(&self) -> bool {
        self.every.is_some() && self.last_s.is_some() && self.poses_since > 0
    }

    /// Counts a measured pose.
    pub fn note_pose(&mut self) {
        self.poses_since += 1;
    }

    /// Moves to the sentinel pose, measures it as a sample is measured (`SENTINEL_REPEATS`
    /// brackets combined, as the white reference's; the run's first, the reference,
    /// `SENTINEL_FIRST_REPEATS`), commits it, logs a
    /// `sentinel` event with its ratio to the run's first and emits `Event::Sentinel`. A stop
    /// during the move is `RigError::Stopped`, as for a pose.
    pub async fn take(&mut self, s: Step<'_>) -> Result<(), EngineError> {
        let rx = s.control.subscribe();
        let settled = s.rig.move_to(&self.pose, Some(&rx)).await?;
        let (camera, mut light) = s.rig.optics();
        let repeats = if self.next_seq == 0 { SENTINEL_FIRST_REPEATS } else { SENTINEL_REPEATS };
        let mut ms = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            let start = *s.next_exposure;
            let m =
                measure::measure_pose_from(camera, &mut light, s.policy, s.darks, start).await?;
            *s.next_exposure = m.next_start_us().unwrap_or(start);
            ms.push(m);
        }
        let m = combine(&ms).ok_or(EngineError::Measure(measure::MeasureError::NoFrames))?;
        let (value, std, flags) = match s.calibration.brdf_at(&m, &settled.actual) {
            Ok((v, e)) => (v, e, m.flags),
            Err(_) => ([0.0; 3], [0.0; 3], m.flags | flags::NO_VALUE),
        };
        let rig_time_s = s.offset_s + s.rig.now_s() - s.start_s;
        let sentinel = Sentinel {
            seq: self.next_seq,
            session: self.session,
            rig_time_s,
            after_poses: s.store.measured_count()?,
            nominal: self.pose,
            measured: settled.actual,
            value,
            std,
            flags,
        };
        // The sentinel and its event commit together (one fsync).
        let ratio = s.store.atomically(|store| {
            store.commit_sentinel(&sentinel)?;
            let ratio = drift::ratios(&store.sentinels()?)
                .into_iter()
                .find(|r| r.seq == sentinel.seq)
                .map_or([f64::NAN; 3], |r| r.ratio);
            let message = format!(
                "sentinel {} at {rig_time_s:.1} s: ratio [{:.5}, {:.5}, {:.5}]{}",
                sentinel.seq,
                ratio[0],
                ratio[1],
                ratio[2],
                if flags != 0 { " (flagged: not used)" } else { "" }
            );
            let data = serde_json::json!({
                "seq": sentinel.seq, "session": sentinel.session, "rig_time_s": rig_time_s,
                "ratio": ratio.map(|r| if r.is_finite() { r } else { 0.0 }),
                "value": value, "std": std, "flags": flags,
            });
            if let Err(e) = store.log_event("sentinel", &message, &data) {
                tracing::warn!("could not log the sentinel event: {e}");
            }
            Ok(ratio)
        })?;
        let _ = s.events.send(Event::Sentinel { seq: sentinel.seq, rig_time_s, ratio, flags });
        self.next_seq += 1;
        self.last_s = Some(rig_time_s);
        self.poses_since = 0;
        Ok(())
    }
}
