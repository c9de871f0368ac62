//! `SimRig`: the simulated rig as a library — built from a `RigSpec`, running on the current
//! tokio runtime: host connections (`connect`, `serve_pty`), the camera, the mounted material,
//! ground truth, servo snapshots, fault control, counters and shutdown. Device semantics are
//! `servo`/`light`, the line is `bus`/`link`, rendering is `camera`.

use std::io;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};

use glam::DVec3;
use gonio_brdf::{Brdf, Material, MeasuredTable};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tokio::io::{AsyncRead, AsyncWrite, DuplexStream, ReadBuf};

use crate::bus::{Bus, SimDevice};
use crate::camera::SimCamera;
use crate::clock::Clock;
use crate::error::SimError;
use crate::faults::{FaultSpec, SimStats};
use crate::geometry::{JointAngles, Scene};
use crate::light::Light;
use crate::pty::PtyMaster;
use crate::servo::{Servo, ServoSnapshot};
use crate::spec::{Coordinate, RigSpec};

/// A BRDF the camera can render.
pub type SharedBrdf = Arc<dyn Brdf + Send + Sync>;

/// What to mount on the sample holder.
#[derive(Clone)]
pub enum Mounted {
    /// A model material (e.g. `Material::preset("white-reference")`).
    Material(Material),
    /// A measured table (looked up at the nearest bin, as MERL readers do).
    Table(Arc<MeasuredTable>),
    /// Any other BRDF, with a label.
    Brdf(SharedBrdf, String),
}

/// Ground truth at the current joint state.
#[derive(Clone)]
pub struct Truth {
    /// Rig time of the snapshot, s.
    pub rig_time_s: f64,
    /// The arms' actual angles.
    pub joints: JointAngles,
    /// ωi, ωo of the patch centre in the sample frame.
    pub wi: DVec3,
    pub wo: DVec3,
    /// The light is blocked (a frame would be dark).
    pub blocked: bool,
    /// The light's emitted radiant intensity now, W/sr (0 when off).
    pub intensity_w_sr: f64,
    /// The mounted BRDF and its label.
    pub brdf: SharedBrdf,
    pub label: String,
}

impl Truth {
    /// f(ωi, ωo) of the mounted material at the patch centre, 1/sr.
    pub fn f(&self) -> [f64; 3] {
        self.brdf.eval(self.wi, self.wo)
    }
}

pub(crate) struct RigState {
    pub bus: Bus,
    pub brdf: SharedBrdf,
    pub label: String,
    pub camera_rng: ChaCha8Rng,
}

impl RigState {
    /// The arms' actual angles at `t` (applying any watchdog expiry first).
    pub fn joints(&mut self, t: f64) -> JointAngles {
        let mut j = JointAngles::default();
        for d in &mut self.bus.devices {
            if let SimDevice::Servo(s) = d {
                s.set_now(t);
                let a = s.arm_angle(t);
                match s.axis().coordinate {
                    Coordinate::ThetaI => j.theta_i = a,
                    Coordinate::PhiI => j.phi_i = a,
                    Coordinate::ThetaO => j.theta_o = a,
                    Coordinate::PhiO => j.phi_o = a,
                    Coordinate::SamplePhi => j.sample_phi = a,
                }
            }
        }
        j
    }

    /// Mean emitted intensity over [t0, t1], W/sr.
    pub fn light_intensity(&self, t0: f64, t1: f64) -> f64 {
        self.bus
            .devices
            .iter()
            .map(|d| if let SimDevice::Light(l) = d { l.mean_intensity(t0, t1) } else { 0.0 })
            .sum()
    }
}

pub(crate) struct Shared {
    pub spec: RigSpec,
    pub clock: Clock,
    pub state: Mutex<RigState>,
    pub shutdown: tokio::sync::watch::Sender<bool>,
    pub runtime: tokio::runtime::Handle,
    /// The camera's sensor timeline and ground truth (`camera`).
    pub camera: crate::camera::SharedTimeline,
}

