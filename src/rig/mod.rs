//! rig: the rig as the capture engine sees it — its axes over the bus client, the light, the
//! camera, the rig clock, and (for `port = "sim"`) the in-process simulator behind them.
//! Owns bring-up, motion commands with soft limits checked first, settling and status; does not
//! own planning (plan), radiometry (measure) or the per-pose loop (engine).

mod bringup;
pub mod light;
mod mover;
mod stop;

use std::time::Duration;

use gonio_protocol::table::x_series;
use serde::Serialize;
use tokio::sync::watch;

use crate::bus::{BusClient, BusError, BusTiming};
use crate::camera::{Camera, CameraError, CommandCameraConfig};
use crate::config::{CameraBackend, RigConfig};
use crate::kinematics::{Kinematics, Unreachable};
use crate::motion::MotionModel;

pub use light::RigLight;
pub use mover::{first_poll_s, Moving, Settled, POLL_MARGIN, TIMER_TICK};
pub use stop::{AxisStop, StopReport};

/// What went wrong with the rig.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    /// A device on the bus failed; `axis` names it in the config's words.
    #[error("{axis} (ID {id}): {source}")]
    Axis { axis: String, id: u8, source: BusError },
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    #[error("pose not reachable, nothing moved: {0}")]
    Unreachable(#[from] Unreachable),
    #[error("{axis} (ID {id}) did not settle within {timeout:?}: at {present} ticks, goal {goal}")]
    NotSettled { axis: String, id: u8, present: i32, goal: i32, timeout: Duration },
    #[error("device ID {id} is a {found}, the config expects {expected}")]
    WrongDevice { id: u8, found: String, expected: &'static str },
    #[error("the simulated rig: {0}")]
    Sim(String),
    #[error("serial port {port}: {source}")]
    Port { port: String, source: std::io::Error },
    #[error("{0}")]
    Config(String),
    #[error("stopped by request")]
    Stopped,
}

/// One axis as the status endpoint shows it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct AxisStatus {
    pub name: String,
    pub id: u8,
    pub position_deg: f64,
    /// The last commanded goal as an angle (the dashboard shows it beside the position).
    pub goal_deg: f64,
    pub present_ticks: i32,
    pub goal_ticks: i32,
    pub moving: bool,
    pub temperature_c: Option<f64>,
    pub hardware_error: Option<String>,
}

/// The rig's last known state (updated on every poll; reading it costs no bus time).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RigStatus {
    pub port: String,
    pub axes: Vec<AxisStatus>,
    pub light_on: bool,
    pub rig_time_s: f64,
    pub torque_enabled: bool,
    /// The bus client's counters (transactions, retries, timeouts, CRC errors …).
    pub bus: crate::bus::BusCounters,
}

/// Rig time without the rig: the simulator's clock, or the wall clock since the rig was opened.
/// Read it on the rig's own thread (a virtual clock is that runtime's).
#[derive(Clone, Copy, Debug)]
pub struct RigClock {
    sim: Option<gonio_sim::Clock>,
    epoch: tokio::time::Instant,
}

impl RigClock {
    /// Rig seconds now.
    pub fn now_s(&self) -> f64 {
        match &self.sim {
            Some(c) => c.now(),
            None => self.epoch.elapsed().as_secs_f64(),
        }
    }
}

/// An open rig: bus, kinematics, motion model, camera, light.
pub struct Rig {
    config: RigConfig,
    kin: Kinematics,
    motion: MotionModel,
    bus: BusClient,
    camera: Camera,
    sim: Option<gonio_sim::SimRig>,
    /// Axis IDs in config order (the order of every tick vector).
    ids: Vec<u8>,
    /// Last read present positions, config order, in the rig's frame (servo ticks + `turns`).
    ticks: Vec<i32>,
    /// Last commanded goals, rig frame.
    goals: Vec<i32>,
    /// Per axis, rig ticks − servo ticks: whole motor turns an extended-position servo lost
    /// in a REBOOT (0 until then). Every read adds it, every Goal Position subtracts it.
    turns: Vec<i32>,
    light_on: bool,
    torque: bool,
    epoch: tokio::time::Instant,
    /// Rig seconds per tokio second (the simulator's time scale; 1 for hardware).
    time_scale: f64,
    status_tx: watch::Sender<RigStatus>,
}

impl Rig {
    /// Opens the rig of `config`: for port `sim` the built-in simulated rig in-process, else the
    /// serial port. Talks to nothing yet beyond opening the port; call [`Rig::prepare`] to bring
    /// the axes up. Nothing moves.
    pub async fn open(config: &RigConfig) -> Result<Rig, RigError> {
        Self::open_scaled(config, 1.0).await
    }

