//! The capture loop of one run: open or resume the run store, check the whole plan (and a
//! stored calibration, or that the operator can act) before any motion, calibrate once per run
//! (or take the stored calibration), then per pose move → settle → expose → value → commit
//! (the last frame reading out under the next move: `pose`), honouring pause/abort/e-stop
//! between and during steps; adaptive plans get their later passes here. Owns the order of
//! steps, not the steps themselves (rig, measure, store).

use std::path::PathBuf;
use std::time::Instant;

use tokio::sync::broadcast;

use super::open::open_store;
use super::report::{default_operator, EngineError, Setup, Summary};
use super::sentinel::{self, Sentinels};
use super::stored::{unix_now_s, StoredCalibration};
use super::{calibrate, Command, Event, JobControl, Outcome};

mod pose;
use crate::bus::BusCounters;
use crate::measure::{BracketPolicy, Calibration, DarkCache, PoseMeasurement};
use crate::operator::{Operator, Step};
use crate::plan::{Plan, Planner, StrategySpec};
use crate::rig::{Rig, RigError};
use crate::sample::{flags, Sample};
use crate::store::{RunStatus, RunStore};
use pose::{finish_here, measure_index, Carried, Done};

/// One capture job: a plan into a run file.
#[derive(Clone, Debug)]
pub struct CaptureJob {
    pub plan: Plan,
    pub out: PathBuf,
    /// The material's name as the user gives it (stored with the run).
    pub label: String,
    /// Continue the run file at `out` from its first unmeasured plan index.
    pub resume: bool,
}

struct Session<'a> {
    rig: &'a mut Rig,
    operator: &'a mut dyn Operator,
    stored: Option<&'a StoredCalibration>,
    store: RunStore,
    control: &'a JobControl,
    events: &'a broadcast::Sender<Event>,
    policy: BracketPolicy,
    darks: DarkCache,
    sentinels: Sentinels,
    rig_start: f64,
    /// Rig time the run had already used before this session (resumed runs).
    rig_offset: f64,
    wall_start: Instant,
    bus_start: BusCounters,
    /// Poses the run file already held when this session began.
    done_before: usize,
    /// Rig seconds moving/settling and measuring, Σ exposure, frames (see `Summary`).
    motion_s: f64,
    measure_s: f64,
    exposure_s: f64,
    frames: usize,
    dark_frames: usize,
    polls: u64,
    /// The region of interest's split into cells (`[measure] cells`), when more than one.
    cells: Option<crate::measure::cells::Cells>,
    /// The exposures of the pose committed last: the next bracket's guess (`pose`).
    guess: Vec<u32>,
}

impl Session<'_> {
    fn emit(&self, e: Event) {
        let _ = self.events.send(e); // no subscriber is fine
    }
    fn rig_time(&self) -> f64 {
        self.rig.now_s() - self.rig_start
    }
    fn log(&self, kind: &str, message: &str, data: serde_json::Value) {
        if let Err(e) = self.store.log_event(kind, message, &data) {
            tracing::warn!("could not log event {kind}: {e}");
        }
    }
}

/// Runs `job` on `rig` with `default_operator` and no stored calibration (`capture_with`).
pub async fn capture(
    rig: &mut Rig,
    job: &CaptureJob,
    control: &JobControl,
    events: &broadcast::Sender<Event>,
) -> Result<Summary, EngineError> {
    let mut op = default_operator(rig);
    let setup = Setup { operator: op.as_mut(), calibration: None };
    capture_with(rig, job, setup, control, events).await
}

