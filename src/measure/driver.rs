//! The async measurement of one pose over a `Camera` and a `Light`: walk the bracket with the
//! light on, take any missing dark frames with the light off, re-judge, extend if needed, merge;
//! or stop at the shutter of the frame predicted last and finish during the next move
//! (`measure_pose_overlapped`, frames started back to back where the camera overlaps
//! exposures). Also the white-reference calibration built on it. Pure logic lives in
//! `bracket`/`pipeline`/`hdr`.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use tokio::time::{Duration, Instant};

use super::bracket::BracketSearch;
use super::calibration::Calibration;
use super::dark::DarkCache;
use super::datacheck::{judge_bracket, JudgedOn};
use super::hdr::{judge, merge, merge_judged, Exposed, FrameState, Judgement, MergeSettings};
use super::pipeline::{Next, Walk};
use super::policy::BracketPolicy;
use super::{Light, MeasureError, PoseMeasurement};
use crate::camera::{Camera, CameraInfo, Exposing, Frame};
use crate::pose::Pose;

async fn set_light<L: Light>(light: &mut L, on: bool) -> Result<(), MeasureError> {
    light.set_on(on).await.map_err(|e| MeasureError::Light(Box::new(e)))
}

/// Measures the pose the rig is at, starting the bracket at `policy.initial_exposure_us`.
pub async fn measure_pose<L: Light>(
    camera: &mut Camera,
    light: &mut L,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
) -> Result<PoseMeasurement, MeasureError> {
    measure_pose_from(camera, light, policy, darks, policy.initial_exposure_us).await
}

/// Measures the pose the rig is at, starting the bracket at the ladder rung nearest `start_us`
/// (e.g. the previous pose's `next_start_us()`).
///
/// Steps: light on; capture rung by rung as `BracketSearch` asks, judging each frame against the
/// best dark known so far; light off and take `policy.dark_frames` dark frames for every rung used
/// that has no fresh cached dark; light on; re-judge with the measured darks and the bracket's
/// linearity (`rejudge`) and capture more if the bracket now wants more; merge (`hdr::merge`).
/// Leaves the light on. Terminates: every round but the last captures a frame, at most
/// `max_frames` lit frames, and one dark measurement per rung used.
pub async fn measure_pose_from<L: Light>(
    camera: &mut Camera,
    light: &mut L,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    start_us: u32,
) -> Result<PoseMeasurement, MeasureError> {
    let mut b = Bracket::new(camera, policy, start_us, &[], false)?;
    set_light(light, true).await?;
    loop {
        // A walk without overlap reads every frame; were one left, it is read here.
        if let Some((rung, exposing)) = b.walk(camera, darks).await? {
            let frame = camera.read(exposing).await?;
            b.record(frame, darks, rung)?;
            continue;
        }
        b.take_darks(camera, light, darks).await?;
        b.rejudge(darks);
        if b.walk.settle() {
            break;
        }
    }
    b.merge(darks)
}

/// A pose's measurement so far, as [`measure_pose_overlapped`] leaves it.
pub enum Stage {
    /// Complete: nothing of it is left to do.
    Done(PoseMeasurement),
    /// The last frame's shutter has closed: the rig may move now, while
    /// [`Unfinished::finish`] reads it out.
    Reading(Unfinished),
}

/// A bracket whose last frame is exposed and still reading out (readout under motion).
pub struct Unfinished {
    bracket: Bracket,
    rung: usize,
    exposing: Exposing,
}

