//! The simulated camera: one exposure = joint state and light at its start → rendered ROI
//! radiance → sensor response, taking exposure + readout on the rig clock; one exposure at a
//! time. What a pixel sees is `render`'s, how it becomes DN is `sensor`'s.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::SimError;
use crate::geometry::Scene;
use crate::rig::Shared;
use crate::sensor::{self, Image, SensorInfo};

/// One frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// The ROI, 12-bit values in 16-bit RGB, linear.
    pub image: Image,
    pub exposure_us: u32,
    /// Rig time the exposure started, s.
    pub rig_time_s: f64,
}

/// The camera of a simulated rig. Clone + Send + Sync; clones share the camera.
#[derive(Clone)]
pub struct SimCamera {
    shared: Arc<Shared>,
    busy: Arc<tokio::sync::Mutex<()>>,
}

impl SimCamera {
    pub(crate) fn new(shared: Arc<Shared>) -> Self {
        SimCamera { shared, busy: Arc::new(tokio::sync::Mutex::new(())) }
    }

    /// The sensor's geometry and response.
    pub fn sensor(&self) -> SensorInfo {
        SensorInfo::new(&self.shared.spec.sensor, self.shared.spec.noise)
    }

    /// Exposes for `exposure_us` µs and reads out; the frame shows the material at the joints'
    /// actual angles at the start of the exposure, lit by the light's mean output over it.
    pub async fn expose(&self, exposure_us: u32) -> Result<Frame, SimError> {
        if *self.shared.shutdown.borrow() {
            return Err(SimError::Shutdown);
        }
        let _busy = self.busy.lock().await;
        let spec = &self.shared.spec;
        let t_s = exposure_us as f64 * 1e-6;
        let t0 = self.shared.clock.now();
        let (scene, brdf, intensity, seed) = {
            let mut st = self.shared.lock();
            let joints = st.joints(t0);
            let scene = Scene::new(&joints, &spec.geometry);
            let intensity = st.light_intensity(t0, t0 + t_s);
            (scene, st.brdf.clone(), intensity, st.camera_rng.random::<u64>())
        };
        let n = spec.sensor.roi_px;
        let radiance = crate::render::radiance(&scene, brdf.as_ref(), intensity, n);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let image = sensor::expose(&radiance, n, n, t_s, &spec.sensor, spec.noise, &mut rng);
        self.shared.clock.sleep_until(t0 + t_s + spec.sensor.readout_ms * 1e-3).await;
        Ok(Frame { image, exposure_us, rig_time_s: t0 })
    }
}
