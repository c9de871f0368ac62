//! The rig config → the simulator's `RigSpec`: axes (ID, coordinate, gear, zero, sign, mode),
//! light, geometry, baud, return delay and the `[sim]` table (material, noise level, faults,
//! seed, lamp drift). Owns only the mapping; the config's shape is `config`'s, the simulator gonio-sim's.

use gonio_brdf::{Material, MaterialError};
use gonio_sim::{AxisSpec, FaultParseError, FaultSpec, RigSpec, SimError};

use crate::config::{AxisMode, Coordinate, RigConfig, SimNoise};

/// Why a config cannot be simulated; each names the config field. (The inner error is part of
/// the message, not a `source`, so `{:#}` chains print it once.)
#[derive(Debug, thiserror::Error)]
pub enum SimSpecError {
    #[error("sim.material: {0}")]
    Material(MaterialError),
    #[error("sim.faults: {0}")]
    Faults(FaultParseError),
    #[error("sim.noise: {0} is not a noise level (a finite number ≥ 0)")]
    Noise(f64),
    #[error("the simulated rig cannot be built from this config: {0}")]
    Spec(SimError),
}

impl From<MaterialError> for SimSpecError {
    fn from(e: MaterialError) -> Self {
        SimSpecError::Material(e)
    }
}

impl From<FaultParseError> for SimSpecError {
    fn from(e: FaultParseError) -> Self {
        SimSpecError::Faults(e)
    }
}

impl From<SimError> for SimSpecError {
    fn from(e: SimError) -> Self {
        SimSpecError::Spec(e)
    }
}

fn coordinate(c: Coordinate) -> gonio_sim::Coordinate {
    match c {
        Coordinate::ThetaI => gonio_sim::Coordinate::ThetaI,
        Coordinate::PhiI => gonio_sim::Coordinate::PhiI,
        Coordinate::ThetaO => gonio_sim::Coordinate::ThetaO,
        Coordinate::PhiO => gonio_sim::Coordinate::PhiO,
        Coordinate::SamplePhi => gonio_sim::Coordinate::SamplePhi,
    }
}