/// Runs `job` on `rig`: every pose of the plan measured and committed, or a clean stop.
///
/// Before anything moves every plan pose is checked for reachability, and the calibration: a
/// stored one against the rig's config and age limit, else whether the operator can mount the
/// white reference. Each sample is committed to the run file while the rig makes the next
/// move (its last frame reads out meanwhile), before the next pose's first frame.
/// Abort and e-stop stop motion and leave the run resumable (`Summary.outcome` says which);
/// errors stop motion, log the event and set the run `failed`, also resumable.
pub async fn capture_with(
    rig: &mut Rig,
    job: &CaptureJob,
    setup: Setup<'_>,
    control: &JobControl,
    events: &broadcast::Sender<Event>,
) -> Result<Summary, EngineError> {
    if !job.resume {
        // A new run: a plan that cannot run creates no run file.
        if job.plan.poses.is_empty() {
            return Err(EngineError::Plan("the plan has no poses (nothing to measure)".into()));
        }
        check_plan(rig, &job.plan)?;
        Sentinels::check(rig)?;
        check_calibration(rig, &setup)?;
    }
    let (store, plan) = open_store(rig, job)?;
    if job.resume {
        check_plan(rig, &plan)?;
        Sentinels::check(rig)?;
        if store.calibration::<Calibration>()?.is_none() {
            check_calibration(rig, &setup)?;
        }
    }
    let cells = crate::measure::cells::Cells::of(rig.config())?;
    let mut s = Session {
        operator: setup.operator,
        stored: setup.calibration,
        rig_start: rig.now_s(),
        rig_offset: Sentinels::run_clock_s(&store)?,
        sentinels: Sentinels::new(rig.config(), &store)?,
        bus_start: rig.bus().counters(),
        rig,
        store,
        control,
        events,
        // The default policy: the one `Planner::new` forecasts brackets with.
        policy: BracketPolicy::default(),
        darks: DarkCache::default(),
        wall_start: Instant::now(),
        done_before: 0,
        motion_s: 0.0,
        measure_s: 0.0,
        exposure_s: 0.0,
        frames: 0,
        dark_frames: 0,
        polls: 0,
        cells,
        guess: Vec::new(),
    };
    s.done_before = s.store.measured_count()? as usize;
    s.store.set_status(RunStatus::Running)?;
    let result = run_session(&mut s, plan).await;
    let outcome = match &result {
        Ok(o) => *o,
        Err(e) => {
            // Stop moving first, then record.
            if let Err(stop) = s.rig.stop_motion().await {
                tracing::warn!("could not stop motion after an error: {stop}");
            }
            if matches!(
                e,
                EngineError::Rig(
                    RigError::Axis { .. } | RigError::Bus(_) | RigError::NotSettled { .. }
                )
            ) {
                let _ = s.rig.torque_off().await;
            }
            s.log("error", &e.to_string(), serde_json::Value::Null);
            Outcome::Failed
        }
    };
    let status = RunStatus::from(outcome);
    // Whatever the outcome (motion is stopped by now), the light goes off.
    let (_, mut light) = s.rig.optics();
    if let Err(e) = crate::measure::Light::set_on(&mut light, false).await {
        tracing::warn!("could not switch the light off: {e}");
    }
    s.store.set_status(status)?;
    let done = s.store.measured_count()? as usize;
    let total = s.store.plan_len()? as usize;
    let bus = delta(s.rig.bus().counters(), s.bus_start);
    let rig_time_s = s.rig_time();
    let wall_time_s = s.wall_start.elapsed().as_secs_f64();
    s.log(
        "finished",
        outcome.as_str(),
        serde_json::json!({
            "done": done,
            "total": total,
            "bus_retries": bus.retries,
            "bus_timeouts": bus.timeouts,
            "bus": bus,
            "rig_time_s": rig_time_s,
        }),
    );
    s.emit(Event::Finished {
        outcome,
        done,
        total,
        rig_time_s,
        wall_time_s,
        message: result.as_ref().err().map(|e| e.to_string()),
    });
    result?;
    // None only when stopped before the run had one (a stop during the calibration or while
    // the operator was asked): an interrupted run, not a failure.
    let calibration = s.store.calibration::<Calibration>()?;
    if calibration.is_none() && outcome == Outcome::Completed {
        return Err(EngineError::Io("run has no calibration".into()));
    }
    Ok(Summary {
        outcome,
        done,
        total,
        measured_now: done - s.done_before,
        rig_time_s,
        wall_time_s,
        retries: bus.retries,
        timeouts: bus.timeouts,
        bus,
        motion_s: s.motion_s,
        measure_s: s.measure_s,
        exposure_s: s.exposure_s,
        frames: s.frames,
        dark_frames: s.dark_frames,
        polls: s.polls,
        calibration,
        calibration_source: s.store.calibration_source()?.unwrap_or_default(),
        drift: crate::store::drift::DriftStatus::of(&s.store.sentinels()?),
    })
}