impl Shared {
    pub fn lock(&self) -> MutexGuard<'_, RigState> {
        // A panic while holding the lock leaves plain data behind; keep serving it.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The simulated rig. Cheap to clone (all clones are the same rig).
#[derive(Clone)]
pub struct SimRig {
    shared: Arc<Shared>,
}

/// A host's end of the in-process bus: an async duplex byte stream, like a serial port.
pub struct SimPort {
    inner: DuplexStream,
}

impl SimPort {
    /// Discards every byte already received (a serial port's input flush); returns how many.
    pub fn clear_input(&mut self) -> usize {
        let mut n = 0;
        let mut cx = Context::from_waker(std::task::Waker::noop());
        let mut scratch = [0u8; 512];
        loop {
            let mut rb = ReadBuf::new(&mut scratch);
            match Pin::new(&mut self.inner).poll_read(&mut cx, &mut rb) {
                Poll::Ready(Ok(())) if !rb.filled().is_empty() => n += rb.filled().len(),
                _ => return n,
            }
        }
    }
}

impl AsyncRead for SimPort {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_read(cx, buf)
    }
}

impl AsyncWrite for SimPort {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write(cx, data)
    }
    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }
    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

/// A rig served on a pseudo-terminal.
#[derive(Debug)]
pub struct PtyServer {
    /// The slave path clients open.
    pub path: PathBuf,
    /// The symlink made to it, if any.
    pub link: Option<PathBuf>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for PtyServer {
    fn drop(&mut self) {
        self.task.abort();
        if let Some(l) = &self.link {
            let _ = std::fs::remove_file(l);
        }
    }
}

impl SimRig {
    /// Builds the rig of `spec` on the current tokio runtime (rig time starts at 0 now).
    pub fn start(spec: RigSpec) -> Result<SimRig, SimError> {
        Self::start_scaled(spec, 1.0)
    }

    /// As [`SimRig::start`], with rig time running `time_scale` × tokio's clock.
    pub fn start_scaled(spec: RigSpec, time_scale: f64) -> Result<SimRig, SimError> {
        let runtime = tokio::runtime::Handle::try_current().map_err(|_| SimError::NoRuntime)?;
        spec.validate()?;
        let baud_code = gonio_protocol::table::baud_code(spec.baud).ok_or_else(|| {
            SimError::Spec(format!("baud: {} is not a Dynamixel baud rate", spec.baud))
        })?;
        let mut devices: Vec<SimDevice> = spec
            .axes
            .iter()
            .map(|a| SimDevice::Servo(Box::new(Servo::new(a, baud_code, spec.seed))))
            .collect();
        devices.push(SimDevice::Light(Box::new(
            Light::new(spec.light.id, baud_code, spec.light.intensity_w_sr)
                .with_drift(spec.light.drift.clone()),
        )));
        devices.sort_by_key(|d| d.id());
        let rdt = (spec.return_delay_us / 2.0).round() as u8; // 2 µs units; validated ≤ 508 µs
        for d in &mut devices {
            d.dev().memory_mut().bytes_mut()
                [gonio_protocol::table::addr::RETURN_DELAY_TIME as usize] = rdt;
        }
        let bus = Bus::new(devices, spec.baud, baud_code, spec.faults.clone(), spec.seed);
        let label = spec.material.model_name().to_string();
        let state = RigState {
            bus,
            brdf: Arc::new(spec.material.clone()),
            label,
            camera_rng: ChaCha8Rng::seed_from_u64(spec.seed ^ 0xCA3E_4A00),
        };
        let (shutdown, _) = tokio::sync::watch::channel(false);
        let shared = Shared {
            clock: Clock::new(time_scale),
            spec,
            state: Mutex::new(state),
            shutdown,
            runtime,
            camera: Default::default(),
        };
        Ok(SimRig { shared: Arc::new(shared) })
    }

    pub(crate) fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    /// The spec the rig was built from.
    pub fn spec(&self) -> &RigSpec {
        &self.shared.spec
    }

    /// The rig clock.
    pub fn clock(&self) -> Clock {
        self.shared.clock
    }

    /// Rig seconds since start.
    pub fn rig_time_s(&self) -> f64 {
        self.shared.clock.now()
    }

    /// A new host connection to the bus (the in-process transport).
    pub fn connect(&self) -> SimPort {
        let (host, dev) = tokio::io::duplex(64 * 1024);
        let shared = self.shared.clone();
        self.shared.runtime.spawn(crate::link::serve(shared, dev));
        SimPort { inner: host }
    }

