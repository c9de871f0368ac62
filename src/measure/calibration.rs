//! White-reference calibration (DESIGN.md §5): the rig constant from a measured white reference
//! of known albedo, stored in the run file as JSON, the conversion of a pose's signal rate into
//! a BRDF value with the pose's own error, and the run-wide scale error kept apart from it.
//! Mounting the reference is the rig's job.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::PoseMeasurement;
use crate::pose::Pose;
use crate::sample::flags;

/// The rig's radiometric constant, per channel, from a white reference.
///
/// With S = g·t·L + dark and L = f·E, E = I cos θi / d², a Lambertian white of albedo ρw gives
/// the rate rw = (Sw − dark)/tw = K · (ρw/π) · cos θw with K = g·I/d². Then for a sample
///
///   f = r / (K cos θi) = [r / rw] · (ρw/π) · (cos θw / cos θi),
///
/// the formula of DESIGN.md §5: gain, intensity and distance cancel. K is in DN/s per (1/sr):
/// the signal rate a BRDF of 1/sr would give at normal incidence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// K per channel, DN·sr/s.
    pub rig_constant: [f64; 3],
    /// Standard error of K per channel (from the white frames' noise and the albedo's error, and
    /// the white pose's angle error where it is known: `with_white_angle_std`).
    pub rig_constant_std: [f64; 3],
    /// The white reference's measured signal rate rw, DN/s, and its standard error.
    pub white_signal_rate: [f64; 3],
    pub white_signal_std: [f64; 3],
    /// Albedo ρw of the white reference per channel and its standard error (0 if unknown).
    pub albedo: [f64; 3],
    pub albedo_std: [f64; 3],
    /// Actual (encoder) angles of the white measurement: θw is `theta_i_deg`, ωo,w the rest.
    pub white_pose: Pose,
    /// Exposures of the white bracket, µs.
    pub exposures_us: Vec<u32>,
    /// Rig time per frame beyond its exposure measured with the white reference, seconds
    /// (readout, transfer, a command camera's program); 0 in files written before it was kept.
    #[serde(default)]
    pub frame_overhead_s: f64,
    /// Wall-clock time of the calibration, seconds since the Unix epoch.
    pub when_unix_s: f64,
    /// The geometric check of the pixel → patch map on the white frames, taken when the rig
    /// splits frames into cells (`[measure] cells`, `cells::Cells::check_map`); absent
    /// otherwise and in files written before it was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pixel_map: Option<super::cells::MapCheck>,
}

/// Why a white measurement cannot calibrate, or a value cannot be converted.
#[derive(Debug, Error, PartialEq)]
pub enum CalibrationError {
    #[error(
        "white reference measurement is unusable: {0} — adjust the exposure bounds or the light"
    )]
    BadWhite(String),
    #[error("white reference albedo must lie in (0, 1] per channel and its error be ≥ 0, got {albedo:?} ± {albedo_std:?}")]
    BadAlbedo { albedo: [f64; 3], albedo_std: [f64; 3] },
    #[error("white reference angle θw = {theta_deg}° is not usable (needs cos θw > 0.05)")]
    BadWhiteAngle { theta_deg: f64 },
    #[error(
        "cos θi = {cos_theta_i} is not usable for a BRDF value (needs a light above the sample)"
    )]
    BadIncidence { cos_theta_i: f64 },
}

impl Calibration {
    /// Builds the calibration from a white-reference measurement taken at `white_pose` (actual
    /// angles). Refuses measurements flagged saturated, under the noise floor, with too few
    /// frames, clipped or nonlinear (a white reference the data do not trust would scale the
    /// whole run), non-positive rates, grazing θw and albedos outside (0, 1].
    pub fn from_white(
        white: &PoseMeasurement,
        white_pose: Pose,
        albedo: [f64; 3],
        albedo_std: [f64; 3],
    ) -> Result<Self, CalibrationError> {
        let refused = flags::SATURATED
            | flags::UNDER_NOISE
            | flags::FEW_FRAMES
            | flags::CLIPPED
            | flags::NONLINEAR;
        let bad_flags = white.flags & refused;
        if bad_flags != 0 {
            return Err(CalibrationError::BadWhite(describe_flags(bad_flags)));
        }
        if let Some(c) =
            (0..3).find(|&c| !(white.signal_rate[c].is_finite() && white.signal_rate[c] > 0.0))
        {
            return Err(CalibrationError::BadWhite(format!(
                "channel {c} signal rate is {} DN/s",
                white.signal_rate[c]
            )));
        }
        if !(0..3).all(|c| {
            albedo[c] > 0.0 && albedo[c] <= 1.0 && albedo_std[c] >= 0.0 && albedo_std[c].is_finite()
        }) {
            return Err(CalibrationError::BadAlbedo { albedo, albedo_std });
        }
        let cos_w = white_pose.theta_i_deg.to_radians().cos();
        if !(cos_w.is_finite() && cos_w > 0.05) {
            return Err(CalibrationError::BadWhiteAngle { theta_deg: white_pose.theta_i_deg });
        }
        let k: [f64; 3] = std::array::from_fn(|c| {
            white.signal_rate[c] / (albedo[c] / std::f64::consts::PI * cos_w)
        });
        let k_std: [f64; 3] = std::array::from_fn(|c| {
            let rel = (white.std[c] / white.signal_rate[c]).hypot(albedo_std[c] / albedo[c]);
            k[c] * rel
        });
        let when_unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        Ok(Self {
            rig_constant: k,
            rig_constant_std: k_std,
            white_signal_rate: white.signal_rate,
            white_signal_std: white.std,
            albedo,
            albedo_std,
            white_pose,
            exposures_us: white.exposures_us.clone(),
            frame_overhead_s: white.frame_overhead_s,
            when_unix_s,
            pixel_map: None,
        })
    }

