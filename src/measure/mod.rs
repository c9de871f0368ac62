//! Radiometric measurement (DESIGN.md §5): dark frames, exposure bracketing, HDR merge,
//! region-of-interest mean and standard error, white-reference calibration, per-cell samples
//! (`cells`), the order of a bracket's frames on the camera (`pipeline`). Pure functions on
//! frames plus one async driver over a `Camera` and a `Light`; moving the rig and storing
//! samples belong to `rig`/`engine`/`store`.

pub mod bracket;
pub mod budget;
pub mod calibration;
pub mod cells;
pub mod dark;
pub mod datacheck;
mod driver;
pub mod hdr;
pub mod noise;
pub mod patch;
pub mod pipeline;
pub mod policy;
pub mod white;

use std::future::Future;
use std::time::Duration;

use thiserror::Error;

pub use bracket::BracketSearch;
pub use budget::{AngleModel, Budget, BudgetInputs};
pub use calibration::{describe_flags, Calibration, CalibrationError};
pub use dark::{DarkCache, DarkFrame};
pub use driver::{
    calibrate, measure_pose, measure_pose_from, measure_pose_overlapped, Stage, Unfinished,
};
pub use hdr::{FrameState, HdrMerge, Judgement, MergeSettings};
pub use patch::PatchEstimate;
pub use policy::{BracketPolicy, PolicyError};

use crate::camera::CameraError;

/// The revision of gonio's measurement code: how a pose's frames become a sample's value, σ and
/// flags. Bump it with any change to that (the merge, the patch estimate, the cells, the
/// budget, a flag's rule), so that a sample kept from an earlier capture is known to be of
/// other code: the trade-off study records it in each run it captures and captures a kept run
/// of another revision afresh (`tradeoff::cells::kept`). History: 1 — the one-cell value's
/// narrower-surface fallback across a lobe's edge and `NO_VALUE` (`measure::patch::edge`);
/// runs before it record none.
pub const REVISION: u32 = 1;

/// The rig's light as the measurement needs it: on for lit frames, off for dark frames.
/// The rig implements it over its light controller on the bus (ID 10 by default); the
/// implementation waits for the light to settle before returning.
pub trait Light {
    type Error: std::error::Error + Send + Sync + 'static;
    /// Switches the light on (`true`) or off.
    fn set_on(&mut self, on: bool) -> impl Future<Output = Result<(), Self::Error>> + Send;
}

/// One pose measured: the region of interest's mean signal rate per channel and its error.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseMeasurement {
    /// Signal rate above dark, DN/s, per channel: at the patch centre (default) or the patch
    /// mean, per `BracketPolicy::patch_estimate`.
    pub signal_rate: [f64; 3],
    /// Standard error of `signal_rate` from sensor noise (see `hdr::merge`), DN/s.
    pub std: [f64; 3],
    /// Bits of `crate::sample::flags` (FEW_FRAMES, SATURATED, UNDER_NOISE, CLIPPED, NONLINEAR).
    pub flags: u32,
    /// Exposures of the lit frames, ascending, µs.
    pub exposures_us: Vec<u32>,
    /// Lit frames taken.
    pub frames: usize,
    /// Dark frames taken for this pose (0 when the cache had them all).
    pub dark_frames: usize,
    /// Valid (merged) frames per channel.
    pub valid_frames: [usize; 3],
    /// Spread of the merged per-pixel rates over the patch, DN/s (geometry + noise; not an error).
    pub patch_spread: [f64; 3],
    /// Per lit frame: exposure (µs) and per-channel state, ascending by exposure.
    pub frame_states: Vec<(u32, [FrameState; 3])>,
    /// Rig time per frame (lit or dark) beyond its exposure, measured: readout, transfer, a
    /// command camera's program start-up. Seconds, mean over this measurement's frames.
    pub frame_overhead_s: f64,
    /// Rig time the measurement took (exposures, dark frames, light switching).
    pub rig_time: Duration,
    /// What the uncertainty budget needs beyond `std` (DN/s): the dark's share of it and the
    /// patch surface fits (`budget::Budget::of`).
    pub budget_inputs: BudgetInputs,
}

impl PoseMeasurement {
    /// A good first exposure for a similar next pose: the longest exposure valid in every
    /// channel, else the longest valid in any, else the last one tried.
    pub fn next_start_us(&self) -> Option<u32> {
        next_start_us(&self.frame_states)
    }
}

/// The rule of [`PoseMeasurement::next_start_us`] on a bracket's per-frame states (exposure in
/// µs and per-channel state, ascending by exposure): the longest exposure valid in every
/// channel, else the longest valid in any, else the longest tried.
pub fn next_start_us(frame_states: &[(u32, [FrameState; 3])]) -> Option<u32> {
    let all = |s: &[FrameState; 3]| s.iter().all(|&x| x == FrameState::Valid);
    let any = |s: &[FrameState; 3]| s.contains(&FrameState::Valid);
    let longest = |pred: &dyn Fn(&[FrameState; 3]) -> bool| {
        frame_states.iter().filter(|(_, s)| pred(s)).map(|(t, _)| *t).max()
    };
    longest(&all).or_else(|| longest(&any)).or_else(|| frame_states.iter().map(|(t, _)| *t).max())
}

/// Everything that can go wrong measuring.
#[derive(Debug, Error)]
pub enum MeasureError {
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error("switching the light failed: {0}")]
    Light(Box<dyn std::error::Error + Send + Sync>),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    #[error("no frames to merge")]
    NoFrames,
    #[error("frame size changed within a bracket: expected {expected:?}, got {found:?}")]
    FrameSize { expected: (u32, u32), found: (u32, u32) },
    #[error("[measure] cells = {cells}: {reason}")]
    Cells { cells: u32, reason: String },
    #[error("region of interest {width}x{height} is too small to estimate noise (needs 4 pixels along a side, or 3x3)")]
    RoiTooSmall { width: u32, height: u32 },
}
