//! The simulated camera: one exposure = joint state and light at its start → rendered ROI
//! radiance → sensor response; then the readout, on the rig clock. Owns the sensor's timeline
//! (one exposure at a time; with overlapped exposure the next frame exposes while the previous
//! one reads out) and its ground truth (when each frame was exposed, lit or not, axes still or
//! not). What a pixel sees is `render`'s, how it becomes DN is `sensor`'s.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::clock::Clock;
use crate::error::SimError;
use crate::geometry::Scene;
use crate::render::Footprint;
use crate::rig::{Shared, SharedBrdf};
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

/// Ground truth of one exposure, as the world saw it (not as the controller believes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExposureRecord {
    /// Rig time the shutter opened and closed, s.
    pub start_s: f64,
    pub end_s: f64,
    /// The light's mean emitted intensity over the exposure, W/sr (0: a dark frame).
    pub light_w_sr: f64,
    /// Some axis moved (a trajectory in progress) at some instant of the exposure.
    pub axes_moving: bool,
}

/// Exposures remembered for [`SimCamera::exposures`] (the oldest are forgotten first).
const RECORDS_KEPT: usize = 1 << 16;

/// The sensor's timeline, shared by every handle on one rig's camera.
#[derive(Debug, Default)]
pub(crate) struct Timeline {
    /// Rig time the last reserved exposure ends (its shutter closes), s.
    shutter_free_s: f64,
    /// Rig time the last reserved frame is read out, s.
    readout_free_s: f64,
    records: VecDeque<ExposureRecord>,
    /// Lit frames (light on during the exposure) exposed while an axis moved, ever.
    lit_while_moving: u64,
    /// The footprint of the last lit frame rendered and its material, for the next frame of
    /// the same scene (`SimCamera::render`).
    last: Option<Rendered>,
}

/// A footprint and the material it is of.
#[derive(Clone)]
struct Rendered {
    brdf: SharedBrdf,
    footprint: Arc<Footprint>,
}

impl std::fmt::Debug for Rendered {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rendered").field("footprint", &self.footprint).finish_non_exhaustive()
    }
}

/// The camera of a simulated rig. Clone + Send + Sync; every handle of a rig is its one camera.
#[derive(Clone)]
pub struct SimCamera {
    shared: Arc<Shared>,
}

/// An exposure in flight ([`SimCamera::start`]): its times are fixed when it is started.
pub struct Exposure {
    /// Rig time the shutter opens, closes, and the frame is read out, s.
    pub start_s: f64,
    pub closed_s: f64,
    pub ready_s: f64,
    clock: Clock,
    frame: tokio::sync::oneshot::Receiver<Result<Frame, SimError>>,
}

impl Exposure {
    /// Waits until the shutter has closed: from then on nothing that happens changes the frame.
    pub async fn closed(&self) {
        self.clock.sleep_until(self.closed_s).await;
    }

    /// Waits for the readout and returns the frame.
    pub async fn read(self) -> Result<Frame, SimError> {
        self.frame.await.unwrap_or(Err(SimError::Shutdown))
    }
}

impl SimCamera {
    pub(crate) fn new(shared: Arc<Shared>) -> Self {
        SimCamera { shared }
    }

    /// The sensor's geometry, response and timing.
    pub fn sensor(&self) -> SensorInfo {
        SensorInfo::new(&self.shared.spec.sensor, self.shared.spec.noise)
    }

    /// Exposes for `exposure_us` µs and reads out; the frame shows the material at the joints'
    /// actual angles at the start of the exposure, lit by the light's mean output over it.
    pub async fn expose(&self, exposure_us: u32) -> Result<Frame, SimError> {
        self.start(exposure_us)?.read().await
    }