/// A stored calibration fits this rig and is fresh enough; or, without one, the operator can
/// mount the white reference. Checked before anything moves.
fn check_calibration(rig: &Rig, setup: &Setup<'_>) -> Result<(), EngineError> {
    match setup.calibration {
        Some(stored) => Ok(stored.check(rig.config(), unix_now_s())?),
        None => Ok(setup.operator.ready(Step::MountWhiteReference)?),
    }
}

/// Every pose of the plan reachable on this rig, with motor targets inside every axis's range,
/// before anything moves.
fn check_plan(rig: &Rig, plan: &Plan) -> Result<(), EngineError> {
    let kin = rig.kinematics();
    let home = kin.home_ticks();
    for (index, pose) in plan.poses.iter().enumerate() {
        if let Err(reason) = kin.to_ticks(pose, &home) {
            return Err(EngineError::Unreachable { index, reason: reason.to_string() });
        }
    }
    Ok(())
}

/// Field-wise `now − then` of two snapshots of the (monotonic) bus counters.
pub(super) fn delta(now: BusCounters, then: BusCounters) -> BusCounters {
    BusCounters {
        transactions: now.transactions.saturating_sub(then.transactions),
        retries: now.retries.saturating_sub(then.retries),
        timeouts: now.timeouts.saturating_sub(then.timeouts),
        crc_errors: now.crc_errors.saturating_sub(then.crc_errors),
        decode_errors: now.decode_errors.saturating_sub(then.decode_errors),
        echoes: now.echoes.saturating_sub(then.echoes),
        stale: now.stale.saturating_sub(then.stale),
        device_errors: now.device_errors.saturating_sub(then.device_errors),
        alerts: now.alerts.saturating_sub(then.alerts),
        fast_fallbacks: now.fast_fallbacks.saturating_sub(then.fast_fallbacks),
    }
}

/// Calibrates (unless the run already has one), then measures every unmeasured plan index in
/// order, then any adaptive passes.
async fn run_session(s: &mut Session<'_>, plan: Plan) -> Result<Outcome, EngineError> {
    s.rig.prepare(true).await?;
    let done = s.store.measured_count()? as usize;
    let run = s.store.path().display().to_string();
    s.emit(Event::Started { run, done, total: plan.poses.len() });
    let calibration = match s.store.calibration::<Calibration>()? {
        Some(c) => {
            if let Some(stored) = s.stored {
                let message = format!(
                    "the run keeps the calibration it already has; {} is not used",
                    stored.name
                );
                s.log("warning", &message, serde_json::Value::Null);
                s.emit(Event::Warning { message });
            }
            c
        }
        None => match calibrate_run(s).await {
            Err(EngineError::Rig(RigError::Stopped)) => return Ok(stopped(s.control.current())),
            r => r?,
        },
    };
    let mut next_exposure = s.policy.initial_exposure_us;
    let mut pass_budget_left = match &plan.strategy {
        StrategySpec::Adaptive(a) => (a.budget as usize).saturating_sub(plan.poses.len()),
        _ => 0,
    };
    let mut passes_left = match &plan.strategy {
        StrategySpec::Adaptive(a) => a.passes.saturating_sub(1),
        _ => 0,
    };
    // The pose whose last frame is reading out while the rig moves to the next one.
    let mut carry: Option<Carried> = None;
    loop {
        let poses = s.store.plan_poses()?;
        let total = poses.len();
        let measured: std::collections::HashSet<u32> =
            s.store.measured_indices()?.into_iter().collect();
        for (index, pose) in poses.iter().enumerate() {
            if measured.contains(&(index as u32)) {
                continue;
            }
            let sentinel_due = s.sentinels.due(s.rig_offset + s.rig_time());
            if s.control.current() != Command::Run || sentinel_due {
                // Commit the pose reading out before pausing, stopping or the sentinel.
                if let Some(c) = carry.take() {
                    finish_here(s, &calibration, c, &mut next_exposure, total).await?;
                }
            }
            if let Some(outcome) = wait_if_paused(s).await? {
                return Ok(outcome);
            }
            if sentinel_due {
                if let Some(outcome) = take_sentinel(s, &calibration, &mut next_exposure).await? {
                    return Ok(outcome);
                }
            }
            if let Some(outcome) =
                measure_index(s, &calibration, &mut carry, &mut next_exposure, index, pose, total)
                    .await?
            {
                return Ok(outcome);
            }
        }
        // The pass's last pose reads out with nothing to overlap (the next pass is planned
        // from the committed samples).
        if let Some(c) = carry.take() {
            finish_here(s, &calibration, c, &mut next_exposure, total).await?;
        }
        if passes_left == 0 || pass_budget_left == 0 {
            break;
        }
        let planner = Planner::new(s.rig.config());
        let samples = s.store.pose_samples()?;
        let fresh = planner.next_pass(&plan.strategy, &samples, pass_budget_left);
        if fresh.is_empty() {
            break;
        }
        let range = s.store.append_plan_poses(&fresh)?;
        s.log(
            "adaptive_pass",
            &format!("{} poses added", fresh.len()),
            serde_json::json!({ "first": range.start, "end": range.end }),
        );
        pass_budget_left = pass_budget_left.saturating_sub(fresh.len());
        passes_left -= 1;
    }
    if s.sentinels.closing_due() {
        if let Some(outcome) = take_sentinel(s, &calibration, &mut next_exposure).await? {
            return Ok(outcome);
        }
    }
    Ok(Outcome::Completed)
}