    /// As [`Rig::open`], the simulator's clock running `time_scale` × tokio's (ignored for
    /// hardware).
    pub async fn open_scaled(config: &RigConfig, time_scale: f64) -> Result<Rig, RigError> {
        if config.bus.port == "sim" {
            let spec =
                crate::sim_spec::sim_spec(config).map_err(|e| RigError::Sim(e.to_string()))?;
            let sim = gonio_sim::SimRig::start_scaled(spec, time_scale)
                .map_err(|e| RigError::Sim(e.to_string()))?;
            return Self::with_sim(config, sim, time_scale);
        }
        let port = crate::bus::open_serial(&config.bus.port, config.bus.baud)
            .map_err(|source| RigError::Port { port: config.bus.port.clone(), source })?;
        let camera = match config.camera.backend {
            CameraBackend::Command => command_camera(config)?,
            CameraBackend::Sim => {
                return Err(RigError::Config(format!(
                    "camera.backend = \"sim\" needs bus.port = \"sim\" (port is {:?}); \
                     use backend = \"command\" with real hardware",
                    config.bus.port
                )))
            }
        };
        Ok(Self::assemble(config, BusClient::new(port, bus_timing(config)), camera, None, 1.0))
    }

    /// A rig over an already running simulator (`sim` must simulate `config`'s rig; a second
    /// controller process on the same simulated hardware, e.g. after a restart). Nothing moves.
    pub fn with_sim(
        config: &RigConfig,
        sim: gonio_sim::SimRig,
        time_scale: f64,
    ) -> Result<Rig, RigError> {
        let bus = BusClient::new(sim.connect(), bus_timing(config));
        let camera = match config.camera.backend {
            CameraBackend::Sim => Camera::sim_clocked(sim.camera(), sim.clock()),
            CameraBackend::Command => command_camera(config)?,
        };
        Ok(Self::assemble(config, bus, camera, Some(sim), time_scale))
    }

    fn assemble(
        config: &RigConfig,
        bus: BusClient,
        camera: Camera,
        sim: Option<gonio_sim::SimRig>,
        time_scale: f64,
    ) -> Rig {
        let kin = Kinematics::new(config);
        let n = kin.axis_count();
        let status = RigStatus { port: config.bus.port.clone(), ..RigStatus::default() };
        Rig {
            config: config.clone(),
            motion: MotionModel::new(config),
            kin,
            bus,
            camera,
            ids: config.axes.iter().map(|a| a.id).collect(),
            ticks: vec![0; n],
            goals: vec![0; n],
            turns: vec![0; n],
            light_on: false,
            torque: false,
            epoch: tokio::time::Instant::now(),
            time_scale: if sim.is_some() { time_scale } else { 1.0 },
            sim,
            status_tx: watch::channel(status).0,
        }
    }

