//! The default rig (DESIGN.md §4) twice: as the commented TOML `gonio init` writes, and as a
//! value; and the four-axis default (`gonio init --axes 4`: the same rig with a sample rotation
//! stage on ID 4). Tests parse each text and compare it with its value, so they cannot drift.

use crate::camera::CommandSettings;

use super::types::{
    AxisConfig, AxisMode, BusConfig, CameraBackend, CameraConfig, Coordinate, LightConfig,
    RigConfig, SampleConfig, SimConfig, SimNoise, DEFAULT_CALIBRATION_MAX_AGE_H,
};

/// The limits and profile of a default azimuth axis (the camera turntable, the sample stage):
/// any azimuth, with half a turn more each side so that a move can take the short way round.
macro_rules! azimuth_travel {
    () => {
        r#"soft_min_deg = -180.0
soft_max_deg = 540.0
mode = "extended"
profile_velocity_deg_s = 60.0
profile_accel_deg_s2 = 120.0
settle_ms = 150.0
"#
    };
}

const DEFAULT_CONFIG_TOML: &str = concat!(
    r#"# gonio rig config — the default rig (light arm, camera arm, camera turntable, light).
# Angles are degrees in the sample frame: z is the sample normal, x is azimuth 0. Every axis
# angle is the coordinate's angle at the arm; the motor turns `ticks_per_deg * 360 / 4096`
# times as far (3.0 for a 3:1 belt).

# Poses whose light and camera directions are closer than this are unreachable: the camera
# blocks the light and the arms collide.
min_separation_deg = 10.0
# Poses with θi or θo beyond this are unreachable (grazing: the patch is seen edge-on).
max_theta_deg = 80.0

[bus]
# "sim" runs the built-in simulated rig in-process; a real rig names its adapter, e.g.
# "/dev/ttyUSB0" (then the [sim] table is ignored).
port = "sim"
baud = 1000000               # bit/s; an X-series rate (9600 … 4500000)
adapter_latency_ms = 1.0     # USB latency timer (FTDI default 16 ms; set it to 1 ms)
return_delay_us = 500.0      # the servos' Return Delay Time (factory default 500 µs)
retries = 3                  # retries of a corrupted or timed-out transaction

# One [[axis]] per servo. coordinate: theta_i | phi_i | theta_o | phi_o | sample_phi.
# mode: position (one motor turn, ticks 0…4095) | extended (±256 turns).
# Soft limits are checked before any Goal Position is sent. Profile velocity/acceleration are
# at the arm (°/s, °/s²) and are rounded to the servo's units (0.229 rpm, 214.577 rev/min²) at
# the motor; acceleration 0 gives a rectangular velocity profile.
# Optional per axis, for the uncertainty budget's angle part: repeatability_deg (1σ the encoder
# does not see) and backlash_deg (full play between encoder and arm); both default to 0.

[[axis]]
name = "light-arm"           # sets θi in the plane φi = 0; negative angles are the far side
id = 1
coordinate = "theta_i"
ticks_per_deg = 34.13333333333333   # 4096 · 3 / 360: 3:1 belt
zero_ticks = 0               # motor position at θi = 0
sign = 1
soft_min_deg = -85.0
soft_max_deg = 85.0          # ±255° at the motor: needs extended-position mode
mode = "extended"
profile_velocity_deg_s = 30.0
profile_accel_deg_s2 = 60.0
settle_ms = 200.0

[[axis]]
name = "camera-arm"
id = 2
coordinate = "theta_o"
ticks_per_deg = 34.13333333333333   # 3:1 belt
zero_ticks = 1024
sign = 1
soft_min_deg = 0.0
soft_max_deg = 85.0          # motor 1024 … 3925: fits one turn
mode = "position"
profile_velocity_deg_s = 30.0
profile_accel_deg_s2 = 60.0
settle_ms = 200.0

[[axis]]
name = "camera-turntable"    # φo about the sample normal
id = 3
coordinate = "phi_o"
ticks_per_deg = 11.377777777777778  # 4096 / 360: direct drive
zero_ticks = 0
sign = 1
# Any azimuth is reachable; the extra half turn each side lets a move take the short way
# round (the cable allows two turns in all).
"#,
    azimuth_travel!(),
    r#"
[light]
id = 10                      # the light controller on the same bus
intensity = 1.0              # fraction of full LED drive
distance_mm = 500.0          # sample centre to the light

[camera]
backend = "sim"              # "sim", or "command" with e.g.
# command = "gphoto2 --set-config shutterspeed={exposure_us} --capture-image-and-download --filename {out}"
distance_mm = 400.0          # sample centre to the pinhole
exposure_min_us = 100.0
exposure_max_us = 2000000.0
# A "command" camera runs the program once per frame (no shell); it writes a 16-bit PNG or
# TIFF at {out}. What gonio cannot learn from the file is said here (the "sim" camera knows
# its sensor and ignores these):
# max_dn = 4095              # full scale of the image, DN. 65535 (the default) for full 16-bit
#                            # data; 4095 for 12-bit data stored right-aligned in a 16-bit file
#                            # (libcamera --raw, most machine-vision tools); 16383 for 14-bit.
#                            # A pixel above it is refused; clipping below it is found from the
#                            # data (pixels piled up at one value) and flagged.
# roi = { x = 900, y = 600, w = 64, h = 64 }   # pixels of the image that see the patch
#                            # (default: the whole image)
# timeout_s = 30.0           # a frame may take this long beyond its exposure, then it is killed
# extension = "png"          # of {out}: png, tif or tiff (some tools choose the format by it)
# dark_hint_dn = 64.0        # the black level, DN, if known (measured dark frames replace it)
# read_noise_dn = 0.6        # read noise, DN RMS, if known (informational)

[sample]
size_mm = 20.0               # edge of the measured square patch
white_reference_albedo = 0.99
calibration_max_age_h = 24.0 # oldest stored calibration (`gonio calibrate --out`) a capture uses

[sim]
material = "red-plastic"     # a preset name or a material file
noise = true                 # true, false, or a level (1.0 = the default sensor)
faults = ""                  # fault-injection spec of the simulated bus; "" = none
seed = 1
# Lamp drift of the simulated light (off unless given), in % and hours: a warm-up transient,
# a slow exponential, a linear rate and a seeded random walk, e.g.
# light_drift = { warmup_pct = 1.5, warmup_h = 0.1, exp_pct = -2.0, exp_h = 3.0, walk_pct_per_sqrt_h = 0.3, seed = 7 }
# light_drift = { rate_pct_per_h = 2.0 }

# [capture]
# A lamp drifts over a run. With sentinel_every the rig re-measures one fixed sentinel pose
# right after calibration, every N poses (or "15 min" of rig time) and at the end, and corrects
# the samples between two sentinels by their interpolated ratio (off unless given).
# sentinel_every = 20
# sentinel_pose = { theta_i_deg = 40.0, phi_i_deg = 0.0, theta_o_deg = 20.0, phi_o_deg = 0.0 }

# [measure]
# Every pixel a sample: the region of interest split into cells × cells cells, each a sample
# at its own angles (the patch point it sees) with its own uncertainty (1 = one per pose).
# cells = 8
"#
);