/// The sample of a measured pose, committed to the run file, with its events.
fn commit(
    s: &mut Session<'_>,
    calibration: &Calibration,
    next_exposure: &mut u32,
    c: &Done,
    m: PoseMeasurement,
    total: usize,
) -> Result<(), EngineError> {
    let (index, pose, settled) = (c.index, &c.pose, &c.settled);
    s.exposure_s += m.exposures_us.iter().map(|&t| f64::from(t) * 1e-6).sum::<f64>();
    s.frames += m.frames;
    s.dark_frames += m.dark_frames;
    *next_exposure = m.next_start_us().unwrap_or(*next_exposure);
    s.guess.clone_from(&m.exposures_us);
    let mut f = [0.0; 3];
    let mut budget = crate::measure::Budget::default();
    let mut sample_flags = m.flags;
    match calibration.brdf_at(&m, &settled.actual) {
        Ok((v, _)) => {
            f = v;
            let angles = crate::measure::AngleModel::from_config(s.rig.config());
            budget = crate::measure::budget::of(&m, calibration, &settled.actual, f, &angles);
            sample_flags |= crate::measure::budget::flags(&m)
                | crate::measure::budget::angle_flags(&angles, &settled.actual, f, &budget);
        }
        Err(e) => {
            sample_flags |= flags::NO_VALUE;
            s.log("warning", &format!("plan index {index}: {e}"), serde_json::Value::Null);
        }
    }
    let sample = Sample {
        plan_index: index as u32,
        nominal: *pose,
        measured: settled.actual,
        brdf: f,
        std: budget.independent(),
        flags: sample_flags,
        rig_time_s: s.rig_offset + s.rig_time(),
        budget,
    };
    let cell_samples = match &s.cells {
        Some(cells) => {
            let angles = crate::measure::AngleModel::from_config(s.rig.config());
            let t = sample.rig_time_s;
            cells.samples(&m, calibration, index as u32, pose, &settled.actual, t, &angles)?
        }
        None => Vec::new(),
    };
    s.store.commit_pose(&sample, &cell_samples)?;
    let pose_bus = delta(s.rig.bus().counters(), c.bus_before);
    note_bus_trouble(s, index, pose_bus);
    if sample_flags != 0 {
        let message =
            format!("plan index {index}: {}", crate::measure::describe_flags(sample_flags));
        s.emit(Event::Warning { message });
    }
    let done = s.store.measured_count()? as usize;
    let rig_time_s = s.rig_time();
    let eta_rig_s = if done > 0 { rig_time_s / done as f64 * (total - done) as f64 } else { 0.0 };
    s.emit(Event::Sample(sample));
    s.emit(Event::Progress {
        done,
        total,
        rig_time_s,
        wall_time_s: s.wall_start.elapsed().as_secs_f64(),
        eta_rig_s,
    });
    Ok(())
}

