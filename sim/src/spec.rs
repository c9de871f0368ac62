//! `RigSpec`: everything the simulator needs to build a rig — axes (servo ID, coordinate, gear,
//! zero, sign, drive imperfections), the light controller, geometry, sensor, noise, faults, seed
//! and baud — with `RigSpec::default_rig()` = DESIGN.md §4. Owns validation of a spec; the
//! root crate converts its own config into one (`gonio::sim_spec`).

use gonio_brdf::Material;
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::faults::FaultSpec;

/// What an axis sets (DESIGN.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coordinate {
    /// Light polar angle θi (signed: negative = far side of the normal).
    ThetaI,
    /// Light azimuth φi.
    PhiI,
    /// Camera polar angle θo (signed).
    ThetaO,
    /// Camera azimuth φo about the sample normal.
    PhiO,
    /// Sample rotation about its normal (a sample turntable).
    SamplePhi,
}

/// One servo axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// Servo ID on the bus (0–252).
    pub id: u8,
    /// Name used in fault specs and messages (e.g. `camera-turntable`; in fault specs `-` and
    /// `_` are the same).
    pub name: String,
    pub coordinate: Coordinate,
    /// Motor turns per arm turn (3 = a 3:1 belt).
    #[serde(default = "one")]
    pub gear_ratio: f64,
    /// Motor position (ticks, power-on frame) at which the arm angle is 0.
    #[serde(default)]
    pub zero_ticks: i32,
    /// +1 or −1: arm angle = sign · (ticks − zero) · 360°/4096 / gear ratio.
    #[serde(default = "one")]
    pub sign: f64,
    /// Operating Mode at power-on: 3 position, 4 extended position.
    #[serde(default = "three")]
    pub operating_mode: u8,
    /// Arm angle at power-on, degrees (where the arm rests).
    #[serde(default)]
    pub initial_deg: f64,
    /// Play between motor and arm, degrees at the arm (0 = none).
    #[serde(default)]
    pub backlash_deg: f64,
    /// Standard deviation of where a move stops, motor ticks (0 = exact); the encoder, on the
    /// motor, sees it.
    #[serde(default)]
    pub repeatability_ticks: f64,
    /// Standard deviation of where the arm stops about the motor (belt stretch, arm flex),
    /// degrees at the arm, drawn once per move; the encoder does not see it (0 = none).
    #[serde(default)]
    pub arm_repeatability_deg: f64,
    /// Min/Max Position Limit (52/48) at power-on, ticks; default 0…4095.
    #[serde(default)]
    pub position_limits: Option<(i32, i32)>,
}

fn one() -> f64 {
    1.0
}
fn three() -> u8 {
    3
}

/// The light controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LightSpec {
    /// Bus ID of the light controller.
    pub id: u8,
    /// Radiant intensity of the point source at full intensity, W/sr.
    pub intensity_w_sr: f64,
    /// How the lamp's output drifts over rig time (off by default; `light::drift_factor`).
    #[serde(skip_serializing_if = "LightDrift::is_off")]
    pub drift: LightDrift,
}

impl Default for LightSpec {
    fn default() -> Self {
        LightSpec { id: 10, intensity_w_sr: 1.0, drift: LightDrift::default() }
    }
}

/// Lamp drift: the emitted intensity is the set one times `1 + Δ(t)/100`, Δ in % the sum of a
/// warm-up transient (`warmup_pct` at t = 0, decaying with time constant `warmup_h`), a slow
/// exponential (→ `exp_pct` with time constant `exp_h`), a linear rate (`rate_pct_per_h`, the
/// "2 %/h" shorthand) and a seeded random walk (`walk_pct_per_sqrt_h`: the walk's standard
/// deviation after one hour). t is rig hours since the rig started. All zero (the default) is
/// off: exactly the undrifted intensity. The model is `light`'s.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LightDrift {
    /// Warm-up transient amplitude at t = 0, % (negative: the lamp starts dim).
    pub warmup_pct: f64,
    /// Warm-up time constant, hours (> 0 when `warmup_pct` ≠ 0).
    pub warmup_h: f64,
    /// Slow exponential: the change it reaches after many `exp_h`, %.
    pub exp_pct: f64,
    /// Its time constant, hours (> 0 when `exp_pct` ≠ 0).
    pub exp_h: f64,
    /// Linear drift, % per hour.
    pub rate_pct_per_h: f64,
    /// Random walk: standard deviation after one hour, % (grows as √t).
    pub walk_pct_per_sqrt_h: f64,
    /// Seed of the walk.
    pub seed: u64,
}

