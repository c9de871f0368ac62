//! The config's plain-data types, exactly as the TOML file spells them (serde,
//! `deny_unknown_fields`). No behaviour beyond small derived quantities; checks are in
//! `validate`, conversion into hardware/simulator settings in the modules that use them.

use gonio_protocol::units;
use serde::{Deserialize, Serialize};

use crate::camera::CommandSettings;
use crate::pose::Pose;

/// A whole rig: one bus, its axes, the light, the camera, the sample and the reachability rules.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    /// Poses whose ωi and ωo are closer than this angle are unreachable (the camera blocks the
    /// light; the arms collide). Degrees.
    pub min_separation_deg: f64,
    /// Poses with θi or θo beyond this polar angle are unreachable (grazing). Degrees.
    pub max_theta_deg: f64,
    pub bus: BusConfig,
    /// The servo axes, `[[axis]]` in the file; their order is the order of every tick vector.
    #[serde(rename = "axis")]
    pub axes: Vec<AxisConfig>,
    pub light: LightConfig,
    pub camera: CameraConfig,
    pub sample: SampleConfig,
    /// What the built-in simulator mounts (used only when `bus.port = "sim"`).
    #[serde(default)]
    pub sim: SimConfig,
    /// How a capture runs beyond the plan: sentinel poses (`[capture]`, optional).
    #[serde(default, skip_serializing_if = "CaptureConfig::is_default")]
    pub capture: CaptureConfig,
    /// How a frame becomes samples: `[measure] cells = N` (optional; default one sample per
    /// pose).
    #[serde(default, skip_serializing_if = "MeasureConfig::is_default")]
    pub measure: MeasureConfig,
}

/// The serial bus the servos share.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// `"sim"` for the in-process simulated rig, or a device path such as `/dev/ttyUSB0`.
    pub port: String,
    /// Bits per second; one of the X-series rates (`SERVO_BAUD_RATES`).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// USB adapter latency timer (FTDI default 16 ms; 1 ms recommended), milliseconds.
    #[serde(default = "default_adapter_latency_ms")]
    pub adapter_latency_ms: f64,
    /// The servos' Return Delay Time (control table 9), microseconds (factory default 500).
    #[serde(default = "default_return_delay_us")]
    pub return_delay_us: f64,
    /// Retries of a corrupted or timed-out transaction before giving up.
    #[serde(default = "default_retries")]
    pub retries: u32,
}

fn default_baud() -> u32 {
    1_000_000
}
fn default_adapter_latency_ms() -> f64 {
    1.0
}
fn default_return_delay_us() -> f64 {
    500.0
}
fn default_retries() -> u32 {
    3
}

/// What an axis sets, in the sample frame (DESIGN.md §2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coordinate {
    /// Light arm: signed θi in the light's plane (negative = far side, φi + 180°).
    ThetaI,
    /// Light turntable: the azimuth of the light arm's plane.
    PhiI,
    /// Camera arm: θo (signed when the rig has no camera turntable).
    ThetaO,
    /// Camera turntable: φo about the sample normal.
    PhiO,
    /// Sample turntable: rotates the sample under both arms.
    SamplePhi,
}

impl Coordinate {
    /// Every coordinate, in a fixed order.
    pub const ALL: [Coordinate; 5] = [
        Coordinate::ThetaI,
        Coordinate::PhiI,
        Coordinate::ThetaO,
        Coordinate::PhiO,
        Coordinate::SamplePhi,
    ];

    /// The name as the config spells it.
    pub fn name(self) -> &'static str {
        match self {
            Coordinate::ThetaI => "theta_i",
            Coordinate::PhiI => "phi_i",
            Coordinate::ThetaO => "theta_o",
            Coordinate::PhiO => "phi_o",
            Coordinate::SamplePhi => "sample_phi",
        }
    }

    /// True for the azimuths (periodic modulo 360°).
    pub fn is_azimuth(self) -> bool {
        matches!(self, Coordinate::PhiI | Coordinate::PhiO | Coordinate::SamplePhi)
    }
}

impl std::fmt::Display for Coordinate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The servo's Operating Mode (control table 11).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AxisMode {
    /// Position mode (3): one motor turn, ticks 0…4095.
    Position,
    /// Extended-position mode (4): ±256 motor turns.
    Extended,
}

impl AxisMode {
    /// The Goal Position range (ticks) of a servo in this mode: 0…4095 in position mode,
    /// ±1,048,575 (±256 turns) in extended-position mode.
    pub fn tick_range(self) -> (i64, i64) {
        match self {
            AxisMode::Position => (0, 4095),
            AxisMode::Extended => (-1_048_575, 1_048_575),
        }
    }
}

