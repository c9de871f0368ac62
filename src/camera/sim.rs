//! The `sim` camera backend: the simulator's camera (`gonio_sim::SimCamera`) behind the gonio
//! `Camera`. Its frame is already the region of interest (the patch resampled), so no cropping.
//! Owns only the adaptation (errors, sensor description, or a command camera's description of
//! it, right or wrong); rendering is the simulator's.

use super::{check_full_scale, CameraError, CameraInfo, CommandSettings, Frame};

/// The simulator's camera as a gonio camera backend.
pub struct SimCameraBackend {
    camera: gonio_sim::SimCamera,
    /// When set, the camera is described as a command camera with these settings would be
    /// (`described_by`), instead of by the simulator's data sheet.
    described: Option<CommandSettings>,
    /// The latest frame (`Camera::last_frame`).
    pub(super) last: super::LastFrame,
}

impl SimCameraBackend {
    pub fn new(camera: gonio_sim::SimCamera) -> Self {
        Self { camera, described: None, last: super::LastFrame::default() }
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
        let image = self.camera.expose(exposure_us).await?.image;
        if let Some(s) = &self.described {
            check_full_scale(&image, s.max_dn, "the simulated camera's frame")?;
        }
        Ok(image)
    }

    /// The sensor as the measurement sees it (`info_of`, or the settings of `described_by`).
    pub fn info(&self) -> CameraInfo {
        match &self.described {
            None => info_of(&self.camera.sensor()),
            Some(s) => s.info("sim (described as a command camera)".into()),
        }
    }
}

/// A simulated sensor as the measurement sees it. Pixels clip at the full well (plus the dark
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
    }
}