/// Largest |amplitude| of a drift term, % (beyond it the lamp is broken, not drifting).
pub const MAX_DRIFT_PCT: f64 = 50.0;
/// Longest drift time constant, hours (about a year).
pub const MAX_DRIFT_TIME_H: f64 = 1e4;

impl LightDrift {
    /// No drift at all.
    pub fn is_off(&self) -> bool {
        self.warmup_pct == 0.0
            && self.exp_pct == 0.0
            && self.rate_pct_per_h == 0.0
            && self.walk_pct_per_sqrt_h == 0.0
    }

    /// The first field out of range: (field name, why). Amplitudes finite and within ±50 %,
    /// the walk ≥ 0, a time constant finite, > 0 (when its amplitude is not 0) and ≤ 10⁴ h.
    pub fn problem(&self) -> Option<(&'static str, String)> {
        let amplitudes = [
            ("warmup_pct", self.warmup_pct),
            ("exp_pct", self.exp_pct),
            ("rate_pct_per_h", self.rate_pct_per_h),
            ("walk_pct_per_sqrt_h", self.walk_pct_per_sqrt_h),
        ];
        for (field, v) in amplitudes {
            if !v.is_finite() || v.abs() > MAX_DRIFT_PCT {
                return Some((
                    field,
                    format!("must be finite and within ±{MAX_DRIFT_PCT}, got {v}"),
                ));
            }
        }
        if self.walk_pct_per_sqrt_h < 0.0 {
            return Some(("walk_pct_per_sqrt_h", "must be ≥ 0".into()));
        }
        for (field, tau, amplitude) in
            [("warmup_h", self.warmup_h, self.warmup_pct), ("exp_h", self.exp_h, self.exp_pct)]
        {
            let ok = tau.is_finite() && tau <= MAX_DRIFT_TIME_H && (tau > 0.0 || amplitude == 0.0);
            if !ok || tau < 0.0 {
                return Some((
                    field,
                    format!("must be finite, > 0 and ≤ {MAX_DRIFT_TIME_H} h (got {tau})"),
                ));
            }
        }
        None
    }
}

/// Where things are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeometrySpec {
    /// Sample centre to light source, mm.
    pub light_distance_mm: f64,
    /// Sample centre to camera pinhole, mm.
    pub camera_distance_mm: f64,
    /// Side of the square patch the region of interest covers, mm.
    pub sample_size_mm: f64,
    /// The nearer of light and camera blocks the other when its centre is closer than this to
    /// the other's line of sight to the sample, mm.
    pub occlusion_radius_mm: f64,
}

impl Default for GeometrySpec {
    fn default() -> Self {
        GeometrySpec {
            light_distance_mm: 500.0,
            camera_distance_mm: 400.0,
            sample_size_mm: 20.0,
            occlusion_radius_mm: 30.0,
        }
    }
}

/// The camera's linear sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// The region of interest is `roi_px` × `roi_px` pixels over the patch.
    pub roi_px: u32,
    /// Response g: DN per (W·m⁻²·sr⁻¹ of radiance) per second of exposure.
    pub gain: f64,
    /// Conversion gain, electrons per DN (sets the shot noise).
    pub electrons_per_dn: f64,
    /// Full-well capacity, electrons.
    pub full_well_e: f64,
    /// Read noise, electrons RMS.
    pub read_noise_e: f64,
    /// Dark offset (black level), DN.
    pub dark_offset_dn: f64,
    /// Readout time of a frame after its shutter closes, ms.
    pub readout_ms: f64,
    /// Overlapped exposure (a global shutter with a frame store, as machine-vision cameras
    /// have): a frame may expose while the previous one reads out, closing no earlier than that
    /// readout ends. Off: a frame starts only once the previous one is read out.
    pub overlapped_exposure: bool,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec {
            roi_px: 32,
            gain: 1.5e5,
            electrons_per_dn: 5.0,
            full_well_e: 20_000.0,
            read_noise_e: 3.0,
            dark_offset_dn: 64.0,
            readout_ms: 20.0,
            // The simulated sensor is a machine-vision camera with a frame store.
            overlapped_exposure: true,
        }
    }
}