/// As [`measure_pose_from`], with the camera's timing put to use. On a camera with overlapped
/// exposure the frames of `guess` (the previous pose's exposures, µs) are started together
/// with the first, before any is read (`pipeline::Walk`; the search still takes only the
/// frames it asks for). And the frame that completes the bracket whatever it shows, within
/// what the frames read predict, is only exposed: this returns as soon as its shutter has
/// closed, so the next move can start while [`Unfinished::finish`] reads it out, takes any dark
/// frames the bracket lacks (with the light off, so while the rig moves anyway) and merges.
pub async fn measure_pose_overlapped<L: Light>(
    camera: &mut Camera,
    light: &mut L,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    start_us: u32,
    guess: &[u32],
) -> Result<Stage, MeasureError> {
    let mut b = Bracket::new(camera, policy, start_us, guess, true)?;
    set_light(light, true).await?;
    loop {
        if let Some((rung, exposing)) = b.walk(camera, darks).await? {
            return Ok(Stage::Reading(Unfinished { bracket: b, rung, exposing }));
        }
        b.take_darks(camera, light, darks).await?;
        b.rejudge(darks);
        if b.walk.settle() {
            break;
        }
    }
    Ok(Stage::Done(b.merge(darks)?))
}

impl Unfinished {
    /// Reads the last frame out, takes the dark frames the bracket lacks (light off, then on
    /// again), re-judges and merges: the measurement, or `None` when the bracket turned out to
    /// want more frames than predicted — then the pose must be measured again where it is
    /// (the frames are dropped: the rig has moved since).
    pub async fn finish<L: Light>(
        self,
        camera: &mut Camera,
        light: &mut L,
        darks: &mut DarkCache,
    ) -> Result<Option<PoseMeasurement>, MeasureError> {
        let Unfinished { bracket: mut b, rung, exposing } = self;
        let frame = camera.read(exposing).await?;
        b.record(frame, darks, rung)?;
        if !b.walk.settle() {
            return Ok(None);
        }
        b.take_darks(camera, light, darks).await?;
        b.rejudge(darks);
        if !b.walk.settle() {
            return Ok(None);
        }
        b.merge(darks).map(Some)
    }
}

/// One pose's bracket in progress: the walk of the search, every frame read (those the search
/// took and spares it did not ask for), the darks measured for it.
struct Bracket {
    began: Instant,
    info: CameraInfo,
    th: MergeSettings,
    ladder: Vec<u32>,
    walk: Walk,
    max_age: Option<Duration>,
    dark_frames_per_rung: usize,
    frames: BTreeMap<usize, Frame>,
    darks_measured: BTreeSet<usize>,
    dark_frames: usize,
    overhead: Overhead,
    /// When the camera was last busy for this bracket: a frame started or read (overhead).
    mark: Instant,
    /// The last re-judgement, which the merge reuses when its frames and darks are the same.
    judged: Option<JudgedOn>,
}

impl Bracket {
    /// `guess` is used on a camera with overlapped exposure; `overlap`: the last frame may be
    /// left reading out.
    fn new(
        camera: &Camera,
        policy: &BracketPolicy,
        start_us: u32,
        guess: &[u32],
        overlap: bool,
    ) -> Result<Self, MeasureError> {
        policy.validate()?;
        let info = camera.info();
        let th = policy.merge_settings(info.max_dn);
        let ladder = policy.ladder();
        let start = BracketPolicy::rung_near(&ladder, start_us);
        let search =
            BracketSearch::new(ladder.clone(), start, policy.min_valid_frames, policy.max_frames);
        let guess = if info.overlapped_exposure {
            crate::measure::pipeline::worth_guessing(guess, info.frame_overhead_s)
        } else {
            Vec::new()
        };
        let walk = Walk::new(ladder.clone(), search, &guess, overlap);
        Ok(Bracket {
            began: Instant::now(),
            info,
            th,
            ladder,
            walk,
            max_age: policy.dark_max_age_s.map(Duration::from_secs_f64),
            dark_frames_per_rung: policy.dark_frames,
            frames: BTreeMap::new(),
            darks_measured: BTreeSet::new(),
            dark_frames: 0,
            overhead: Overhead::default(),
            mark: Instant::now(),
            judged: None,
        })
    }

