//! The camera's linear sensor: radiance × exposure → electrons (shot noise, full well) → DN
//! (read noise, dark offset, 12-bit ADC, saturation), seeded. S = g·t·L + dark (DESIGN.md §5).
//! Owns the conversion only; what is imaged is `render`'s.

use image::{ImageBuffer, Rgb};
use rand::Rng;
use rand_distr::{Distribution, Poisson, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::spec::SensorSpec;

/// Largest value of the 12-bit ADC.
pub const MAX_DN: u16 = 4095;

/// A frame: 12-bit values in a 16-bit RGB buffer, linear.
pub type Image = ImageBuffer<Rgb<u16>, Vec<u16>>;

/// What a client needs to know about the sensor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorInfo {
    pub width: u32,
    pub height: u32,
    /// Largest DN (4095).
    pub max_dn: u16,
    /// Black level, DN.
    pub dark_offset_dn: f64,
    /// Read noise, DN RMS (0 with noise off).
    pub read_noise_dn: f64,
    /// Full well, DN above the dark offset.
    pub full_well_dn: f64,
    /// Electrons per DN.
    pub electrons_per_dn: f64,
    /// g: DN per (W·m⁻²·sr⁻¹) per second.
    pub gain: f64,
    /// Readout time of a frame after its shutter closes, s.
    pub readout_s: f64,
    /// The next frame may expose while the previous one reads out (closing no earlier than
    /// that readout ends): a bracket costs its exposures and one readout where each exposure
    /// is at least the readout (`SensorSpec::overlapped_exposure`).
    #[serde(default)]
    pub overlapped_exposure: bool,
    /// Shot and read noise on.
    pub noise: bool,
}

impl SensorInfo {
    /// The sensor of `spec`.
    pub fn new(spec: &SensorSpec, noise: bool) -> Self {
        SensorInfo {
            width: spec.roi_px,
            height: spec.roi_px,
            max_dn: MAX_DN,
            dark_offset_dn: spec.dark_offset_dn,
            read_noise_dn: if noise { spec.read_noise_e / spec.electrons_per_dn } else { 0.0 },
            full_well_dn: spec.full_well_e / spec.electrons_per_dn,
            electrons_per_dn: spec.electrons_per_dn,
            gain: spec.gain,
            readout_s: spec.readout_ms * 1e-3,
            overlapped_exposure: spec.overlapped_exposure,
            noise,
        }
    }
}

/// Exposes radiance `l` (row-major RGB, `w` × `h`) for `t_s` seconds.
pub fn expose(
    l: &[[f64; 3]],
    w: u32,
    h: u32,
    t_s: f64,
    spec: &SensorSpec,
    noise: bool,
    rng: &mut impl Rng,
) -> Image {
    let k = spec.electrons_per_dn;
    let read_sd = spec.read_noise_e.max(0.0);
    let mut img = Image::new(w, h);
    for (px, rad) in img.pixels_mut().zip(l) {
        for (out, &radiance) in px.0.iter_mut().zip(rad) {
            let mean_e = (spec.gain * t_s * radiance * k).max(0.0);
            let e = if !noise {
                mean_e.min(spec.full_well_e)
            } else if mean_e > SHOT_NORMAL_E && mean_e + 6.0 * mean_e.sqrt() < spec.full_well_e {
                // Shot N(μ, μ) and read N(0, σr²) are independent normals: one draw of their sum.
                let z: f64 = rng.sample(StandardNormal);
                mean_e + z * (mean_e + read_sd * read_sd).sqrt()
            } else {
                let z: f64 = rng.sample(StandardNormal);
                shot(mean_e, rng).min(spec.full_well_e) + z * read_sd
            };
            let dn = (e / k + spec.dark_offset_dn).round();
            *out = dn.clamp(0.0, MAX_DN as f64) as u16;
        }
    }
    img
}

/// Above this many electrons shot noise is drawn as N(μ, μ) (skewness 1/√μ < 0.032; the ADC's
/// rounding is coarser than the difference from Poisson).
const SHOT_NORMAL_E: f64 = 1e3;

/// Photon shot noise: Poisson electrons, normal above [`SHOT_NORMAL_E`].
fn shot(mean: f64, rng: &mut impl Rng) -> f64 {
    if mean <= 0.0 {
        0.0
    } else if mean > SHOT_NORMAL_E {
        let z: f64 = rng.sample(StandardNormal);
        (mean + z * mean.sqrt()).max(0.0)
    } else {
        Poisson::new(mean).map_or(mean, |d| d.sample(rng))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noiseless_response_is_linear_then_saturates() {
        let spec = SensorSpec::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let l = [[1.0, 0.5, 0.0]];
        let img = expose(&l, 1, 1, 0.01, &spec, false, &mut rng);
        let want = |x: f64| (spec.gain * 0.01 * x + spec.dark_offset_dn).round() as u16;
        assert_eq!(img.get_pixel(0, 0).0, [want(1.0), want(0.5), want(0.0)]);
        let sat = expose(&[[100.0; 3]], 1, 1, 1.0, &spec, false, &mut rng);
        let full = (spec.full_well_e / spec.electrons_per_dn + spec.dark_offset_dn).round() as u16;
        assert_eq!(sat.get_pixel(0, 0).0, [full.min(MAX_DN); 3]);
    }

    #[test]
    fn shot_noise_variance_is_mean_over_conversion_gain() {
        let spec = SensorSpec { read_noise_e: 0.0, ..SensorSpec::default() };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 64u32;
        let l = vec![[1000.0 / (spec.gain * 0.01), 0.0, 0.0]; (n * n) as usize]; // 1000 DN signal
        let img = expose(&l, n, n, 0.01, &spec, true, &mut rng);
        let v: Vec<f64> = img.pixels().map(|p| p.0[0] as f64 - spec.dark_offset_dn).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
        // Var(DN) = mean_DN / k (+ 1/12 quantization); 4096 samples: ±~7 % at 3σ.
        let want = 1000.0 / spec.electrons_per_dn + 1.0 / 12.0;
        assert!((mean - 1000.0).abs() < 1.0, "{mean}");
        assert!((var / want - 1.0).abs() < 0.1, "var {var} want {want}");
    }
}
