//! Cameras: one `Camera` over two backends — the simulator's sensor (`sim`) and an external
//! program run per frame (`command`). Owns capturing a linear 16-bit RGB frame of the region of
//! interest and describing the sensor (`CameraInfo`); radiometry (dark frames, brackets, HDR,
//! calibration) belongs to `measure`.

mod argv;
pub mod command;
pub mod session;
pub mod sim;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use command::{CommandCamera, CommandCameraConfig, CommandSettings};
pub use sim::SimCameraBackend;

/// One linear frame of the region of interest: RGB, 16 bits per channel, values in DN
/// (0 ..= [`CameraInfo::max_dn`]). Never gamma-encoded.
pub type Frame = image::ImageBuffer<image::Rgb<u16>, Vec<u16>>;

/// A rectangle of a camera image in pixels: `x`, `y` of the top-left corner, width and height.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Roi {
    pub x: u32,
    pub y: u32,
    pub w: u32,
    pub h: u32,
}

impl std::fmt::Display for Roi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{} at ({}, {})", self.w, self.h, self.x, self.y)
    }
}

/// What the measurement needs to know about a sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    /// Backend name for logs and the run file: `"sim"` or the command's program.
    pub backend: String,
    /// Largest value the sensor produces (ADC full scale), DN. Saturation thresholds are a
    /// fraction of it.
    pub max_dn: u16,
    /// The dark level (offset) in DN if known in advance; used to judge frames before a dark
    /// frame of that exposure exists. Measured dark frames always replace it.
    pub dark_hint_dn: Option<f64>,
    /// Read noise per pixel in DN if known (informational; the measurement estimates the noise
    /// from the frames themselves).
    pub read_noise_dn: Option<f64>,
    /// Rig time a frame takes beyond its exposure (readout), seconds, if known — for time
    /// estimates; 0 when unknown.
    pub frame_overhead_s: f64,
    /// The camera says when a frame's shutter has closed, before its readout is over
    /// ([`Camera::expose`]): the rig may move while the frame reads out.
    pub shutter_known: bool,
    /// Overlapped exposure: a frame started ([`Camera::start`]) while the previous one reads out
    /// exposes meanwhile, closing no earlier than that readout ends — frames started back to
    /// back cost their exposures, each at least one readout, and one readout.
    pub overlapped_exposure: bool,
}