    /// Starts and reads frames as the walk says until the search wants nothing more (`None`),
    /// or until the last frame in flight may read out while the rig moves: then its shutter
    /// has closed and it is returned unread.
    async fn walk(
        &mut self,
        camera: &mut Camera,
        darks: &DarkCache,
    ) -> Result<Option<(usize, Exposing)>, MeasureError> {
        let mut in_flight: VecDeque<Exposing> = VecDeque::new();
        loop {
            match self.walk.step() {
                Next::Start(rungs) => {
                    if in_flight.is_empty() {
                        self.mark = Instant::now();
                    }
                    for r in rungs {
                        in_flight.push_back(camera.start(self.ladder[r]).await?);
                    }
                }
                Next::Read(r) => {
                    let e = in_flight.pop_front().ok_or(MeasureError::NoFrames)?;
                    let frame = camera.read(e).await?;
                    self.record(frame, darks, r)?;
                }
                Next::Last(r) => {
                    let e = in_flight.pop_front().ok_or(MeasureError::NoFrames)?;
                    e.closed().await;
                    return Ok(Some((r, e)));
                }
                Next::Done => return Ok(None),
            }
        }
    }

    /// Judges `frame` (of `rung`, read now) against the best dark known so far and records it.
    fn record(&mut self, frame: Frame, darks: &DarkCache, rung: usize) -> Result<(), MeasureError> {
        self.overhead.add(self.mark.elapsed(), self.ladder[rung], 1);
        self.mark = Instant::now();
        if let Some(first) = self.frames.values().next() {
            if first.dimensions() != frame.dimensions() {
                return Err(MeasureError::FrameSize {
                    expected: first.dimensions(),
                    found: frame.dimensions(),
                });
            }
        }
        let dark =
            darks.estimate(self.ladder[rung], self.info.dark_hint_dn, self.info.read_noise_dn);
        let j = judge(&frame, &dark, &self.th);
        self.walk.record(rung, j);
        self.frames.insert(rung, frame);
        Ok(())
    }

    /// The frames the search took, by rung.
    fn taken(&self) -> BTreeMap<usize, &Frame> {
        self.walk.taken().filter_map(|r| self.frames.get(&r).map(|f| (r, f))).collect()
    }

    /// Dark frames, with the light off, for every rung used that has no fresh cached dark.
    async fn take_darks<L: Light>(
        &mut self,
        camera: &mut Camera,
        light: &mut L,
        darks: &mut DarkCache,
    ) -> Result<(), MeasureError> {
        let missing: Vec<usize> = self
            .walk
            .taken()
            .filter(|&r| {
                !self.darks_measured.contains(&r) && !darks.is_fresh(self.ladder[r], self.max_age)
            })
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        set_light(light, false).await?;
        for &r in &missing {
            let shots = Instant::now();
            let n = self.dark_frames_per_rung;
            darks.measure(camera, self.ladder[r], n).await?;
            // Started back to back, a set shows one readout, not one per frame: the per-frame
            // overhead (a calibration's, the estimate's readout) is the lit frames' then.
            if !self.info.overlapped_exposure {
                self.overhead.add(shots.elapsed(), self.ladder[r], n.max(1));
            }
            self.dark_frames += n;
            self.darks_measured.insert(r);
        }
        set_light(light, true).await
    }

    fn rejudge(&mut self, darks: &DarkCache) {
        let taken = self.taken();
        let (judged, last) = rejudge(&taken, darks, &self.ladder, &self.th, &self.info);
        for (r, j) in judged {
            self.walk.rejudge(r, j);
        }
        self.judged = Some(last);
    }