/// One servo axis. Angles are in the coordinate's degrees *at the arm*; the motor turns
/// `gear_ratio()` times as far.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    /// The user's name for the axis (`light-arm`); errors and events use it.
    pub name: String,
    /// Servo ID on the bus, 0…252.
    pub id: u8,
    /// What the axis sets.
    pub coordinate: Coordinate,
    /// Motor ticks per degree of the coordinate: 4096/360 × gear (3:1 belt → 34.133…).
    pub ticks_per_deg: f64,
    /// Motor position (ticks) at coordinate angle 0.
    pub zero_ticks: i32,
    /// +1 when ticks grow with the angle, −1 when they shrink.
    pub sign: i8,
    /// Soft limits of the coordinate angle, degrees; checked before any Goal Position is sent.
    pub soft_min_deg: f64,
    pub soft_max_deg: f64,
    /// Operating mode the servo runs in.
    pub mode: AxisMode,
    /// Profile velocity at the arm, degrees/second (converted to Profile Velocity units of
    /// 0.229 rpm at the motor, rounded).
    pub profile_velocity_deg_s: f64,
    /// Profile acceleration at the arm, degrees/second² (converted to Profile Acceleration units
    /// of 214.577 rev/min² at the motor, rounded); 0 = rectangular velocity profile.
    pub profile_accel_deg_s2: f64,
    /// Time to wait after the axis stops before exposing (vibration), milliseconds.
    pub settle_ms: f64,
    /// Repeatability of the coordinate the encoder does not see (arm flex, belt stretch), one
    /// standard deviation in degrees; 0 (the default) = the encoder reads the coordinate.
    /// Enters the uncertainty budget's angle part (`measure::budget`).
    #[serde(default)]
    pub repeatability_deg: f64,
    /// Backlash between the encoder and the coordinate (belt or gear play), full width in
    /// degrees: the coordinate sits ±backlash/2 from the reading, by the approach direction;
    /// 0 (the default) = none. Enters the budget's angle part as σ = backlash/2.
    #[serde(default)]
    pub backlash_deg: f64,
}

impl AxisConfig {
    /// Standard deviation of the coordinate about the encoder's reading, degrees: the tick
    /// quantization (uniform over one tick, σ = tick/√12), `repeatability_deg` and the
    /// backlash (a ±b/2 two-point spread, σ = b/2), independent, in quadrature.
    pub fn angle_std_deg(&self) -> f64 {
        let tick = 1.0 / self.ticks_per_deg;
        let q = tick / 12f64.sqrt();
        q.hypot(self.repeatability_deg).hypot(0.5 * self.backlash_deg)
    }

    /// Motor turns per arm turn (3.0 for a 3:1 belt).
    pub fn gear_ratio(&self) -> f64 {
        self.ticks_per_deg * 360.0 / 4096.0
    }

    /// Profile Velocity register value for the axis: the arm's °/s × gear, in the servo's
    /// 0.229 rpm units, rounded (saturating at 0 and `u32::MAX`; validation bounds it).
    pub fn profile_velocity_units(&self) -> u32 {
        let motor_deg_s = self.profile_velocity_deg_s * self.gear_ratio();
        units::deg_s_to_velocity_units(motor_deg_s).round().clamp(0.0, u32::MAX as f64) as u32
    }

    /// Profile Acceleration register value: the arm's °/s² × gear, in the servo's
    /// 214.577 rev/min² units, rounded (saturating as above).
    pub fn profile_acceleration_units(&self) -> u32 {
        let motor_deg_s2 = self.profile_accel_deg_s2 * self.gear_ratio();
        units::deg_s2_to_acceleration_units(motor_deg_s2).round().clamp(0.0, u32::MAX as f64) as u32
    }
}

/// The light controller on the bus.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightConfig {
    /// Device ID of the light controller, 0…252.
    pub id: u8,
    /// LED drive as a fraction of full power, 0…1.
    pub intensity: f64,
    /// Distance from the sample centre to the light, millimetres.
    pub distance_mm: f64,
}

impl LightConfig {
    /// How often the controller polls the light's Ready flag while it warms up: the rig does it
    /// (`rig::light`), the plan's estimate counts it.
    pub const READY_POLL: std::time::Duration = std::time::Duration::from_millis(5);
}

/// Which camera backend takes the frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraBackend {
    /// The simulator's rendering camera.
    Sim,
    /// An external program per frame (`command`).
    Command,
}