    /// Starts an exposure of `exposure_us` µs at the earliest moment the sensor allows and
    /// returns at once. One exposure at a time: it opens when the previous one has closed.
    /// With overlapped exposure (`SensorSpec::overlapped_exposure`) it may expose while the
    /// previous frame reads out, but closes no earlier than that readout ends (the sensor
    /// holds one frame); it opens later if it must to close then. Without it, it opens once
    /// the previous frame is read out. Readout takes `readout_ms` after the shutter closes.
    pub fn start(&self, exposure_us: u32) -> Result<Exposure, SimError> {
        if *self.shared.shutdown.borrow() {
            return Err(SimError::Shutdown);
        }
        let spec = &self.shared.spec.sensor;
        let t_s = f64::from(exposure_us) * 1e-6;
        let readout_s = spec.readout_ms * 1e-3;
        let clock = self.shared.clock;
        let (start_s, closed_s, ready_s) = {
            let mut tl = self.timeline();
            let start = if spec.overlapped_exposure {
                clock.now().max(tl.shutter_free_s).max(tl.readout_free_s - t_s)
            } else {
                clock.now().max(tl.readout_free_s)
            };
            tl.shutter_free_s = start + t_s;
            tl.readout_free_s = start + t_s + readout_s;
            (start, start + t_s, start + t_s + readout_s)
        };
        let (tx, frame) = tokio::sync::oneshot::channel();
        let camera = self.clone();
        self.shared.runtime.spawn(async move {
            let r = camera.run(exposure_us, start_s, closed_s, ready_s).await;
            let _ = tx.send(r); // nobody waiting: the frame is dropped
        });
        Ok(Exposure { start_s, closed_s, ready_s, clock, frame })
    }

    /// One exposure on its reserved times: render at the start, record the truth when the
    /// shutter closes, deliver at the end of readout.
    async fn run(&self, exposure_us: u32, t0: f64, t1: f64, ready: f64) -> Result<Frame, SimError> {
        let clock = self.shared.clock;
        clock.sleep_until(t0).await;
        let spec = &self.shared.spec;
        let (scene, brdf, intensity, seed) = {
            let mut st = self.shared.lock();
            let joints = st.joints(t0);
            let scene = Scene::new(&joints, &spec.geometry);
            let intensity = st.light_intensity(t0, t1);
            (scene, st.brdf.clone(), intensity, st.camera_rng.random::<u64>())
        };
        let n = spec.sensor.roi_px;
        let radiance = self.render(&scene, &brdf, intensity, n);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let t_s = t1 - t0;
        let image = sensor::expose(&radiance, n, n, t_s, &spec.sensor, spec.noise, &mut rng);
        clock.sleep_until(t1).await;
        self.record(t0, t1);
        clock.sleep_until(ready).await;
        Ok(Frame { image, exposure_us, rig_time_s: t0 })
    }

    /// The frame's radiance (`render::radiance`), with the last lit frame's footprint when it
    /// is of the same scene and material (a bracket at rest: its frames differ in the light's
    /// intensity only), else a new one, kept for the next frame.
    fn render(&self, scene: &Scene, brdf: &SharedBrdf, intensity: f64, n: u32) -> Vec<[f64; 3]> {
        if scene.blocked || intensity <= 0.0 {
            return crate::render::radiance(scene, brdf.as_ref(), intensity, n); // dark
        }
        let last = self.timeline().last.clone();
        let same = |r: &Rendered| Arc::ptr_eq(&r.brdf, brdf) && r.footprint.is_of(scene, n);
        let footprint = match last.filter(same) {
            Some(r) => r.footprint,
            None => {
                let footprint = Arc::new(Footprint::new(scene, brdf.as_ref(), n));
                let kept = Rendered { brdf: brdf.clone(), footprint: footprint.clone() };
                self.timeline().last = Some(kept);
                footprint
            }
        };
        footprint.radiance(intensity)
    }

    /// Records what the world did during the exposure [t0, t1], now that it is over.
    fn record(&self, t0: f64, t1: f64) {
        let (light_w_sr, axes_moving) = {
            let mut st = self.shared.lock();
            let _ = st.joints(t1); // brings every servo to t1
            let moving = st.bus.devices.iter().any(|d| match d {
                crate::bus::SimDevice::Servo(s) => s.moving_during(t0, t1),
                crate::bus::SimDevice::Light(_) => false,
            });
            (st.light_intensity(t0, t1), moving)
        };
        let mut tl = self.timeline();
        if light_w_sr > 0.0 && axes_moving {
            tl.lit_while_moving += 1;
        }
        if tl.records.len() == RECORDS_KEPT {
            tl.records.pop_front();
        }
        tl.records.push_back(ExposureRecord { start_s: t0, end_s: t1, light_w_sr, axes_moving });
    }

    /// The latest exposures' ground truth (up to 65,536), oldest first.
    pub fn exposures(&self) -> Vec<ExposureRecord> {
        self.timeline().records.iter().copied().collect()
    }

    /// Lit frames exposed while an axis moved, since the rig started (never forgotten).
    pub fn lit_while_moving(&self) -> u64 {
        self.timeline().lit_while_moving
    }

    fn timeline(&self) -> std::sync::MutexGuard<'_, Timeline> {
        self.shared.camera.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The timeline's home in the rig's shared state.
pub(crate) type SharedTimeline = Mutex<Timeline>;
