//! accuracy: error of a measured run or a fitted material against a ground-truth BRDF — the
//! figures the demo prints and the trade-off study charts (DESIGN §8). Owns the validation set
//! of directions and the error metrics; it knows nothing of how the data were taken.

use gonio_brdf::Brdf;

use crate::pose::Pose;
use crate::sample::Sample;

/// A dense validation set over the hemisphere pair, isotropic: θi, θo from 2.5° to
/// `max_theta_deg` in `step_deg` steps, φd from 0° to 180° in `step_deg` steps.
pub fn validation_poses(max_theta_deg: f64, step_deg: f64) -> Vec<Pose> {
    let step = step_deg.max(0.5);
    let thetas: Vec<f64> =
        (0..).map(|k| 2.5 + k as f64 * step).take_while(|t| *t <= max_theta_deg).collect();
    let phis: Vec<f64> = (0..).map(|k| k as f64 * step).take_while(|p| *p <= 180.0).collect();
    let mut out = Vec::with_capacity(thetas.len() * thetas.len() * phis.len());
    for &ti in &thetas {
        for &to in &thetas {
            for &pd in &phis {
                out.push(Pose::new(ti, 0.0, to, pd));
            }
        }
    }
    out
}

/// RMS relative error of f·cos θi (per channel, pooled) of `model` against `truth` over `poses`:
/// √(mean ((f_m − f_t) / f_t)²) with f·cos θi on both sides (the cosine cancels in the ratio
/// but keeps the metric's name honest: it weights nothing, it is relative). Poses where the
/// truth is 0 are skipped.
pub fn rms_relative_error(model: &dyn Brdf, truth: &dyn Brdf, poses: &[Pose]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for p in poses {
        let (wi, wo) = (p.wi(), p.wo());
        let (fm, ft) = (model.eval(wi, wo), truth.eval(wi, wo));
        for c in 0..3 {
            let t = ft[c] * wi.z;
            if t > 0.0 && t.is_finite() {
                let r = (fm[c] * wi.z - t) / t;
                if r.is_finite() {
                    sum += r * r;
                    n += 1;
                }
            }
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}

/// RMS relative error of measured samples against `truth` at their actual angles (unflagged
/// samples only), and the fraction of values within 3 of their standard errors against
/// absolute truth (`Sample::std_total`: the whole budget).
pub fn sample_error(samples: &[Sample], truth: &dyn Brdf) -> SampleError {
    sample_error_calibrated(samples, truth, [0.0; 3])
}

/// As [`sample_error`]; for samples without a budget (runs written before it was kept) the
/// run's calibration scale error is taken in: √(σ² + (ε_c·f)²) (`Calibration::total_std`), ε_c
/// from `Calibration::scale_std_rel`. A sample with a budget has it in `std_total` already.
pub fn sample_error_calibrated(
    samples: &[Sample],
    truth: &dyn Brdf,
    scale_std_rel: [f64; 3],
) -> SampleError {
    let (mut sum, mut n, mut within) = (0.0, 0usize, 0usize);
    for s in samples.iter().filter(|s| s.flags == 0) {
        let f = truth.eval(s.measured.wi(), s.measured.wo());
        for (c, ((&t, &v), &own)) in f.iter().zip(&s.brdf).zip(&s.std).enumerate() {
            let e = if s.budget.is_known() {
                s.std_total()[c]
            } else {
                own.hypot(scale_std_rel[c] * v)
            };
            if t > 0.0 {
                let r = (v - t) / t;
                sum += r * r;
                n += 1;
                if (v - t).abs() <= 3.0 * e {
                    within += 1;
                }
            }
        }
    }
    SampleError {
        rms_relative: if n == 0 { f64::NAN } else { (sum / n as f64).sqrt() },
        within_3_sigma: if n == 0 { f64::NAN } else { within as f64 / n as f64 },
        values: n,
    }
}

/// Error of measured samples against the truth.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SampleError {
    pub rms_relative: f64,
    pub within_3_sigma: f64,
    pub values: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_brdf::Material;

    #[test]
    fn a_model_has_no_error_against_itself_and_a_scaled_one_has_the_scale() {
        let m = Material::preset("red-plastic").unwrap();
        let poses = validation_poses(80.0, 10.0);
        assert_eq!(rms_relative_error(&m, &m, &poses), 0.0);
        struct Scaled<'a>(&'a Material, f64);
        impl Brdf for Scaled<'_> {
            fn eval(&self, wi: glam::DVec3, wo: glam::DVec3) -> [f64; 3] {
                self.0.eval(wi, wo).map(|v| v * self.1)
            }
        }
        let e = rms_relative_error(&Scaled(&m, 1.05), &m, &poses);
        assert!((e - 0.05).abs() < 1e-12, "{e}");
    }
}