/// The camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    pub backend: CameraBackend,
    /// For `backend = "command"`: the program line, with `{exposure_us}` and `{out}` placeholders
    /// (e.g. `gphoto2 --set-config shutterspeed={exposure_us} --capture-image-and-download
    /// --filename {out}`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<String>,
    /// Distance from the sample centre to the camera's pinhole, millimetres.
    pub distance_mm: f64,
    /// Shortest exposure the camera takes, microseconds.
    pub exposure_min_us: f64,
    /// Longest exposure the bracket may use, microseconds.
    pub exposure_max_us: f64,
    /// The command backend's settings, written in `[camera]` itself: `max_dn` (full scale of
    /// the image: 4095 for 12-bit data stored right-aligned in a 16-bit file), `roi`,
    /// `timeout_s`, `extension`, `dark_hint_dn`, `read_noise_dn` (`camera::CommandSettings`,
    /// the one type of them). The `sim` backend knows its sensor and ignores them.
    #[serde(flatten)]
    pub device: CommandSettings,
}

/// The sample and the white reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleConfig {
    /// Edge of the (square) measured patch, millimetres.
    pub size_mm: f64,
    /// Albedo of the white reference (Spectralon-like ≈ 0.99).
    pub white_reference_albedo: f64,
    /// Oldest stored calibration (`gonio calibrate`) a capture accepts, hours.
    #[serde(default = "default_calibration_max_age_h")]
    pub calibration_max_age_h: f64,
}

/// Default of `[sample] calibration_max_age_h`: a day.
pub const DEFAULT_CALIBRATION_MAX_AGE_H: f64 = 24.0;

fn default_calibration_max_age_h() -> f64 {
    DEFAULT_CALIBRATION_MAX_AGE_H
}

/// Sensor noise of the simulated camera: off, on (default level), or a level (1.0 = default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimNoise {
    Off,
    On,
    Level(f64),
}

/// The `[sim]` table: what the built-in simulator mounts and how it misbehaves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// A material preset name (`red-plastic`) or a material file path.
    #[serde(default = "default_material")]
    pub material: String,
    /// `true`/`false`, or a noise level (1.0 = the default sensor).
    #[serde(default = "default_noise")]
    pub noise: SimNoise,
    /// Fault-injection spec for the simulated bus (gonio-sim's `FaultSpec` syntax); empty = none.
    #[serde(default)]
    pub faults: String,
    /// Seed of every random draw in the simulator.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Lamp drift of the simulated light, e.g. `{ warmup_pct = 1.5, warmup_h = 0.1, exp_pct =
    /// -2.0, exp_h = 3.0, rate_pct_per_h = 0.0, walk_pct_per_sqrt_h = 0.3, seed = 7 }` (every
    /// field optional, 0 by default; gonio-sim's `LightDrift`); off when absent.
    #[serde(default, skip_serializing_if = "gonio_sim::spec::LightDrift::is_off")]
    pub light_drift: gonio_sim::spec::LightDrift,
}

fn default_material() -> String {
    "red-plastic".to_string()
}
fn default_noise() -> SimNoise {
    SimNoise::On
}
fn default_seed() -> u64 {
    1
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            material: default_material(),
            noise: default_noise(),
            faults: String::new(),
            seed: default_seed(),
            light_drift: Default::default(),
        }
    }
}

/// Where the sentinel pose is unless `[capture] sentinel_pose` says otherwise: light 40° and
/// camera 20° off the normal on the same side (φ 0°). The half vector is 30° off the normal,
/// far from the specular peak of all but the roughest materials (where the BRDF is flat
/// anyway), so a repeatability error barely changes the value; light and camera are 20° apart
/// (beyond the default rig's 10° separation, the camera clear of the light's beam), and the
/// patch is brightly lit (cos θi = 0.77). Every rig with θi and θo arms reaches it.
pub const DEFAULT_SENTINEL_POSE: Pose =
    Pose { theta_i_deg: 40.0, phi_i_deg: 0.0, theta_o_deg: 20.0, phi_o_deg: 0.0 };

/// Brackets of the sentinel pose combined into one sentinel measurement (as the white
/// reference's). Every sample between two sentinels is divided by their interpolated value,
/// so a sentinel's noise adds to theirs about 1.7 σ_s² on average (both neighbours and the
/// first sentinel): with one bracket (σ_s ≈ a sample's σ) the error would grow ~1.6×, with
/// eight ~1.1×, with sixteen ~1.05× — measured with eight on the drift test's three seeds
/// 1.01×, 1.06× and 1.24× (that seed's drift-free run 20 % below the others), so sixteen.
/// They cost a few seconds of rig time per sentinel, on the spot (no move).
pub const SENTINEL_REPEATS: usize = 16;

/// Brackets of the run's first sentinel, the reference every ratio is taken to: its noise is
/// common to all samples (a scale error, like the calibration's), so it gets four times the
/// brackets (half the noise) — a few seconds once per run.
pub const SENTINEL_FIRST_REPEATS: usize = 4 * SENTINEL_REPEATS;