/// A whole simulated rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigSpec {
    /// Bus baud rate (bits/s); every device starts at it. Transmission takes 10 bits a byte.
    pub baud: u32,
    /// Every device's Return Delay Time at power-on, µs (2 µs steps, 0–508; factory 500).
    pub return_delay_us: f64,
    pub axes: Vec<AxisSpec>,
    pub light: LightSpec,
    pub geometry: GeometrySpec,
    pub sensor: SensorSpec,
    /// The material mounted at start.
    pub material: Material,
    /// Sensor shot and read noise on (quantization and saturation are always on).
    pub noise: bool,
    pub faults: FaultSpec,
    /// Seed of every random stream (noise, drive errors, faults).
    pub seed: u64,
}

impl Default for RigSpec {
    fn default() -> Self {
        Self::default_rig()
    }
}

/// The default rig's material: the lecture's plastic.
pub const DEFAULT_MATERIAL: &str = "red-plastic";

impl RigSpec {
    /// DESIGN.md §4, matching `gonio init`'s default config: light arm ID 1 (θi, −85…85°, 3:1,
    /// extended mode, zero tick 0), camera arm ID 2 (θo, 0…85°, 3:1, position mode, zero tick
    /// 1024), camera turntable ID 3 (φo, 1:1, extended mode, zero tick 0), light controller
    /// ID 10, 1 Mbps, 20 mm patch, light at 500 mm, camera at 400 mm.
    pub fn default_rig() -> Self {
        let axis = |id, name: &str, coordinate, gear_ratio, zero_ticks, operating_mode| AxisSpec {
            id,
            name: name.to_string(),
            coordinate,
            gear_ratio,
            zero_ticks,
            sign: 1.0,
            operating_mode,
            initial_deg: 0.0,
            backlash_deg: 0.0,
            repeatability_ticks: 0.0,
            arm_repeatability_deg: 0.0,
            position_limits: None,
        };
        let material = Material::preset(DEFAULT_MATERIAL)
            .unwrap_or(Material::Lambert(gonio_brdf::Lambert { kd: [0.5; 3] }));
        RigSpec {
            baud: 1_000_000,
            return_delay_us: 500.0,
            axes: vec![
                axis(1, "light-arm", Coordinate::ThetaI, 3.0, 0, 4),
                axis(2, "camera-arm", Coordinate::ThetaO, 3.0, 1024, 3),
                axis(3, "camera-turntable", Coordinate::PhiO, 1.0, 0, 4),
            ],
            light: LightSpec::default(),
            geometry: GeometrySpec::default(),
            sensor: SensorSpec::default(),
            material,
            noise: true,
            faults: FaultSpec::default(),
            seed: 1,
        }
    }

    /// The axis named `name`.
    pub fn axis(&self, name: &str) -> Option<&AxisSpec> {
        self.axes.iter().find(|a| a.name == name)
    }