/// Everything that can go wrong taking a frame.
#[derive(Debug, Error)]
pub enum CameraError {
    #[error("camera command is invalid: {0}")]
    BadCommand(String),
    #[error("camera config field `{field}` is invalid: {reason}")]
    BadConfig { field: &'static str, reason: String },
    #[error("could not create the camera's temporary directory {path}: {source}")]
    TempDir { path: PathBuf, source: std::io::Error },
    #[error("could not start camera command `{program}`: {source}")]
    Spawn { program: String, source: std::io::Error },
    #[error("camera command `{program}` did not finish within {after:?} (killed)")]
    Timeout { program: String, after: Duration },
    #[error("camera command `{program}` failed with {status}; stderr: {stderr_tail}")]
    Failed { program: String, status: String, stderr_tail: String },
    #[error(
        "camera command `{program}` exited 0 but wrote no image at {path}; stderr: {stderr_tail}"
    )]
    MissingOutput { program: String, path: PathBuf, stderr_tail: String },
    #[error("could not decode the camera image {path}: {source}")]
    Decode { path: PathBuf, source: image::ImageError },
    #[error("camera image {path} is {found}; gonio needs linear 16-bit data ({hint})")]
    UnsupportedPixels { path: PathBuf, found: String, hint: &'static str },
    #[error("region of interest {roi} lies outside the {width}x{height} camera image")]
    RoiOutOfBounds { roi: Roi, width: u32, height: u32 },
    #[error("simulated camera: {0}")]
    Sim(#[from] gonio_sim::SimError),
}

/// Refuses a frame holding a value above the declared full scale `max_dn` (`source` names the
/// frame in the error): the camera delivers more than the config says it can, so the setting is
/// wrong and every saturation judgement made with it would be too.
pub fn check_full_scale(frame: &Frame, max_dn: u16, source: &str) -> Result<(), CameraError> {
    match frame.as_raw().iter().copied().find(|&v| v > max_dn) {
        None => Ok(()),
        Some(v) => Err(CameraError::BadConfig {
            field: "max_dn",
            reason: format!(
                "{source} holds the value {v}, above max_dn = {max_dn}; set [camera] max_dn to \
                 the image's full scale (4095 for 12-bit data stored right-aligned, 65535 for \
                 16-bit data)"
            ),
        }),
    }
}

/// A frame a camera took: its number (1, 2, … since the camera opened) and the camera's
/// full scale.
#[derive(Clone, Debug)]
pub struct TakenFrame {
    pub number: u64,
    pub frame: Arc<Frame>,
    pub max_dn: u16,
}

/// The latest frame a camera took, shared with whoever shows it (the daemon's dashboard).
/// Cheap to clone; setting it is one small copy.
#[derive(Clone, Default)]
pub struct LastFrame(Arc<Mutex<Option<TakenFrame>>>);

impl LastFrame {
    /// The latest frame, if any was taken.
    pub fn get(&self) -> Option<TakenFrame> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    fn set(&self, frame: &Frame, max_dn: u16) {
        let mut last = self.0.lock().unwrap_or_else(|p| p.into_inner());
        let number = last.as_ref().map_or(1, |l| l.number + 1);
        *last = Some(TakenFrame { number, frame: Arc::new(frame.clone()), max_dn });
    }
}

/// A frame started ([`Camera::start`]): exposing, or its shutter closed and reading out
/// ([`Camera::read`]). Dropping it abandons the frame (the camera still finishes it).
pub struct Exposing {
    pub exposure_us: u32,
    state: ExposingState,
}

enum ExposingState {
    /// Read out already (a command camera's program has exited).
    Done(Frame),
    /// The simulator's exposure.
    Sim(gonio_sim::Exposure),
}

impl Exposing {
    /// Waits until the frame's shutter has closed (at once for a frame already read out).
    pub async fn closed(&self) {
        if let ExposingState::Sim(e) = &self.state {
            e.closed().await;
        }
    }
}

/// A camera the measurement drives. An enum rather than a trait object because `capture` is
/// async (async trait methods are not dyn-compatible).
pub enum Camera {
    /// The simulator's camera (its frame is already the region of interest).
    Sim(SimCameraBackend),
    /// An external program run per frame.
    Command(CommandCamera),
}

impl Camera {
    /// Wraps the simulator's camera.
    pub fn sim(camera: gonio_sim::SimCamera) -> Self {
        Camera::Sim(SimCameraBackend::new(camera))
    }

    /// A command camera from its config (the command line is parsed and checked here).
    pub fn command(config: CommandCameraConfig) -> Result<Self, CameraError> {
        Ok(Camera::Command(CommandCamera::new(config)?))
    }

    /// Wraps the simulator's camera, with the simulator's clock: [`Camera::expose`] then
    /// returns when the shutter closes, the readout still running.
    pub fn sim_clocked(camera: gonio_sim::SimCamera, clock: gonio_sim::Clock) -> Self {
        Camera::Sim(SimCameraBackend::new(camera).with_clock(clock))
    }

    /// Takes one frame of the region of interest with the given exposure time (µs).
    pub async fn capture(&mut self, exposure_us: u32) -> Result<Frame, CameraError> {
        let frame = match self {
            Camera::Sim(c) => c.capture(exposure_us).await,
            Camera::Command(c) => c.capture(exposure_us).await,
        }?;
        Ok(self.tapped(frame))
    }

    /// Starts one frame and returns once its shutter has closed: from then on the rig may
    /// move without touching the frame, while it reads out ([`Camera::read`] waits for that).
    ///
    /// The simulator's camera (opened by the rig, which gives it the clock) knows when its
    /// shutter closes. A `command` camera's program exposes, reads out and writes its file
    /// before it exits, and gonio cannot see its shutter; so its frame counts as exposed only
    /// when the program has exited — the readout is then over too, and nothing overlaps (a
    /// move never starts while a program may still be exposing).
    pub async fn expose(&mut self, exposure_us: u32) -> Result<Exposing, CameraError> {
        let exposing = self.start(exposure_us).await?;
        exposing.closed().await;
        Ok(exposing)
    }

    /// Starts one frame and returns as soon as the camera has it queued: a camera with
    /// overlapped exposure ([`CameraInfo::overlapped_exposure`]) exposes it while the frame
    /// before reads out, so frames started back to back, then read ([`Camera::read`]), cost
    /// their exposures and one readout. Any other camera takes the whole frame here.
    pub async fn start(&mut self, exposure_us: u32) -> Result<Exposing, CameraError> {
        let state = match self {
            Camera::Sim(c) => c.start(exposure_us).await?,
            Camera::Command(c) => ExposingState::Done(c.capture(exposure_us).await?),
        };
        Ok(Exposing { exposure_us, state })
    }

    /// `n` frames of one exposure (dark frames): started back to back, then read, on a camera
    /// with overlapped exposure; one after the other on any other.
    pub async fn capture_n(
        &mut self,
        exposure_us: u32,
        n: usize,
    ) -> Result<Vec<Frame>, CameraError> {
        let mut frames = Vec::with_capacity(n);
        if !self.info().overlapped_exposure {
            for _ in 0..n {
                frames.push(self.capture(exposure_us).await?);
            }
            return Ok(frames);
        }
        let mut started = Vec::with_capacity(n);
        for _ in 0..n {
            started.push(self.start(exposure_us).await?);
        }
        for e in started {
            frames.push(self.read(e).await?);
        }
        Ok(frames)
    }

    /// Waits for the readout of a frame [`Camera::expose`] started.
    pub async fn read(&mut self, exposing: Exposing) -> Result<Frame, CameraError> {
        let frame = match (exposing.state, &mut *self) {
            (ExposingState::Done(frame), _) => frame,
            (ExposingState::Sim(pending), Camera::Sim(c)) => c.read(pending).await?,
            (ExposingState::Sim(pending), Camera::Command(_)) => {
                drop(pending);
                return Err(CameraError::BadConfig {
                    field: "backend",
                    reason: "a simulated exposure was read from a command camera".into(),
                });
            }
        };
        Ok(self.tapped(frame))
    }

    fn tapped(&self, frame: Frame) -> Frame {
        let max_dn = self.info().max_dn;
        self.tap().set(&frame, max_dn);
        frame
    }

    fn tap(&self) -> &LastFrame {
        match self {
            Camera::Sim(c) => &c.last,
            Camera::Command(c) => &c.last,
        }
    }

    /// The handle that always holds this camera's latest frame.
    pub fn last_frame(&self) -> LastFrame {
        self.tap().clone()
    }

    /// What the measurement needs to know about the sensor.
    pub fn info(&self) -> CameraInfo {
        match self {
            Camera::Sim(c) => c.info(),
            Camera::Command(c) => c.info(),
        }
    }
}