    /// The calibration with the white pose's angle error counted: θw is known to σθ
    /// (`theta_std_deg`, the light arm's error about its reading), and K = rw / ((ρw/π) cos θw)
    /// moves by δK/K = tan θw · δθ, so per channel
    ///
    ///   σK/K = √((σrw/rw)² + (σρ/ρ)² + (tan θw · σθ)²),
    ///
    /// σθ in radians — one more part of the scale error common to the whole run
    /// ([`scale_std_rel`](Self::scale_std_rel)). Negative or non-finite σθ counts 0.
    pub fn with_white_angle_std(mut self, theta_std_deg: f64) -> Self {
        let s = if theta_std_deg.is_finite() && theta_std_deg > 0.0 { theta_std_deg } else { 0.0 };
        let tan = self.white_pose.theta_i_deg.to_radians().tan();
        for c in 0..3 {
            let noise = self.white_signal_std[c] / self.white_signal_rate[c];
            let albedo = self.albedo_std[c] / self.albedo[c];
            let angle = tan * s.to_radians();
            self.rig_constant_std[c] = self.rig_constant[c] * noise.hypot(albedo).hypot(angle);
        }
        self
    }

    /// f = r / (K cos θi) per channel (1/sr), and the standard error of the pose's own noise
    ///
    ///   σf = σr / (K cos θi),
    ///
    /// i.e. the error that is independent from sample to sample — what a sample's `std` and the
    /// CSV's `std_*` columns carry. The calibration's error (white-frame noise and albedo error,
    /// [`scale_std_rel`](Self::scale_std_rel)) is deliberately not folded in: it is one scale
    /// factor (1 + ε_c) common to every sample of a run, so it must not average away when many
    /// samples are combined (a fit, a table). Against absolute truth a single value's error is
    /// [`total_std`](Self::total_std). Angle errors (encoder quantization, ~0.03°) are not
    /// included.
    pub fn brdf(
        &self,
        signal_rate: [f64; 3],
        std: [f64; 3],
        cos_theta_i: f64,
    ) -> Result<([f64; 3], [f64; 3]), CalibrationError> {
        if !(cos_theta_i.is_finite() && cos_theta_i > 0.0) {
            return Err(CalibrationError::BadIncidence { cos_theta_i });
        }
        let f: [f64; 3] =
            std::array::from_fn(|c| signal_rate[c] / (self.rig_constant[c] * cos_theta_i));
        let s: [f64; 3] = std::array::from_fn(|c| std[c] / (self.rig_constant[c] * cos_theta_i));
        Ok((f, s))
    }

    /// The calibration's relative scale error per channel, ε_c = σK/K (white-frame noise and
    /// albedo error in quadrature; dimensionless). Every BRDF value of the run is off by the
    /// same factor (1 + ε_c) in channel c; the channels' errors are independent of each other
    /// (the white frames' noise is per channel; an albedo error is taken per channel too).
    pub fn scale_std_rel(&self) -> [f64; 3] {
        std::array::from_fn(|c| self.rig_constant_std[c] / self.rig_constant[c])
    }

    /// A single value's standard error against absolute truth: its own noise `std` and the
    /// calibration's scale error in quadrature, √(σ² + (ε_c·f)²) per channel (1/sr). Right
    /// for one value on its own; for many values of one run combined, carry ε_c separately.
    pub fn total_std(&self, f: [f64; 3], std: [f64; 3]) -> [f64; 3] {
        let eps = self.scale_std_rel();
        std::array::from_fn(|c| std[c].hypot(eps[c] * f[c]))
    }