    pub fn config(&self) -> &RigConfig {
        &self.config
    }
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }
    pub fn motion(&self) -> &MotionModel {
        &self.motion
    }
    pub fn bus(&mut self) -> &mut BusClient {
        &mut self.bus
    }
    /// The in-process simulator, when the rig is simulated.
    pub fn sim(&self) -> Option<&gonio_sim::SimRig> {
        self.sim.as_ref()
    }
    /// Present positions (ticks, config order) as last read.
    pub fn ticks(&self) -> &[i32] {
        &self.ticks
    }
    /// Rig time in seconds: the simulator's clock, or the wall clock since the rig was opened.
    pub fn now_s(&self) -> f64 {
        self.clock().now_s()
    }
    /// The rig's clock, readable while something else borrows the rig.
    pub fn clock(&self) -> RigClock {
        RigClock { sim: self.sim.as_ref().map(|s| s.clock()), epoch: self.epoch }
    }
    /// Sleeps `d` of rig time.
    pub async fn sleep(&self, d: Duration) {
        tokio::time::sleep(d.div_f64(self.time_scale)).await;
    }

    /// The camera's latest frame, as a handle that stays current (free to read).
    pub fn last_frame(&self) -> crate::camera::LastFrame {
        self.camera.last_frame()
    }

    /// A receiver of the rig's status, updated on every poll (free to read).
    pub fn status_watch(&self) -> watch::Receiver<RigStatus> {
        self.status_tx.subscribe()
    }

    fn axis_name(&self, id: u8) -> String {
        self.config.axes.iter().find(|a| a.id == id).map_or_else(
            || if id == self.config.light.id { "light".into() } else { format!("ID {id}") },
            |a| a.name.clone(),
        )
    }

    /// Attaches the axis name to a bus error about one device.
    fn axis_error(&self, e: BusError) -> RigError {
        match e.id() {
            Some(id) => RigError::Axis { axis: self.axis_name(id), id, source: e },
            None => RigError::Bus(e),
        }
    }

    /// Reads every axis's Present Position (config order, rig frame) and remembers it.
    pub async fn read_present(&mut self) -> Result<Vec<i32>, RigError> {
        let ids = self.ids.clone();
        let r = self
            .bus
            .sync_read_i32(x_series::PRESENT_POSITION.addr, &ids)
            .await
            .map_err(|e| self.axis_error(e))?;
        self.ticks =
            r.iter().enumerate().map(|(i, &(_, v))| self.servo_to_rig_ticks(i, v)).collect();
        Ok(self.ticks.clone())
    }

    /// Rig ticks of a servo reading on axis `i`.
    pub(crate) fn servo_to_rig_ticks(&self, i: usize, servo_ticks: i32) -> i32 {
        servo_ticks + self.turns.get(i).copied().unwrap_or(0)
    }

    /// The Goal Position register value that puts axis `i` at rig ticks `ticks`.
    pub(crate) fn rig_to_servo_ticks(&self, i: usize, ticks: i32) -> i32 {
        ticks - self.turns.get(i).copied().unwrap_or(0)
    }

    /// Drops torque on every axis (after an error the servos stop holding).
    pub async fn torque_off(&mut self) -> Result<(), RigError> {
        let entries: Vec<(u8, [u8; 1])> = self.ids.iter().map(|&id| (id, [0u8])).collect();
        self.bus
            .sync_write(x_series::TORQUE_ENABLE.addr, 1, &entries)
            .await
            .map_err(|e| self.axis_error(e))?;
        self.torque = false;
        self.publish_status(&[]);
        Ok(())
    }

    /// Reads positions, temperatures and hardware errors from the bus (costs bus time; the
    /// daemon uses it only when no job runs) and publishes them.
    pub async fn refresh_status(&mut self) -> Result<RigStatus, RigError> {
        self.read_present().await?;
        let mut extra = Vec::new();
        for &id in &self.ids.clone() {
            let temp =
                self.bus.read_u8(id, x_series::PRESENT_TEMPERATURE.addr).await.ok().map(f64::from);
            let hw = match self.bus.hardware_error_status(id).await {
                Ok(bits) if bits.0 != 0 => Some(bits.to_string()),
                Ok(_) => None,
                Err(e) => Some(e.to_string()),
            };
            extra.push((temp, hw));
        }
        self.publish_status(&extra);
        Ok(self.status_tx.borrow().clone())
    }

    fn publish_status(&self, extra: &[(Option<f64>, Option<String>)]) {
        let axes = self
            .config
            .axes
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let present = self.ticks.get(i).copied().unwrap_or_default();
                let (temperature_c, hardware_error) = extra.get(i).cloned().unwrap_or_default();
                let goal = self.goals.get(i).copied().unwrap_or_default();
                AxisStatus {
                    name: a.name.clone(),
                    id: a.id,
                    position_deg: self.kin.tick_to_angle(i, present),
                    goal_deg: self.kin.tick_to_angle(i, goal),
                    present_ticks: present,
                    goal_ticks: goal,
                    moving: self.goals.get(i) != Some(&present),
                    temperature_c,
                    hardware_error,
                }
            })
            .collect();
        let rig_time_s = self.now_s();
        let (light_on, torque_enabled, bus) = (self.light_on, self.torque, self.bus.counters());
        self.status_tx.send_modify(|s| {
            s.bus = bus;
            s.axes = axes;
            s.light_on = light_on;
            s.rig_time_s = rig_time_s;
            s.torque_enabled = torque_enabled;
        });
    }

    /// The light as the measurement drives it, and the camera, borrowed together.
    pub fn optics(&mut self) -> (&mut Camera, RigLight<'_>) {
        let id = self.config.light.id;
        (&mut self.camera, RigLight::new(&mut self.bus, id, &mut self.light_on))
    }

    pub fn camera(&mut self) -> &mut Camera {
        &mut self.camera
    }
}

/// The bus timing the config describes.
pub fn bus_timing(config: &RigConfig) -> BusTiming {
    BusTiming {
        baud: config.bus.baud,
        adapter_latency: Duration::from_secs_f64(config.bus.adapter_latency_ms.max(0.0) / 1e3),
        return_delay: Duration::from_secs_f64(config.bus.return_delay_us.max(0.0) / 1e6),
        retries: config.bus.retries,
    }
}

/// The rig's command camera: `[camera] command` with every setting of `[camera]` (`device`).
fn command_camera(config: &RigConfig) -> Result<Camera, RigError> {
    let line = config.camera.command.clone().ok_or_else(|| {
        RigError::Config("camera.backend = \"command\" needs camera.command".into())
    })?;
    let settings = config.camera.device.clone();
    Ok(Camera::command(CommandCameraConfig { command: line, settings })?)
}