    /// Serves the bus on a new raw-mode pseudo-terminal (symlinked at `link` if given).
    pub fn serve_pty(&self, link: Option<&Path>) -> Result<PtyServer, SimError> {
        let io = |what: &str| {
            let what = what.to_string();
            move |error| SimError::Io { what, error }
        };
        let _guard = self.shared.runtime.enter();
        let pty = PtyMaster::open_at(self.shared.spec.baud).map_err(io("open pseudo-terminal"))?;
        let path = pty.slave_path().to_path_buf();
        let link = match link {
            Some(l) => {
                if std::fs::symlink_metadata(l).is_ok() {
                    std::fs::remove_file(l).map_err(io(&format!("replace {}", l.display())))?;
                }
                std::os::unix::fs::symlink(&path, l)
                    .map_err(io(&format!("symlink {}", l.display())))?;
                Some(l.to_path_buf())
            }
            None => None,
        };
        let task = self.shared.runtime.spawn(crate::link::serve(self.shared.clone(), pty));
        Ok(PtyServer { path, link, task })
    }

    /// The camera.
    pub fn camera(&self) -> SimCamera {
        SimCamera::new(self.shared.clone())
    }

    /// Mounts a material or table; the next frame renders it.
    pub fn mount(&self, m: Mounted) {
        let (brdf, label): (SharedBrdf, String) = match m {
            Mounted::Material(m) => {
                let label = m.model_name().to_string();
                (Arc::new(m), label)
            }
            Mounted::Table(t) => (t, "measured table".to_string()),
            Mounted::Brdf(b, label) => (b, label),
        };
        let mut st = self.shared.lock();
        st.brdf = brdf;
        st.label = label;
    }

    /// Mounts "PRESET|FILE" (labelled with that string).
    pub fn mount_resolved(&self, spec: &str) -> Result<(), SimError> {
        let m = Material::resolve(spec)?;
        self.mount(Mounted::Brdf(Arc::new(m), spec.to_string()));
        Ok(())
    }

    /// Ground truth now: actual ωi, ωo of the patch centre and the mounted BRDF.
    pub fn truth(&self) -> Truth {
        let t = self.shared.clock.now();
        let mut st = self.shared.lock();
        let joints = st.joints(t);
        let scene = Scene::new(&joints, &self.shared.spec.geometry);
        Truth {
            rig_time_s: t,
            joints,
            wi: joints.wi(),
            wo: joints.wo(),
            blocked: scene.blocked,
            intensity_w_sr: st.light_intensity(t, t),
            brdf: st.brdf.clone(),
            label: st.label.clone(),
        }
    }

    /// A servo's state now (`None` if no servo has this ID).
    pub fn servo(&self, id: u8) -> Option<ServoSnapshot> {
        let t = self.shared.clock.now();
        let mut st = self.shared.lock();
        st.bus.devices.iter_mut().find_map(|d| match d {
            SimDevice::Servo(s) if s.memory_id() == id => Some(s.snapshot(t)),
            _ => None,
        })
    }

    /// All servos' states now, by ID.
    pub fn servos(&self) -> Vec<ServoSnapshot> {
        let t = self.shared.clock.now();
        let mut st = self.shared.lock();
        st.bus
            .devices
            .iter_mut()
            .filter_map(|d| if let SimDevice::Servo(s) = d { Some(s.snapshot(t)) } else { None })
            .collect()
    }

    /// Counters of bus traffic and injected faults.
    pub fn stats(&self) -> SimStats {
        self.shared.lock().bus.stats()
    }

    /// Replaces the injected faults (an overload counts moves from now).
    pub fn set_faults(&self, faults: FaultSpec) -> Result<(), SimError> {
        faults.validate_axes(self.shared.spec.axes.iter().map(|a| a.name.as_str()))?;
        self.shared.lock().bus.set_faults(faults);
        Ok(())
    }

    /// Stops serving every connection; exposures fail with `SimError::Shutdown` afterwards.
    pub fn shutdown(&self) {
        self.shared.shutdown.send_replace(true);
    }

    /// True after [`SimRig::shutdown`].
    pub fn is_shut_down(&self) -> bool {
        *self.shared.shutdown.borrow()
    }
}