    /// The calibration as the run store keeps it (`RunStore::calibration`'s JSON).
    pub fn from_stored(value: &serde_json::Value) -> Result<Self, serde_json::Error> {
        Self::deserialize(value)
    }

    /// `brdf` of a measurement taken at `actual` (encoder) angles.
    pub fn brdf_at(
        &self,
        m: &PoseMeasurement,
        actual: &Pose,
    ) -> Result<([f64; 3], [f64; 3]), CalibrationError> {
        self.brdf(m.signal_rate, m.std, actual.wi().z)
    }
}

/// Readable names of the quality flag bits set in `bits`.
pub fn describe_flags(bits: u32) -> String {
    let names = [
        (flags::FEW_FRAMES, "fewer valid frames than wanted"),
        (flags::SATURATED, "saturated even at the shortest exposure"),
        (flags::UNDER_NOISE, "under the noise floor even at the longest exposure"),
        (flags::OCCLUDED, "light occluded"),
        (flags::POSITION_WARNING, "position warning"),
        (
            flags::CLIPPED,
            "pixels piled up at one value below the configured full scale (clipped: is [camera] \
             max_dn too high, e.g. 65535 for 12-bit data?)",
        ),
        (
            flags::NONLINEAR,
            "the bracket's frames disagree beyond their noise (nonlinear or clipped response)",
        ),
        (
            flags::PATCH_MODEL,
            "the patch is not a quartic surface within its noise (structure finer than the \
             patch): the patch estimate's model error is not bounded",
        ),
        (
            flags::ANGLE_UNBOUNDED,
            "the angle errors' effect is not bounded (the value's slope lies where the patch \
             does not look: a grazing arm)",
        ),
        (flags::NO_VALUE, "no value: the calibration refused it (light at or below the horizon)"),
    ];
    let parts: Vec<&str> = names.iter().filter(|(b, _)| bits & b != 0).map(|(_, n)| *n).collect();
    if parts.is_empty() {
        "no flags".into()
    } else {
        parts.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn white(rate: [f64; 3], std: [f64; 3], flags: u32) -> PoseMeasurement {
        PoseMeasurement {
            signal_rate: rate,
            std,
            flags,
            exposures_us: vec![1000, 4000],
            frames: 2,
            dark_frames: 0,
            valid_frames: [2; 3],
            patch_spread: [0.0; 3],
            budget_inputs: Default::default(),
            frame_states: Vec::new(),
            frame_overhead_s: 0.02,
            rig_time: Duration::ZERO,
        }
    }

    #[test]
    fn closed_form_round_trip() {
        // Truth: K = 1e6 DN·sr/s, white ρ = 0.99 at θw = 0; a sample of f = 0.2/sr at θi = 60°
        // gives r = K f cos θi = 1e5 DN/s.
        let pose = Pose::new(0.0, 0.0, 45.0, 0.0);
        let rw = 1e6 * 0.99 / std::f64::consts::PI;
        let cal =
            Calibration::from_white(&white([rw; 3], [rw * 1e-3; 3], 0), pose, [0.99; 3], [0.0; 3])
                .unwrap();
        assert!((cal.rig_constant[0] / 1e6 - 1.0).abs() < 1e-12);
        assert!((cal.rig_constant_std[0] / 1e3 - 1.0).abs() < 1e-9);
        let (f, s) = cal.brdf([1e5; 3], [100.0; 3], 0.5).unwrap();
        assert!((f[1] / 0.2 - 1.0).abs() < 1e-12, "{f:?}");
        // The sample's own error: σf = 100/(1e6·0.5) = 2e-4.
        assert!((s[2] / 2e-4 - 1.0).abs() < 1e-9, "{s:?}");
        // The calibration's scale error separately: σK/K = 1e-3 (white noise, albedo exact) …
        assert!((cal.scale_std_rel()[0] / 1e-3 - 1.0).abs() < 1e-9);
        // … and against absolute truth: sqrt((2e-4)² + (0.2·1e-3)²) = sqrt(8e-8).
        let t = cal.total_std(f, s);
        assert!((t[1] / 8e-8f64.sqrt() - 1.0).abs() < 1e-9, "{t:?}");
        let json = serde_json::to_string(&cal).unwrap();
        assert_eq!(serde_json::from_str::<Calibration>(&json).unwrap(), cal);
        let stored = serde_json::to_value(&cal).unwrap();
        assert_eq!(Calibration::from_stored(&stored).unwrap(), cal);
    }

    #[test]
    fn albedo_error_enters_the_scale_error_in_quadrature() {
        // White noise 0.3 %, albedo 0.9 ± 0.0036 (0.4 %): ε = 0.5 %.
        let r = 1000.0;
        let cal = Calibration::from_white(
            &white([r; 3], [3.0; 3], 0),
            Pose::new(0.0, 0.0, 30.0, 0.0),
            [0.9; 3],
            [0.0036; 3],
        )
        .unwrap();
        for e in cal.scale_std_rel() {
            assert!((e / 5e-3 - 1.0).abs() < 1e-9, "{e}");
        }
    }

    #[test]
    fn the_white_poses_angle_error_enters_the_scale_error_through_tan_theta_w() {
        // White noise 0.3 %, θw = 30° known to 0.2°: tan 30° · 0.2° = 2.015e-3, in quadrature.
        let r = 1000.0;
        let cal = Calibration::from_white(
            &white([r; 3], [3.0; 3], 0),
            Pose::new(30.0, 0.0, 0.0, 0.0),
            [0.9; 3],
            [0.0; 3],
        )
        .unwrap();
        let angle = 30f64.to_radians().tan() * 0.2f64.to_radians();
        let with = cal.clone().with_white_angle_std(0.2);
        for c in 0..3 {
            let want = 3e-3f64.hypot(angle);
            assert!((with.scale_std_rel()[c] / want - 1.0).abs() < 1e-9, "{:?}", with);
        }
        // Counted once, however often it is applied; 0 (or nonsense) leaves the white's alone.
        assert_eq!(with.clone().with_white_angle_std(0.2), with);
        assert_eq!(cal.clone().with_white_angle_std(f64::NAN), cal);
        assert_eq!(with.rig_constant, cal.rig_constant);
    }

    #[test]
    fn white_angle_enters_as_cosine() {
        let r = 1000.0;
        let c0 = Calibration::from_white(
            &white([r; 3], [1.0; 3], 0),
            Pose::new(0.0, 0.0, 30.0, 0.0),
            [1.0; 3],
            [0.0; 3],
        )
        .unwrap();
        let c60 = Calibration::from_white(
            &white([r; 3], [1.0; 3], 0),
            Pose::new(60.0, 0.0, 0.0, 0.0),
            [1.0; 3],
            [0.0; 3],
        )
        .unwrap();
        assert!((c60.rig_constant[0] / c0.rig_constant[0] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_inputs() {
        let p = Pose::new(0.0, 0.0, 30.0, 0.0);
        let e = Calibration::from_white(
            &white([1.0; 3], [0.1; 3], flags::SATURATED),
            p,
            [0.99; 3],
            [0.0; 3],
        );
        assert!(
            matches!(e, Err(CalibrationError::BadWhite(ref m)) if m.contains("saturated")),
            "{e:?}"
        );
        for (flag, says) in [(flags::CLIPPED, "max_dn"), (flags::NONLINEAR, "nonlinear")] {
            let e =
                Calibration::from_white(&white([1.0; 3], [0.1; 3], flag), p, [0.99; 3], [0.0; 3]);
            assert!(
                matches!(e, Err(CalibrationError::BadWhite(ref m)) if m.contains(says)),
                "{e:?}"
            );
        }
        let e =
            Calibration::from_white(&white([1.0, 0.0, 1.0], [0.1; 3], 0), p, [0.99; 3], [0.0; 3]);
        assert!(
            matches!(e, Err(CalibrationError::BadWhite(ref m)) if m.contains("channel 1")),
            "{e:?}"
        );
        let e = Calibration::from_white(&white([1.0; 3], [0.1; 3], 0), p, [1.5; 3], [0.0; 3]);
        assert!(matches!(e, Err(CalibrationError::BadAlbedo { .. })));
        let e = Calibration::from_white(
            &white([1.0; 3], [0.1; 3], 0),
            Pose::new(89.0, 0.0, 0.0, 0.0),
            [0.9; 3],
            [0.0; 3],
        );
        assert!(matches!(e, Err(CalibrationError::BadWhiteAngle { .. })));
        let cal =
            Calibration::from_white(&white([1.0; 3], [0.1; 3], 0), p, [0.9; 3], [0.0; 3]).unwrap();
        assert!(matches!(
            cal.brdf([1.0; 3], [0.0; 3], 0.0),
            Err(CalibrationError::BadIncidence { .. })
        ));
        assert!(matches!(
            cal.brdf([1.0; 3], [0.0; 3], f64::NAN),
            Err(CalibrationError::BadIncidence { .. })
        ));
    }
}