/// The four-axis default's sample rotation stage, inserted before `[light]`.
const SAMPLE_STAGE_TOML: &str = concat!(
    r#"[[axis]]
name = "sample-stage"        # turns the sample about its normal (a sample rotation stage)
id = 4
coordinate = "sample_phi"
ticks_per_deg = 11.377777777777778  # 4096 / 360: direct drive
zero_ticks = 0
sign = 1
# A positive angle s turns the sample counter-clockwise seen from above: a direction at
# azimuth α on the sample (its tangent, for an anisotropic one) is at rig azimuth α + s.
# Poses are in the sample's frame; the stage turns the sample so that the light arm's plane
# (φ = 0 on the rig) holds the pose's φi. The extra half turn each side lets a move take the
# short way round.
"#,
    azimuth_travel!(),
    r#"
"#
);

/// The commented default config that `gonio init` writes.
pub fn default_config_toml() -> &'static str {
    DEFAULT_CONFIG_TOML
}

/// Axis counts `gonio init --axes` writes.
pub const DEFAULT_AXES: [u8; 2] = [3, 4];

/// The commented default config with `axes` servo axes: 3 is [`default_config_toml`]; 4 adds
/// the sample rotation stage (ID 4, `sample_phi`). `None` for another count.
pub fn default_config_toml_axes(axes: u8) -> Option<String> {
    match axes {
        3 => Some(DEFAULT_CONFIG_TOML.to_string()),
        4 => {
            let at = DEFAULT_CONFIG_TOML.find("[light]")?;
            let text = format!(
                "{}{SAMPLE_STAGE_TOML}{}",
                &DEFAULT_CONFIG_TOML[..at],
                &DEFAULT_CONFIG_TOML[at..]
            );
            Some(text.replacen(
                "(light arm, camera arm, camera turntable, light)",
                "(light arm, camera arm, camera turntable, sample rotation\n# stage, light)",
                1,
            ))
        }
        _ => None,
    }
}

