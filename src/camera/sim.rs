//! The `sim` camera backend: the simulator's camera (`gonio_sim::SimCamera`) behind the gonio
//! `Camera`. Its frame is already the region of interest (the patch resampled), so no cropping.
//! Owns only the adaptation (errors, sensor description); rendering is the simulator's.

use super::{CameraError, CameraInfo, Frame};

/// The simulator's camera as a gonio camera backend.
pub struct SimCameraBackend {
    camera: gonio_sim::SimCamera,
}

impl SimCameraBackend {
    pub fn new(camera: gonio_sim::SimCamera) -> Self {
        Self { camera }
    }

    /// Exposes for `exposure_us` (taking exposure + readout on the rig clock).
    pub async fn capture(&mut self, exposure_us: u32) -> Result<Frame, CameraError> {
        Ok(self.camera.expose(exposure_us).await?.image)
    }

    /// The sensor as the measurement sees it (`info_of`).
    pub fn info(&self) -> CameraInfo {
        info_of(&self.camera.sensor())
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