    fn merge(self, darks: &DarkCache) -> Result<PoseMeasurement, MeasureError> {
        let ladder = &self.ladder;
        let taken = self.taken();
        let mut exposed = Vec::with_capacity(taken.len());
        for (&r, frame) in &taken {
            // Every rung used has a dark now: measured above, or fresh in the cache.
            let dark = darks.get(ladder[r]).ok_or(MeasureError::NoFrames)?;
            exposed.push(Exposed { exposure_us: ladder[r], frame, dark });
        }
        // The last re-judgement, if it was of these frames with these darks, is not repeated.
        let rungs: Vec<usize> = taken.keys().copied().collect();
        let merged = match self.judged.as_ref().and_then(|j| j.for_frames(&rungs, &exposed)) {
            Some(judged) => merge_judged(&exposed, &self.th, judged)?,
            None => merge(&exposed, &self.th)?,
        };
        let exposures_us: Vec<u32> = exposed.iter().map(|e| e.exposure_us).collect();
        Ok(PoseMeasurement {
            signal_rate: merged.signal_rate,
            std: merged.std,
            flags: merged.flags,
            frames: exposures_us.len(),
            frame_states: exposures_us.iter().copied().zip(merged.states.iter().copied()).collect(),
            exposures_us,
            dark_frames: self.dark_frames,
            valid_frames: merged.valid_frames,
            patch_spread: merged.patch_spread,
            frame_overhead_s: self.overhead.per_frame_s(),
            rig_time: self.began.elapsed(),
            budget_inputs: merged.inputs,
        })
    }
}

/// Judges every frame again with the best darks known (measured ones by now), then the
/// bracket's linearity (`datacheck::check_linearity`): a frame it demotes is judged nonlinear
/// with no headroom in that channel, so the search looks below it instead. By rung; and the
/// bracket's judgement itself, with what it was judged on (for the merge).
fn rejudge(
    frames: &BTreeMap<usize, &Frame>,
    darks: &DarkCache,
    ladder: &[u32],
    th: &MergeSettings,
    info: &CameraInfo,
) -> (Vec<(usize, Judgement)>, JudgedOn) {
    let known: Vec<_> = frames
        .keys()
        .map(|&r| darks.estimate(ladder[r], info.dark_hint_dn, info.read_noise_dn))
        .collect();
    let exposed: Vec<Exposed<'_>> = frames
        .iter()
        .zip(&known)
        .map(|((&r, frame), dark)| Exposed { exposure_us: ladder[r], frame, dark })
        .collect();
    let judgement = judge_bracket(&exposed, th);
    let mut judged = judgement.judgements.clone();
    for (j, s) in judged.iter_mut().zip(&judgement.states) {
        for (c, state) in s.iter().enumerate() {
            if *state == FrameState::Nonlinear {
                j.states[c] = FrameState::Nonlinear;
                j.headroom[c] = j.headroom[c].min(1.0);
            }
        }
    }
    let rungs: Vec<usize> = frames.keys().copied().collect();
    let by_rung = rungs.iter().copied().zip(judged).collect();
    (by_rung, JudgedOn::new(&rungs, &exposed, judgement))
}

/// Rig time the camera took beyond the exposures, over every frame of a measurement.
#[derive(Default)]
struct Overhead {
    beyond_s: f64,
    frames: usize,
}

impl Overhead {
    /// `n` frames of `exposure_us` that took `took` in all.
    fn add(&mut self, took: Duration, exposure_us: u32, n: usize) {
        self.beyond_s += took.as_secs_f64() - n as f64 * f64::from(exposure_us) * 1e-6;
        self.frames += n;
    }

    /// Mean seconds per frame beyond its exposure (0 without frames; never negative).
    fn per_frame_s(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            (self.beyond_s / self.frames as f64).max(0.0)
        }
    }
}

/// Calibrates against the white reference the rig has mounted and placed at `white_pose`
/// (actual encoder angles): measures it like any pose and builds the `Calibration`
/// (`Calibration::from_white`). Returns the measurement too, for the event log.
pub async fn calibrate<L: Light>(
    camera: &mut Camera,
    light: &mut L,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
    white_pose: Pose,
    albedo: [f64; 3],
    albedo_std: [f64; 3],
) -> Result<(Calibration, PoseMeasurement), MeasureError> {
    let m = measure_pose(camera, light, policy, darks).await?;
    let cal = Calibration::from_white(&m, white_pose, albedo, albedo_std)?;
    Ok((cal, m))
}