/// Takes a sentinel (`engine::sentinel`); `Some(outcome)` when stopped meanwhile.
async fn take_sentinel(
    s: &mut Session<'_>,
    calibration: &Calibration,
    next_exposure: &mut u32,
) -> Result<Option<Outcome>, EngineError> {
    let step = sentinel::Step {
        rig: &mut *s.rig,
        policy: &s.policy,
        darks: &mut s.darks,
        calibration,
        control: s.control,
        store: &s.store,
        events: s.events,
        next_exposure,
        start_s: s.rig_start,
        offset_s: s.rig_offset,
    };
    match s.sentinels.take(step).await {
        Err(EngineError::Rig(RigError::Stopped)) => Ok(Some(stopped(s.control.current()))),
        r => r.map(|()| None),
    }
}

/// The run's calibration, new: the stored one given, else the white reference measured now
/// through the operator. Stored in the run with its source (event log, `Calibrated` event).
async fn calibrate_run(s: &mut Session<'_>) -> Result<Calibration, EngineError> {
    let (cal, source, message) = match s.stored {
        Some(stored) => (
            stored.file.calibration.clone(),
            stored.reference(),
            format!("stored calibration {} used", stored.name),
        ),
        None => {
            let cal = calibrate::white_reference(
                s.rig,
                &s.policy,
                &mut s.darks,
                s.control,
                s.events,
                s.operator,
            )
            .await?;
            (cal, serde_json::json!({"kind": "measured"}), "white reference measured".into())
        }
    };
    s.store.set_calibration(&cal)?;
    let v = serde_json::to_value(&cal).map_err(|e| EngineError::Io(e.to_string()))?;
    s.log("calibrated", &message, serde_json::json!({"source": source, "calibration": v}));
    s.emit(Event::Calibrated { rig_constant: cal.rig_constant, source });
    Ok(cal)
}

/// Logs (and reports) the retries and timeouts one pose needed, when it needed any.
fn note_bus_trouble(s: &mut Session<'_>, index: usize, d: BusCounters) {
    if d.retries == 0 && d.timeouts == 0 {
        return;
    }
    let message = format!(
        "plan index {index}: {} bus retries ({} timeouts, {} CRC errors, {} other framing errors)",
        d.retries, d.timeouts, d.crc_errors, d.decode_errors
    );
    s.log("bus_retry", &message, serde_json::json!({ "plan_index": index, "bus": d }));
    s.emit(Event::Warning { message });
}

fn stopped(c: Command) -> Outcome {
    match c {
        Command::EStop => Outcome::Stopped,
        _ => Outcome::Aborted,
    }
}

/// Waits while paused. Returns the outcome when aborted or e-stopped meanwhile.
async fn wait_if_paused(s: &mut Session<'_>) -> Result<Option<Outcome>, EngineError> {
    let mut rx = s.control.subscribe();
    let c = *rx.borrow();
    match c {
        Command::Run => Ok(None),
        Command::Abort | Command::EStop => {
            s.rig.stop_motion().await?;
            Ok(Some(stopped(c)))
        }
        Command::Pause => {
            s.store.set_status(RunStatus::Paused)?;
            s.emit(Event::Paused);
            let r = rx.wait_for(|c| *c != Command::Pause).await.map(|c| *c);
            s.store.set_status(RunStatus::Running)?;
            match r {
                Ok(Command::Run) => {
                    s.emit(Event::Resumed);
                    Ok(None)
                }
                Ok(c) => {
                    s.rig.stop_motion().await?;
                    Ok(Some(stopped(c)))
                }
                Err(_) => Ok(Some(Outcome::Aborted)),
            }
        }
    }
}