    /// Checks IDs, ratios, distances and the sensor; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: String, why: &str| Err(SimError::Spec(format!("{field}: {why}")));
        if self.baud == 0 {
            return bad("baud".into(), "must be > 0");
        }
        if !(0.0..=508.0).contains(&self.return_delay_us) {
            return bad("return_delay_us".into(), "must be 0–508 µs");
        }
        let mut ids = vec![self.light.id];
        for (k, a) in self.axes.iter().enumerate() {
            let f = |n: &str| format!("axes[{k}] ({}).{n}", a.name);
            if a.id > gonio_protocol::MAX_DEVICE_ID {
                return bad(f("id"), "must be 0–252");
            }
            if ids.contains(&a.id) {
                return bad(f("id"), "is used by another device");
            }
            ids.push(a.id);
            if !(a.gear_ratio.is_finite() && a.gear_ratio > 0.0) {
                return bad(f("gear_ratio"), "must be finite and > 0");
            }
            if a.sign != 1.0 && a.sign != -1.0 {
                return bad(f("sign"), "must be 1 or -1");
            }
            if a.operating_mode != 3 && a.operating_mode != 4 {
                return bad(f("operating_mode"), "must be 3 (position) or 4 (extended position)");
            }
            for (n, v) in [("initial_deg", a.initial_deg), ("backlash_deg", a.backlash_deg)] {
                if !v.is_finite() || (n == "backlash_deg" && v < 0.0) {
                    return bad(f(n), "must be finite (and ≥ 0 for backlash)");
                }
            }
            for (n, v) in [
                ("repeatability_ticks", a.repeatability_ticks),
                ("arm_repeatability_deg", a.arm_repeatability_deg),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return bad(f(n), "must be finite and ≥ 0");
                }
            }
            if let Some((lo, hi)) = a.position_limits {
                if !(0..=4095).contains(&lo) || !(0..=4095).contains(&hi) || lo > hi {
                    return bad(f("position_limits"), "must be 0 ≤ min ≤ max ≤ 4095");
                }
            }
        }
        if self.light.id > gonio_protocol::MAX_DEVICE_ID {
            return bad("light.id".into(), "must be 0–252");
        }
        let pos = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::Spec(format!("{field}: must be finite and > 0 (got {v})")))
            }
        };
        let g = &self.geometry;
        pos("geometry.light_distance_mm", g.light_distance_mm)?;
        pos("geometry.camera_distance_mm", g.camera_distance_mm)?;
        pos("geometry.sample_size_mm", g.sample_size_mm)?;
        if !(g.occlusion_radius_mm.is_finite() && g.occlusion_radius_mm >= 0.0) {
            return bad("geometry.occlusion_radius_mm".into(), "must be finite and ≥ 0");
        }
        let s = &self.sensor;
        if s.roi_px == 0 || s.roi_px > 1024 {
            return bad("sensor.roi_px".into(), "must be 1–1024");
        }
        pos("sensor.gain", s.gain)?;
        pos("sensor.electrons_per_dn", s.electrons_per_dn)?;
        pos("sensor.full_well_e", s.full_well_e)?;
        let finite = (s.read_noise_e + s.dark_offset_dn + s.readout_ms).is_finite();
        if !(s.read_noise_e >= 0.0 && s.dark_offset_dn >= 0.0 && s.readout_ms >= 0.0 && finite) {
            return bad("sensor".into(), "read_noise_e, dark_offset_dn, readout_ms must be ≥ 0");
        }
        if !(self.light.intensity_w_sr.is_finite() && self.light.intensity_w_sr >= 0.0) {
            return bad("light.intensity_w_sr".into(), "must be finite and ≥ 0");
        }
        if let Some((field, why)) = self.light.drift.problem() {
            return bad(format!("light.drift.{field}"), &why);
        }
        self.material.validate("rig spec").map_err(|e| SimError::Spec(e.to_string()))?;
        self.faults.validate_axes(self.axes.iter().map(|a| a.name.as_str()))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_round_trips_through_toml_and_json_and_rejects_unknown_fields() {
        let mut spec = RigSpec::default_rig();
        spec.faults = "drop=0.1,echo,overload=camera-arm@3".parse().unwrap();
        let text = toml::to_string(&spec).unwrap();
        assert_eq!(toml::from_str::<RigSpec>(&text).unwrap(), spec);
        let json = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<RigSpec>(&json).unwrap(), spec);
        let partial: RigSpec =
            toml::from_str("seed = 9\n[geometry]\nsample_size_mm = 5.0\n").unwrap();
        assert_eq!(
            (partial.seed, partial.geometry.sample_size_mm, partial.axes.len()),
            (9, 5.0, 3)
        );
        let e = toml::from_str::<RigSpec>("[sensor]\nroi = 3\n").unwrap_err().to_string();
        assert!(e.contains("roi"), "{e}");
    }

    #[test]
    fn validation_names_the_field() {
        let mut s = RigSpec::default_rig();
        s.axes[2].id = 1;
        assert!(s.validate().unwrap_err().to_string().contains("axes[2] (camera-turntable).id"));
        let mut s = RigSpec::default_rig();
        s.geometry.camera_distance_mm = f64::NAN;
        assert!(s.validate().unwrap_err().to_string().contains("geometry.camera_distance_mm"));
        let mut s = RigSpec::default_rig();
        s.faults = "overload=wrist@1".parse().unwrap();
        assert!(s.validate().unwrap_err().to_string().contains("wrist"));
        let mut s = RigSpec::default_rig();
        s.light.drift.exp_pct = -2.0;
        assert!(s.validate().unwrap_err().to_string().contains("light.drift.exp_h"));
        s.light.drift.exp_h = 3.0;
        s.light.drift.walk_pct_per_sqrt_h = -0.1;
        assert!(s.validate().unwrap_err().to_string().contains("light.drift.walk_pct_per_sqrt_h"));
        s.light.drift.walk_pct_per_sqrt_h = f64::NAN;
        assert!(s.validate().unwrap_err().to_string().contains("light.drift.walk_pct_per_sqrt_h"));
    }
}