/// The simulated twin of the rig `config` describes. Arms rest at angle 0 (or the nearest soft
/// limit). A noise level l > 0 scales the shot and read noise standard deviations by l.
pub fn sim_spec(config: &RigConfig) -> Result<RigSpec, SimSpecError> {
    let mut spec = RigSpec::default_rig();
    spec.baud = config.bus.baud;
    spec.return_delay_us = config.bus.return_delay_us;
    spec.axes = config
        .axes
        .iter()
        .map(|a| AxisSpec {
            id: a.id,
            name: a.name.clone(),
            coordinate: coordinate(a.coordinate),
            gear_ratio: a.gear_ratio(),
            zero_ticks: a.zero_ticks,
            sign: a.sign as f64,
            operating_mode: match a.mode {
                AxisMode::Position => 3,
                AxisMode::Extended => 4,
            },
            initial_deg: 0.0_f64
                .clamp(a.soft_min_deg.min(a.soft_max_deg), a.soft_max_deg.max(a.soft_min_deg)),
            // The drive's imperfections as the config states them for the budget: the play
            // between encoder and arm, and the arm's own repeatability the encoder does not
            // see (the simulated motor stops on its goal tick, which the encoder reads).
            backlash_deg: a.backlash_deg,
            repeatability_ticks: 0.0,
            arm_repeatability_deg: a.repeatability_deg,
            position_limits: None,
        })
        .collect();
    spec.light.id = config.light.id;
    spec.light.drift = config.sim.light_drift.clone();
    spec.geometry.light_distance_mm = config.light.distance_mm;
    spec.geometry.camera_distance_mm = config.camera.distance_mm;
    spec.geometry.sample_size_mm = config.sample.size_mm;
    spec.material = Material::resolve(&config.sim.material)?;
    spec.faults = config.sim.faults.parse::<FaultSpec>()?;
    spec.seed = config.sim.seed;
    match config.sim.noise {
        SimNoise::Off => spec.noise = false,
        SimNoise::On => spec.noise = true,
        SimNoise::Level(l) if !(l.is_finite() && l >= 0.0) => return Err(SimSpecError::Noise(l)),
        SimNoise::Level(0.0) => spec.noise = false,
        SimNoise::Level(l) => {
            // Shot-noise sd in DN is √(S/k): k → k/l² scales it by l; keep the full well in DN
            // (e⁻ → e⁻/l²) and scale the read noise in DN by l (e⁻ → e⁻/l).
            spec.noise = true;
            let s = &mut spec.sensor;
            s.electrons_per_dn /= l * l;
            s.full_well_e /= l * l;
            s.read_noise_e /= l;
        }
    }
    spec.validate()?;
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_config_is_the_default_simulated_rig() {
        let spec = sim_spec(&RigConfig::default_rig()).unwrap();
        let d = RigSpec::default_rig();
        assert_eq!(spec.axes.len(), d.axes.len());
        for (a, b) in spec.axes.iter().zip(&d.axes) {
            assert_eq!(
                (a.id, a.coordinate, a.zero_ticks, a.operating_mode),
                (b.id, b.coordinate, b.zero_ticks, b.operating_mode)
            );
            assert!((a.gear_ratio - b.gear_ratio).abs() < 1e-12, "{}", a.name);
            assert_eq!(a.name, b.name);
        }
        assert_eq!(
            (spec.baud, spec.light.id, spec.geometry, spec.material),
            (d.baud, d.light.id, d.geometry, d.material)
        );
    }

    #[test]
    fn bad_sim_tables_name_the_field() {
        let mut c = RigConfig::default_rig();
        c.sim.faults = "drop=3".into();
        let e = sim_spec(&c).unwrap_err().to_string();
        assert!(e.starts_with("sim.faults") && e.contains("drop=3"), "{e}");
        let mut c = RigConfig::default_rig();
        c.sim.material = "no-such-material".into();
        assert!(sim_spec(&c).unwrap_err().to_string().starts_with("sim.material"));
        let mut c = RigConfig::default_rig();
        c.sim.noise = SimNoise::Level(2.0);
        let s = sim_spec(&c).unwrap();
        let d = RigSpec::default_rig().sensor;
        assert!((s.sensor.electrons_per_dn - d.electrons_per_dn / 4.0).abs() < 1e-12);
        assert!(
            (s.sensor.full_well_e / s.sensor.electrons_per_dn - d.full_well_e / d.electrons_per_dn)
                .abs()
                < 1e-9
        );
    }

    #[test]
    fn the_drives_backlash_and_repeatability_reach_the_simulated_servos() {
        let mut c = RigConfig::default_rig();
        for (k, a) in c.axes.iter_mut().enumerate() {
            a.backlash_deg = 0.05 * (k + 1) as f64;
            a.repeatability_deg = 0.01 * (k + 1) as f64;
        }
        let spec = sim_spec(&c).unwrap();
        for (a, s) in c.axes.iter().zip(&spec.axes) {
            assert_eq!(
                (s.backlash_deg, s.arm_repeatability_deg),
                (a.backlash_deg, a.repeatability_deg)
            );
            assert_eq!(s.repeatability_ticks, 0.0, "the motor stops on its goal tick");
        }
        let exact = sim_spec(&RigConfig::default_rig()).unwrap();
        assert!(exact.axes.iter().all(|a| a.backlash_deg == 0.0 && a.arm_repeatability_deg == 0.0));
    }

    #[test]
    fn light_drift_is_passed_to_the_simulated_light_and_off_by_default() {
        assert!(sim_spec(&RigConfig::default_rig()).unwrap().light.drift.is_off());
        let text = crate::config::default_config_toml().replace(
            "seed = 1\n",
            "seed = 1\nlight_drift = { rate_pct_per_h = 2.0, walk_pct_per_sqrt_h = 0.3, seed = 7 }\n",
        );
        let c = RigConfig::from_toml_str(&text, "rig.toml").unwrap();
        let d = sim_spec(&c).unwrap().light.drift;
        assert_eq!((d.rate_pct_per_h, d.walk_pct_per_sqrt_h, d.seed), (2.0, 0.3, 7));
        let bad = text.replace("rate_pct_per_h = 2.0", "exp_pct = 1.0");
        let e = RigConfig::from_toml_str(&bad, "rig.toml").unwrap_err().to_string();
        assert!(e.contains("sim.light_drift.exp_h") && e.contains("rig.toml"), "{e}");
        let typo = text.replace("rate_pct_per_h", "rate_pct");
        let e = RigConfig::from_toml_str(&typo, "rig.toml").unwrap_err().to_string();
        assert!(e.contains("rate_pct"), "{e}");
    }
}
