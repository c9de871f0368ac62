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

/// Exposes radiance `l` (row-major RGB, `w` × `h`) for `t_s` seconds: per pixel and channel
/// μ = g·t·L·k electrons, their shot and read noise ([`electrons`], with `noise`; else μ capped
/// at the full well), then the ADC ([`adc`]). The frame is built in place, no buffer per pixel.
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
    let gt = spec.gain * t_s;
    let noise = noise.then(|| Noise::of(spec));
    let mut img = Image::new(w, h);
    for (px, rad) in img.pixels_mut().zip(l) {
        for (out, &radiance) in px.0.iter_mut().zip(rad) {
            let mean_e = (gt * radiance * k).max(0.0);
            let e = match &noise {
                Some(n) => n.electrons(mean_e, rng),
                None => mean_e.min(spec.full_well_e),
            };
            *out = adc(e / k + spec.dark_offset_dn);
        }
    }
    img
}

/// The 12-bit ADC: `dn` (DN, before rounding) to the nearest integer, 0…[`MAX_DN`]. Rounding
/// half up by truncation of dn + ½ (what `f64::round` gives for dn ≥ 0, without its libm call
/// on a CPU without SSE4.1); NaN reads 0.
fn adc(dn: f64) -> u16 {
    // `as` saturates: below 0 (and NaN) → 0; the min caps the top.
    ((dn + 0.5) as u16).min(MAX_DN)
}

/// Above this many electrons shot noise is drawn as N(μ, μ) — with the read noise, one normal
/// draw of their sum. Exact at the ADC's resolution: on the default sensor (5 e⁻/DN, 3 e⁻
/// read noise) the digitized value's mean and variance under the normal draw equal those of
/// Poisson + read noise within 2·10⁻⁹ relative from 20 e⁻ up (4·10⁻⁶ at 10 e⁻); the two DN
/// distributions differ by at most 0.64 % of probability at any value (Kolmogorov distance;
/// 0.21 % at 1,000 e⁻, the earlier switch) — computed exactly, Poisson pmf ⊗ normal CDF over
/// the ADC's bins. Below it the draw is Poisson's own.
const SHOT_NORMAL_E: f64 = 20.0;

/// The sensor's noise, with what every pixel shares worked out once per frame.
struct Noise {
    read_e: f64,
    read_var: f64,
    full_well_e: f64,
    /// Below this mean the full well is more than 6σ of shot noise away: μ + 6√μ < full well,
    /// i.e. μ < (√(9 + full well) − 3)².
    unclipped_below_e: f64,
}

impl Noise {
    fn of(spec: &SensorSpec) -> Self {
        let read_e = spec.read_noise_e.max(0.0);
        let fw = spec.full_well_e;
        let unclipped_below_e = ((9.0 + fw.max(0.0)).sqrt() - 3.0).powi(2);
        Noise { read_e, read_var: read_e * read_e, full_well_e: fw, unclipped_below_e }
    }

    /// Electrons read for a mean of `mean_e`: Poisson shot noise (normal above
    /// [`SHOT_NORMAL_E`]), capped at the full well, plus read noise N(0, σr²).
    fn electrons(&self, mean_e: f64, rng: &mut impl Rng) -> f64 {
        let z: f64 = rng.sample(StandardNormal);
        if mean_e > SHOT_NORMAL_E && mean_e < self.unclipped_below_e {
            // Shot N(μ, μ) and read N(0, σr²) are independent normals: one draw of their sum.
            mean_e + z * (mean_e + self.read_var).sqrt()
        } else {
            shot(mean_e, rng).min(self.full_well_e) + z * self.read_e
        }
    }
}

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

    /// Mean, variance and the correlation of neighbouring pixels and of two channels.
    fn stats(img: &Image, c: usize) -> (f64, f64, f64, f64) {
        let v: Vec<f64> = img.pixels().map(|p| f64::from(p.0[c])).collect();
        let other: Vec<f64> = img.pixels().map(|p| f64::from(p.0[(c + 1) % 3])).collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        let corr = |a: &[f64], b: &[f64]| {
            let (ma, mb) = (a.iter().sum::<f64>(), b.iter().sum::<f64>());
            let (ma, mb) = (ma / a.len() as f64, mb / b.len() as f64);
            let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
            let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
            let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
            cov / (va * vb).sqrt()
        };
        (mean, var, corr(&v[..v.len() - 1], &v[1..]), corr(&v, &other))
    }

    /// Every pixel's mean and variance against the closed form, from no light to near the full
    /// well, below and above the switch to the normal draw ([`SHOT_NORMAL_E`]): mean =
    /// μ/k + dark offset and variance = (μ + σr²)/k² + 1/12 DN² (μ = g·t·L·k electrons, Poisson
    /// shot noise, read noise σr e⁻, k e⁻/DN, the ADC's rounding). 65,536 pixels per signal and
    /// channel: the variance's standard error is 0.55 %, so the 4 % bound fails by chance only
    /// past 7σ, and a 10 % error in the gain (the mean), the read noise (the variance at low
    /// signal: 17 %) or the conversion gain (at high signal: 20 %) fails it. Neighbouring
    /// pixels and the channels are independent (|ρ| < 0.02, 5σ).
    #[test]
    fn pixel_mean_and_variance_match_the_closed_form_at_low_and_high_signal() {
        let spec = SensorSpec::default();
        let (n, t) = (256u32, 0.01);
        let k = spec.electrons_per_dn;
        let signals = [0.0, 2.0, 10.0, 19.0, 21.0, 100.0, 1000.0, 15_000.0];
        for (seed, mean_e) in signals.into_iter().enumerate() {
            let radiance = mean_e / (spec.gain * t * k);
            let l = vec![[radiance; 3]; (n * n) as usize];
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed as u64);
            let img = expose(&l, n, n, t, &spec, true, &mut rng);
            let want_mean = mean_e / k + spec.dark_offset_dn;
            let want_var = (mean_e + spec.read_noise_e.powi(2)) / (k * k) + 1.0 / 12.0;
            let se = (want_var / f64::from(n * n)).sqrt();
            for c in 0..3 {
                let (mean, var, rho_x, rho_c) = stats(&img, c);
                let at = format!("{mean_e} e, channel {c}");
                assert!((mean - want_mean).abs() < 5.0 * se, "{at}: mean {mean} vs {want_mean}");
                assert!((var / want_var - 1.0).abs() < 0.04, "{at}: var {var} vs {want_var}");
                assert!(rho_x.abs() < 0.02 && rho_c.abs() < 0.02, "{at}: ρ {rho_x}, {rho_c}");
            }
        }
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