/// The `[capture]` table: what a capture measures beside the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaptureConfig {
    /// Re-measure the sentinel pose every N poses (`sentinel_every = 20`) or every so many
    /// minutes of rig time (`sentinel_every = "15 min"`); absent = no sentinels (the lamp's
    /// drift is then uncorrected). See `engine::sentinel`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sentinel_every: Option<SentinelEvery>,
    /// The sentinel pose (default `DEFAULT_SENTINEL_POSE`).
    #[serde(default = "default_sentinel_pose")]
    pub sentinel_pose: Pose,
}

fn default_sentinel_pose() -> Pose {
    DEFAULT_SENTINEL_POSE
}

impl Default for CaptureConfig {
    fn default() -> Self {
        CaptureConfig { sentinel_every: None, sentinel_pose: DEFAULT_SENTINEL_POSE }
    }
}

impl CaptureConfig {
    /// True for the default (no sentinels, the default pose): not written out.
    pub fn is_default(&self) -> bool {
        *self == CaptureConfig::default()
    }
}

/// The `[measure]` table: how a pose's frame becomes samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasureConfig {
    /// The region of interest is split into `cells` × `cells` cells, each a sample with its own
    /// (ωi, ωo) and uncertainty (`measure::cells`); 1 (default) = one sample per pose, the
    /// region's value.
    #[serde(default = "default_cells")]
    pub cells: u32,
}

/// Most cells along a side of the region of interest (`[measure] cells`).
pub const MAX_CELLS: u32 = 64;

fn default_cells() -> u32 {
    1
}

impl Default for MeasureConfig {
    fn default() -> Self {
        MeasureConfig { cells: 1 }
    }
}

impl MeasureConfig {
    /// True for the default (one sample per pose): not written out.
    pub fn is_default(&self) -> bool {
        *self == MeasureConfig::default()
    }
}

/// How often the sentinel pose is re-measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SentinelEvery {
    /// After every N measured poses (TOML: an integer, or `"N poses"`).
    Poses(u32),
    /// Before the first pose once this many minutes of rig time have passed since the last
    /// sentinel (TOML: `"M min"`).
    Minutes(f64),
}

impl std::fmt::Display for SentinelEvery {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SentinelEvery::Poses(n) => write!(f, "{n} poses"),
            SentinelEvery::Minutes(m) => write!(f, "{m} min"),
        }
    }
}

impl std::str::FromStr for SentinelEvery {
    type Err = String;
    /// `"20"`, `"20 poses"`, `"15 min"` (also `minutes`; spaces optional).
    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim();
        let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
        let (num, unit) = (t[..split].trim(), t[split..].trim());
        let bad =
            || format!("{s:?} is not a number of poses (20, \"20 poses\") or minutes (\"15 min\")");
        match unit {
            "" | "poses" | "pose" => {
                num.parse::<u32>().map(SentinelEvery::Poses).map_err(|_| bad())
            }
            "min" | "minutes" | "minute" => {
                num.parse::<f64>().map(SentinelEvery::Minutes).map_err(|_| bad())
            }
            _ => Err(bad()),
        }
    }
}

impl Serialize for SentinelEvery {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            SentinelEvery::Poses(n) => s.serialize_u32(*n),
            SentinelEvery::Minutes(_) => s.serialize_str(&self.to_string()),
        }
    }
}

impl<'de> Deserialize<'de> for SentinelEvery {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = SentinelEvery;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a number of poses (20) or a string such as \"20 poses\" or \"15 min\"")
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<SentinelEvery, E> {
                u32::try_from(v)
                    .map(SentinelEvery::Poses)
                    .map_err(|_| E::custom(format!("{v} is not a number of poses (0 … 2³²−1)")))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<SentinelEvery, E> {
                self.visit_i64(i64::try_from(v).unwrap_or(-1))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<SentinelEvery, E> {
                v.parse().map_err(E::custom)
            }
        }
        d.deserialize_any(V)
    }
}

impl SimNoise {
    /// The noise level as a number: 0 when off, 1 when on.
    pub fn level(self) -> f64 {
        match self {
            SimNoise::Off => 0.0,
            SimNoise::On => 1.0,
            SimNoise::Level(l) => l,
        }
    }
}

impl Serialize for SimNoise {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            SimNoise::Off => s.serialize_bool(false),
            SimNoise::On => s.serialize_bool(true),
            SimNoise::Level(l) => s.serialize_f64(*l),
        }
    }
}

impl<'de> Deserialize<'de> for SimNoise {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = SimNoise;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("true, false or a noise level (a number ≥ 0)")
            }
            fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<SimNoise, E> {
                Ok(if v { SimNoise::On } else { SimNoise::Off })
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<SimNoise, E> {
                Ok(SimNoise::Level(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<SimNoise, E> {
                Ok(SimNoise::Level(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<SimNoise, E> {
                Ok(SimNoise::Level(v as f64))
            }
        }
        d.deserialize_any(V)
    }
}