/// The value of [`default_config_toml_axes`]`(4)`.
pub(super) fn default_rig_four_axes() -> RigConfig {
    let mut rig = default_rig();
    rig.axes.push(AxisConfig {
        name: "sample-stage".to_string(),
        id: 4,
        coordinate: Coordinate::SamplePhi,
        ..rig.axes[2].clone()
    });
    rig
}

pub(super) fn default_rig() -> RigConfig {
    let arm = |name: &str, id: u8, coordinate, zero_ticks, soft_min_deg, mode| AxisConfig {
        name: name.to_string(),
        id,
        coordinate,
        ticks_per_deg: 4096.0 * 3.0 / 360.0,
        zero_ticks,
        sign: 1,
        soft_min_deg,
        soft_max_deg: 85.0,
        mode,
        profile_velocity_deg_s: 30.0,
        profile_accel_deg_s2: 60.0,
        settle_ms: 200.0,
        repeatability_deg: 0.0,
        backlash_deg: 0.0,
    };
    RigConfig {
        min_separation_deg: 10.0,
        max_theta_deg: 80.0,
        bus: BusConfig {
            port: "sim".to_string(),
            baud: 1_000_000,
            adapter_latency_ms: 1.0,
            return_delay_us: 500.0,
            retries: 3,
        },
        axes: vec![
            arm("light-arm", 1, Coordinate::ThetaI, 0, -85.0, AxisMode::Extended),
            arm("camera-arm", 2, Coordinate::ThetaO, 1024, 0.0, AxisMode::Position),
            AxisConfig {
                name: "camera-turntable".to_string(),
                id: 3,
                coordinate: Coordinate::PhiO,
                ticks_per_deg: 4096.0 / 360.0,
                zero_ticks: 0,
                sign: 1,
                soft_min_deg: -180.0,
                soft_max_deg: 540.0,
                mode: AxisMode::Extended,
                profile_velocity_deg_s: 60.0,
                profile_accel_deg_s2: 120.0,
                settle_ms: 150.0,
                repeatability_deg: 0.0,
                backlash_deg: 0.0,
            },
        ],
        light: LightConfig { id: 10, intensity: 1.0, distance_mm: 500.0 },
        camera: CameraConfig {
            backend: CameraBackend::Sim,
            command: None,
            distance_mm: 400.0,
            exposure_min_us: 100.0,
            exposure_max_us: 2_000_000.0,
            device: CommandSettings::default(),
        },
        sample: SampleConfig {
            size_mm: 20.0,
            white_reference_albedo: 0.99,
            calibration_max_age_h: DEFAULT_CALIBRATION_MAX_AGE_H,
        },
        sim: SimConfig {
            material: "red-plastic".to_string(),
            noise: SimNoise::On,
            faults: String::new(),
            seed: 1,
            light_drift: Default::default(),
        },
        capture: Default::default(),
        measure: Default::default(),
    }
}
