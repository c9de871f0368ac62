//! The `sim` camera backend: the simulator's camera (`gonio_sim::SimCamera`) behind the gonio
//! `Camera`. Its frame is already the region of interest (the patch resampled), so no cropping.
//! Owns only the adaptation (errors, sensor description, or a command camera's description of
//! it, right or wrong; when the shutter closes, for readout under motion); rendering is the
//! simulator's.

use super::{check_full_scale, CameraError, CameraInfo, CommandSettings, Frame};

/// The simulator's camera as a gonio camera backend.
pub struct SimCameraBackend {
    camera: gonio_sim::SimCamera,
    /// When set, the camera is described as a command camera with these settings would be
    /// (`described_by`), instead of by the simulator's data sheet.
    described: Option<CommandSettings>,
    /// The latest frame (`Camera::last_frame`).
    pub(super) last: super::LastFrame,
    /// The simulator's clock, when known (`with_clock`): then a frame is only started by
    /// `start` (its shutter and readout on the simulator's timeline); without it, taken whole.
    clock: Option<gonio_sim::Clock>,
}

impl SimCameraBackend {
    pub fn new(camera: gonio_sim::SimCamera) -> Self {
        Self { camera, described: None, last: super::LastFrame::default(), clock: None }
    }

    /// Knows the simulator's clock, so an exposure's shutter closing can be waited for apart
    /// from its readout (`Camera::expose`).
    pub fn with_clock(mut self, clock: gonio_sim::Clock) -> Self {
        self.clock = Some(clock);
        self
    }

    /// The simulated camera as the measurement sees a `command` camera configured with
    /// `settings`: its full scale is `settings.max_dn` (right or wrong), its dark level and read
    /// noise are the settings' hints (usually unknown), and a frame holding a value above
    /// `max_dn` is refused as the command backend refuses it. The simulator's pixels are what
    /// they are — 12-bit, clipping at the full well — whatever the settings say, so this is the
    /// hardware path's camera without a process per frame (and on the paused clock).
    pub fn described_by(mut self, settings: CommandSettings) -> Self {
        self.described = Some(settings);
        self
    }

    /// Exposes for `exposure_us` (taking exposure + readout on the rig clock).
    pub async fn capture(&mut self, exposure_us: u32) -> Result<Frame, CameraError> {
        let frame = self.camera.expose(exposure_us).await?;
        self.checked(frame)
    }

    /// Starts an exposure of `exposure_us` on the simulator's timeline and returns at once: the
    /// simulator renders the frame when the exposure starts (joints and light then), so
    /// nothing that happens after the shutter closed — a move — can change it. Without the
    /// clock, or described as a command camera, the frame is taken whole before this returns.
    pub(super) async fn start(
        &mut self,
        exposure_us: u32,
    ) -> Result<super::ExposingState, CameraError> {
        use super::ExposingState::{Done, Sim};
        if self.clock.is_none() || self.described.is_some() {
            return Ok(Done(self.capture(exposure_us).await?));
        }
        Ok(Sim(self.camera.start(exposure_us)?))
    }

    /// Waits for an exposure's readout.
    pub(super) async fn read(
        &mut self,
        exposure: gonio_sim::Exposure,
    ) -> Result<Frame, CameraError> {
        let frame = exposure.read().await?;
        self.checked(frame)
    }

    fn checked(&self, frame: gonio_sim::Frame) -> Result<Frame, CameraError> {
        let image = frame.image;
        if let Some(s) = &self.described {
            check_full_scale(&image, s.max_dn, "the simulated camera's frame")?;
        }
        Ok(image)
    }

    /// The sensor as the measurement sees it (`info_of`, or the settings of `described_by`).
    pub fn info(&self) -> CameraInfo {
        match &self.described {
            None if self.clock.is_some() => info_of(&self.camera.sensor()),
            None => CameraInfo {
                shutter_known: false,
                overlapped_exposure: false,
                ..info_of(&self.camera.sensor())
            },
            Some(s) => s.info("sim (described as a command camera)".into()),
        }
    }
}

/// A simulated sensor as the measurement sees it, on the rig's clock (its shutter known, its
/// exposures overlapped when the sensor can). Pixels clip at the full well (plus the dark
/// offset) when that is below the ADC's full scale, so that is the `max_dn` saturation
/// thresholds are taken from.
pub fn info_of(s: &gonio_sim::SensorInfo) -> CameraInfo {
    let clip = (s.full_well_dn + s.dark_offset_dn).floor();
    let max_dn = if clip.is_finite() && clip >= 1.0 && clip < f64::from(s.max_dn) {
        clip as u16
    } else {
        s.max_dn
    };
    CameraInfo {
        backend: "sim".into(),
        max_dn,
        dark_hint_dn: Some(s.dark_offset_dn),
        read_noise_dn: Some(s.read_noise_dn),
        frame_overhead_s: s.readout_s,
        shutter_known: true,
        overlapped_exposure: s.overlapped_exposure,
    }
}
