//! The white calibration's σ against the simulator's closed form (issue 15): z = (K − K_true)/σ_K
//! over many seeds, on the exact drive and with the light arm's repeatability (the white pose's
//! θw then known only to it, which moves K by tan θw · δθ).

use gonio::engine;
use gonio::rig::Rig;

fn stats(z: &[f64]) -> (f64, f64) {
    let n = z.len() as f64;
    let mean = z.iter().sum::<f64>() / n;
    let sd = (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    (mean, sd)
}

/// z = (K − K_true)/σ_K per channel over `seeds` calibrations of the simulated rig (noise on),
/// K_true = g·I/d² the closed form of the simulated sensor and light, with the light arm's
/// repeatability set to `repeatability_deg`.
async fn calibration_z(seeds: u64, repeatability_deg: f64) -> [Vec<f64>; 3] {
    let mut z: [Vec<f64>; 3] = Default::default();
    for seed in 0..seeds {
        let mut config = gonio::config::RigConfig::default_rig();
        config.sim.noise = gonio::config::SimNoise::On;
        config.sim.seed = 1000 + seed;
        for a in &mut config.axes {
            a.repeatability_deg = repeatability_deg;
        }
        let mut rig = Rig::open(&config).await.unwrap();
        let spec = rig.sim().unwrap().spec().clone();
        let d_m = spec.geometry.light_distance_mm / 1000.0;
        let k_true =
            spec.sensor.gain * spec.light.intensity_w_sr * config.light.intensity / (d_m * d_m);
        let mut op = engine::default_operator(&rig);
        let (tx, _rx) = tokio::sync::broadcast::channel(64);
        let cal = engine::calibrate(&mut rig, op.as_mut(), &engine::JobControl::new(), &tx)
            .await
            .unwrap();
        for (c, z) in z.iter_mut().enumerate() {
            z.push((cal.rig_constant[c] - k_true) / cal.rig_constant_std[c]);
        }
    }
    z
}

/// The pooled spread of z over the channels.
fn pooled(z: &[Vec<f64>; 3]) -> f64 {
    let all: Vec<f64> = z.iter().flatten().copied().collect();
    stats(&all).1
}

/// Exact drive, 200 seeds: the spread of z is 1 within its sampling error (≈ 3 % pooled) —
/// the 20-seed figure of 1.25 for blue was a 1.6σ fluctuation of that estimate, not a missing
/// term (200 seeds: 1.01, 0.97, 1.00). With 0.02° of repeatability the white pose's θw is off
/// by as much, tan 30° · 0.02° = 2.0e-4 of K (as large as the frames' noise): left out, the
/// spread is √2 too large; counted (`Calibration::with_white_angle_std`), it is 1 again.
#[tokio::test(start_paused = true)]
async fn the_white_calibrations_sigma_covers_the_closed_form_with_and_without_repeatability() {
    for (seeds, repeatability, range) in [(200, 0.0, 0.93..=1.07), (60, 0.02, 0.85..=1.2)] {
        let z = calibration_z(seeds, repeatability).await;
        for (c, z) in z.iter().enumerate() {
            let (m, s) = stats(z);
            eprintln!("repeatability {repeatability}°, {seeds} seeds, channel {c}: z mean {m:+.2}, spread {s:.2}");
            assert!((0.7..=1.4).contains(&s), "channel {c}: spread {s:.2}");
            assert!(m.abs() <= 3.0 * s / (seeds as f64).sqrt(), "channel {c}: mean {m:+.2}");
        }
        let p = pooled(&z);
        eprintln!("repeatability {repeatability}°: pooled spread {p:.3}");
        assert!(range.contains(&p), "repeatability {repeatability}°: pooled spread {p:.3}");
    }
}
