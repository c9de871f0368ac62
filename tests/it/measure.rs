//! Radiometric measurement against independent truth.
//!
//! Pure part: synthetic frames with a known per-pixel rate, dark level and Gaussian noise of known
//! σ (the test's own generator): the HDR merge recovers the rate, rejects saturated and dark
//! frames, flags brackets with too few valid frames, and its standard error is honest (equal to
//! the spread of the estimate over many seeds) and falls as 1/√N.
//!
//! Simulator part (paused clock): the default simulated rig, moved over its bus with
//! gonio-protocol packets; the white reference calibrates (rig constant against g·I/d²),
//! `red-plastic` is measured over a grid of poses, and the BRDF is compared with the simulator's
//! ground truth at the actual angles: every value within 4 reported standard errors, mean z² ≈ 1
//! (the errors are honest, not generous), and within 0.5 %. Black and blinding poses terminate
//! with their flags.

// Channels index several parallel [f64; 3] arrays at once.
#![allow(clippy::needless_range_loop)]

use gonio::camera::{Camera, Frame};
use gonio::measure::{
    calibrate, hdr, measure_pose, measure_pose_from, BracketPolicy, DarkCache, DarkFrame,
    FrameState, Light, MergeSettings, PatchEstimate,
};
use gonio::pose::Pose;
use gonio::sample::flags;
use image::Rgb;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------------------------------------
// Synthetic frames

const DARK: f64 = 64.0;
const MAX_DN: u16 = 4095;

/// Standard normal deviate (Box–Muller).
fn gauss(rng: &mut impl Rng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A 32×32 frame: DARK + rate(x, y, c)·t + Gaussian noise of σ² = read² + signal/5 (shot noise
/// at 5 e⁻/DN), rounded and clipped like a 12-bit ADC.
fn synth(rate: &dyn Fn(u32, u32, usize) -> f64, t_us: u32, read: f64, rng: &mut impl Rng) -> Frame {
    let t = f64::from(t_us) * 1e-6;
    Frame::from_fn(32, 32, |x, y| {
        Rgb(std::array::from_fn(|c| {
            let s = rate(x, y, c) * t;
            let v = DARK + s + (read * read + s / 5.0).sqrt() * gauss(rng);
            v.round().clamp(0.0, f64::from(MAX_DN)) as u16
        }))
    })
}

fn dark(t_us: u32, read: f64, rng: &mut impl Rng) -> DarkFrame {
    let frames: Vec<Frame> = (0..4).map(|_| synth(&|_, _, _| 0.0, t_us, read, rng)).collect();
    DarkFrame::from_frames(t_us, &frames, tokio::time::Instant::now()).unwrap()
}

fn settings(bin: u32, estimate: PatchEstimate) -> MergeSettings {
    MergeSettings {
        saturation_dn: 0.95 * f64::from(MAX_DN),
        noise_floor_k: 10.0,
        min_valid_frames: 2,
        noise_bin_px: bin,
        estimate,
    }
}

/// Merges frames of `exposures` of a scene (patch-centre estimate); returns the merge.
fn merge_scene(
    rate: &dyn Fn(u32, u32, usize) -> f64,
    exposures: &[u32],
    read: f64,
    seed: u64,
) -> hdr::HdrMerge {
    merge_scene_with(rate, exposures, read, seed, PatchEstimate::Centre)
}

fn merge_scene_with(
    rate: &dyn Fn(u32, u32, usize) -> f64,
    exposures: &[u32],
    read: f64,
    seed: u64,
    estimate: PatchEstimate,
) -> hdr::HdrMerge {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let frames: Vec<Frame> = exposures.iter().map(|&t| synth(rate, t, read, &mut rng)).collect();
    let darks: Vec<DarkFrame> = exposures.iter().map(|&t| dark(t, read, &mut rng)).collect();
    let exposed: Vec<hdr::Exposed> = (0..exposures.len())
        .map(|k| hdr::Exposed { exposure_us: exposures[k], frame: &frames[k], dark: &darks[k] })
        .collect();
    hdr::merge(&exposed, &settings(1, estimate)).unwrap()
}

/// A patch whose rate varies smoothly by ±10 % (different geometry per pixel), per channel;
/// `base` at the centre pixel position (15.5, 15.5), with curvature along y.
fn patch(base: [f64; 3]) -> impl Fn(u32, u32, usize) -> f64 {
    move |x, y, c| {
        base[c]
            * (1.0
                + 0.1 * (f64::from(x) - 15.5) / 16.0
                + 0.05 * ((f64::from(y) - 15.5) / 16.0).powi(2))
    }
}

/// The patch's true mean rate per channel (exact average over the 32×32 pixels).
fn patch_mean(rate: &dyn Fn(u32, u32, usize) -> f64) -> [f64; 3] {
    std::array::from_fn(|c| {
        (0..32).flat_map(|y| (0..32).map(move |x| (x, y))).map(|(x, y)| rate(x, y, c)).sum::<f64>()
            / 1024.0
    })
}

#[test]
fn hdr_merge_recovers_a_known_rate() {
    // Rates chosen so 1 ms and 4 ms frames are valid in every channel: 2e5 DN/s → 200/800 DN.
    let base = [2e5, 5e4, 8e5];
    let rate = patch(base);
    let mean = patch_mean(&rate);
    // The curvature makes the patch mean 1.7 % above the centre value: far more than the noise.
    assert!(mean[0] / base[0] - 1.0 > 0.015);
    let centre = merge_scene_with(&rate, &[1000, 4000], 2.0, 11, PatchEstimate::Centre);
    let m = merge_scene_with(&rate, &[1000, 4000], 2.0, 11, PatchEstimate::Mean);
    for (got, truth) in [(&centre, base), (&m, mean)] {
        assert_eq!(got.flags, 0);
        assert_eq!(got.valid_frames, [2, 2, 2]);
        for c in 0..3 {
            let z = (got.signal_rate[c] - truth[c]) / got.std[c];
            assert!(z.abs() < 4.0, "channel {c}: {} vs {} (z = {z})", got.signal_rate[c], truth[c]);
        }
    }
    // Same frames: the centre fit costs about √3.5 ≈ 1.9× the mean's noise on a square ROI.
    let cost = centre.std[1] / m.std[1];
    assert!((cost / 3.5f64.sqrt() - 1.0).abs() < 0.05, "{cost}");
    for c in 0..3 {
        let truth = mean;
        // The ±10 % gradient is geometry, not noise: the spread over the patch is far larger
        // than the error of the mean, and roughly the gradient's own spread (0.1/√3 ≈ 5.8 %).
        assert!(m.patch_spread[c] > 0.04 * truth[c], "spread {}", m.patch_spread[c]);
        assert!(
            m.std[c] < 0.05 * m.patch_spread[c],
            "std {} vs spread {}",
            m.std[c],
            m.patch_spread[c]
        );
    }
}

#[test]
fn saturated_and_dark_frames_are_rejected_per_channel() {
    // Red: 1e6 DN/s saturates at 4 ms (4000 DN ≥ 3890) but not at 1 ms or 250 µs.
    // Blue: 1e4 DN/s is under the floor (10 × 2 DN) at 250 µs (2.5 DN) and 1 ms (10 DN).
    let truth = [1e6, 2e5, 1e4]; // at the patch centre
    let rate = patch(truth);
    let m = merge_scene(&rate, &[250, 1000, 4000], 2.0, 12);
    use FrameState::*;
    assert_eq!(
        m.states,
        vec![[Valid, Valid, UnderNoise], [Valid, Valid, UnderNoise], [Saturated, Valid, Valid]]
    );
    assert_eq!(m.valid_frames, [2, 3, 1]);
    assert_eq!(m.flags, flags::FEW_FRAMES, "blue has one valid frame");
    // Red from the two unsaturated frames only: unbiased (a clipped frame would pull it low).
    for c in [0, 1, 2] {
        let z = (m.signal_rate[c] - truth[c]) / m.std[c];
        assert!(z.abs() < 4.0, "channel {c}: z = {z}");
    }
}

#[test]
fn black_and_blinding_brackets_are_flagged() {
    let black = merge_scene(&|_, _, _| 0.0, &[1000, 4000], 2.0, 13);
    assert_eq!(black.flags, flags::UNDER_NOISE | flags::FEW_FRAMES);
    for c in 0..3 {
        assert!(black.signal_rate[c].abs() < 4.0 * black.std[c], "an unbiased estimate of 0");
    }
    let blinding = merge_scene(&|_, _, _| 1e7, &[1000, 4000], 2.0, 14);
    assert_eq!(blinding.flags, flags::SATURATED | flags::FEW_FRAMES);
    // A lower bound: clipped at full scale in the shortest frame.
    assert!(
        blinding.signal_rate[0] < 1e7 && blinding.signal_rate[0] > 0.9 * (4095.0 - DARK) / 1e-3
    );
    // One valid frame is not enough either.
    let one = merge_scene(&|_, _, _| 2e5, &[1000], 2.0, 15);
    assert_eq!((one.flags, one.valid_frames), (flags::FEW_FRAMES, [1, 1, 1]));
}

/// Spread of merged values over `repeats` seeds, and the mean reported standard error.
fn spread_and_reported(exposures: &[u32], repeats: u64, seed: u64) -> ([f64; 3], [f64; 3]) {
    let rate = patch([2e5, 5e4, 8e5]);
    let runs: Vec<hdr::HdrMerge> =
        (0..repeats).map(|k| merge_scene(&rate, exposures, 2.0, seed + k)).collect();
    let n = repeats as f64;
    let sd = std::array::from_fn(|c| {
        let mean = runs.iter().map(|m| m.signal_rate[c]).sum::<f64>() / n;
        (runs.iter().map(|m| (m.signal_rate[c] - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    });
    let reported = std::array::from_fn(|c| runs.iter().map(|m| m.std[c]).sum::<f64>() / n);
    (sd, reported)
}

#[test]
fn standard_error_is_honest_and_falls_as_one_over_sqrt_n() {
    // 240 repeats: the sample standard deviation has a relative error of 1/√(2·239) ≈ 4.6 %,
    // so ±15 % is > 3σ. The reported error varies far less (it averages ~2,000 differences).
    let (sd2, rep2) = spread_and_reported(&[4000, 4000], 240, 1000);
    for c in 0..3 {
        assert!(
            (sd2[c] / rep2[c] - 1.0).abs() < 0.15,
            "channel {c}: spread {} vs reported {}",
            sd2[c],
            rep2[c]
        );
    }
    // Four times the frames at one exposure: the reported error halves (the estimator's own
    // noise is ~3 %, so ±8 %), and so does the real spread (±15 % as above, 120 repeats: ±20 %).
    let (sd8, rep8) = spread_and_reported(&[4000; 8], 120, 5000);
    for c in 0..3 {
        assert!(
            (rep2[c] / rep8[c] / 2.0 - 1.0).abs() < 0.08,
            "channel {c}: {} / {}",
            rep2[c],
            rep8[c]
        );
        assert!((sd2[c] / sd8[c] / 2.0 - 1.0).abs() < 0.2, "channel {c}: {} / {}", sd2[c], sd8[c]);
    }
}

#[test]
fn correlated_pixel_noise_needs_binning() {
    // Demosaiced-like data: every 2×2 block shares one noise value, so neighbours are not
    // independent. Binned by 2 the error is honest; unbinned it would be about half the truth.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut values = Vec::new();
    let mut reported = [Vec::new(), Vec::new()];
    for _ in 0..150 {
        let noise: Vec<f64> = (0..256).map(|_| 8.0 * gauss(&mut rng)).collect();
        let frame = Frame::from_fn(32, 32, |x, y| {
            let v = DARK + 1000.0 + noise[((y / 2) * 16 + x / 2) as usize];
            Rgb([v.round() as u16; 3])
        });
        let d = DarkFrame::hint(10_000, [DARK; 3], [1.0; 3]);
        let e = [hdr::Exposed { exposure_us: 10_000, frame: &frame, dark: &d }];
        let th1 = MergeSettings { min_valid_frames: 1, ..settings(1, PatchEstimate::Centre) };
        let th2 = MergeSettings { min_valid_frames: 1, ..settings(2, PatchEstimate::Centre) };
        let m1 = hdr::merge(&e, &th1).unwrap();
        let m2 = hdr::merge(&e, &th2).unwrap();
        values.push(m2.signal_rate[0]);
        reported[0].push(m1.std[0]);
        reported[1].push(m2.std[0]);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // 150 repeats: ±6 % per σ of the spread; ±20 %.
    assert!((avg(&reported[1]) / sd - 1.0).abs() < 0.2, "binned {} vs {}", avg(&reported[1]), sd);
    assert!(avg(&reported[0]) / sd < 0.7, "unbinned {} vs {}", avg(&reported[0]), sd);
}

// ---------------------------------------------------------------------------------------------
// The simulated rig

mod datacheck;
mod rig;

use gonio_sim::{Mounted, SimRig};

/// Ground truth now: the actual pose (encoder angles as the simulator holds them), f of the
/// mounted material there, and the closed-form signal rate of the patch centre,
/// g · f · I cos θi / d² (DN/s), from the spec's gain, intensity and light distance.
fn truth(sim: &SimRig) -> (Pose, [f64; 3], [f64; 3]) {
    let t = sim.truth();
    let spec = sim.spec();
    let d = spec.geometry.light_distance_mm * 1e-3;
    let e = t.intensity_w_sr * t.wi.z / (d * d);
    let f = t.f();
    (Pose::from_dirs(t.wi, t.wo), f, f.map(|f| spec.sensor.gain * f * e))
}

fn z(measured: f64, expected: f64, std: f64) -> f64 {
    (measured - expected) / std
}

#[tokio::test(start_paused = true)]
async fn white_reference_then_red_plastic_match_the_simulator() {
    let sim = SimRig::start(gonio_sim::RigSpec::default()).unwrap();
    let mut wire = rig::Wire::new(&sim);
    let mut light = rig::BusLight(rig::Wire::new(&sim));
    let mut camera = Camera::sim(sim.camera());
    let policy = BracketPolicy::default();
    let mut darks = DarkCache::new();

    // Calibrate: white at θw = 0 (camera at 45°), albedo 0.99 as the user knows it.
    sim.mount(Mounted::Material(gonio_brdf::Material::preset("white-reference").unwrap()));
    rig::move_to(&sim, &mut wire, 0.0, 45.0, 0.0).await;
    light.set_on(true).await.unwrap();
    let (w_pose, _, w_rate) = truth(&sim);
    let (cal, white) =
        calibrate(&mut camera, &mut light, &policy, &mut darks, w_pose, [0.99; 3], [0.0; 3])
            .await
            .unwrap();
    assert_eq!(white.flags, 0);
    assert!(white.frames >= 2 && white.valid_frames.iter().all(|&v| v >= 2), "{white:?}");
    // K = g·I/d² (gain 1.5e5 DN·m²·sr/(W·s), I = 1 W/sr, d = 0.5 m), within 0.5 % and within
    // the reported error.
    let spec = sim.spec();
    let k_true = spec.sensor.gain * spec.light.intensity_w_sr
        / (spec.geometry.light_distance_mm * 1e-3).powi(2);
    for c in 0..3 {
        assert!(
            (cal.rig_constant[c] / k_true - 1.0).abs() < 0.005,
            "K[{c}] = {} vs {k_true}",
            cal.rig_constant[c]
        );
        let zk = z(cal.rig_constant[c], k_true, cal.rig_constant_std[c]);
        assert!(zk.abs() < 4.0, "K[{c}]: z = {zk}");
        let zw = z(white.signal_rate[c], w_rate[c], white.std[c]);
        assert!(zw.abs() < 4.0, "white channel {c}: z = {zw}");
    }
    // The calibration as the run file stores it (serde_json without `float_roundtrip` may
    // differ in the last bit when parsing).
    let json = serde_json::to_string(&cal).unwrap();
    let back: gonio::measure::Calibration = serde_json::from_str(&json).unwrap();
    for c in 0..3 {
        assert!((back.rig_constant[c] / cal.rig_constant[c] - 1.0).abs() < 1e-15);
    }
    assert_eq!((back.white_pose, &back.exposures_us), (cal.white_pose, &cal.exposures_us));

    sim.mount(Mounted::Material(gonio_brdf::Material::preset("red-plastic").unwrap()));
    // A grid over both sides of the normal, in and out of the plane, with the specular peak
    // (20/20/180) among them; poses where the camera blocks the light are skipped.
    let mut poses = Vec::new();
    for ti in [-50.0, -20.0, 20.0, 50.0] {
        for to in [10.0, 20.0, 50.0, 70.0] {
            for po in [0.0, 90.0, 180.0] {
                poses.push((ti, to, po));
            }
        }
    }
    let mut start = policy.initial_exposure_us;
    let mut reused_darks = false;
    let (mut chi2, mut sum_rel2, mut dof) = (0.0, 0.0, 0);
    for (ti, to, po) in poses {
        rig::move_to(&sim, &mut wire, ti, to, po).await;
        if sim.truth().blocked {
            continue;
        }
        let (actual, f_true, rate_true) = truth(&sim);
        let m =
            measure_pose_from(&mut camera, &mut light, &policy, &mut darks, start).await.unwrap();
        start = m.next_start_us().unwrap();
        reused_darks |= m.dark_frames == 0;
        assert_eq!(m.flags, 0, "pose {ti}/{to}/{po}: {m:?}");
        assert!(m.valid_frames.iter().all(|&v| v >= 2));
        let (f, own) = cal.brdf_at(&m, &actual).unwrap();
        // Against absolute truth a value's error is its own noise and the calibration's scale
        // error, common to the whole run, in quadrature.
        let s = cal.total_std(f, own);
        for c in 0..3 {
            let at = format!("pose {ti}/{to}/{po} channel {c}");
            // Within the reported errors: the signal against the closed form, f against truth
            // (with the calibration's error, `s` above). 4.5σ per value:
            // ~130 values with estimated variances, so a 4σ bound would trip by chance ~1 % of
            // seeds (checked over 16 seeds: all |z| < 4.1).
            let zr = z(m.signal_rate[c], rate_true[c], m.std[c]);
            assert!(zr.abs() < 4.5, "{at}: signal z = {zr}");
            chi2 += zr * zr;
            let zf = z(f[c], f_true[c], s[c]);
            assert!(zf.abs() < 4.5, "{at}: f = {} vs {} (z = {zf})", f[c], f_true[c]);
            // And tight in absolute terms where the reported error is ≤ 0.1 % (0.5 % ≥ 5σ).
            let rel = f[c] / f_true[c] - 1.0;
            if s[c] <= 1e-3 * f[c] {
                assert!(rel.abs() < 0.005, "{at}: f = {} vs {}", f[c], f_true[c]);
            }
            sum_rel2 += rel * rel;
            dof += 1;
        }
    }
    // The errors are honest, not just generous: mean z² of the signals ≈ 1. With ~130
    // independent values its standard deviation is √(2/130) ≈ 0.12; [0.6, 1.4] is beyond 3σ.
    assert!(dof > 100, "{dof}");
    let mean_z2 = chi2 / dof as f64;
    assert!((0.6..1.4).contains(&mean_z2), "mean z² = {mean_z2} over {dof}");
    // RMS relative error of f over the grid: ~0.1 % (0.065–0.13 % over 16 seeds).
    let rms = (sum_rel2 / dof as f64).sqrt();
    assert!(rms < 0.002, "RMS relative error {rms}");
    assert!(reused_darks, "poses on the same ladder rungs reuse cached dark frames");
}

/// The daemon spawns captures on tokio: the measurement's future must be Send (compile-time check).
#[allow(dead_code)]
fn measurement_futures_are_send(
    c: &mut Camera,
    l: &mut rig::BusLight,
    p: &BracketPolicy,
    d: &mut DarkCache,
) {
    fn send<T: Send>(_: &T) {}
    send(&measure_pose(c, l, p, d));
}

#[tokio::test(start_paused = true)]
async fn a_black_pose_ends_under_the_noise_floor() {
    let sim = SimRig::start(gonio_sim::RigSpec::default()).unwrap();
    let mut camera = Camera::sim(sim.camera());
    let policy = BracketPolicy { max_exposure_us: 200_000, ..BracketPolicy::default() };
    let mut darks = DarkCache::new();
    let m = measure_pose(&mut camera, &mut rig::DeadLight, &policy, &mut darks).await.unwrap();
    assert_eq!(m.flags, flags::UNDER_NOISE | flags::FEW_FRAMES);
    // From 10 ms up the ladder to the 200 ms bound, then it stops.
    assert_eq!(m.exposures_us, [10_000, 40_000, 160_000, 200_000]);
    for c in 0..3 {
        assert!(m.signal_rate[c].abs() < 4.0 * m.std[c], "{m:?}");
    }
}

#[tokio::test(start_paused = true)]
async fn a_blinding_pose_ends_saturated_at_the_shortest_exposure() {
    let sim = SimRig::start(gonio_sim::RigSpec::default()).unwrap();
    let mut wire = rig::Wire::new(&sim);
    let mut light = rig::BusLight(rig::Wire::new(&sim));
    sim.mount(Mounted::Material(gonio_brdf::Material::preset("white-reference").unwrap()));
    rig::move_to(&sim, &mut wire, 0.0, 45.0, 0.0).await;
    let mut camera = Camera::sim(sim.camera());
    // White at normal incidence gives ~1.9e5 DN/s: 50 ms would be ~9,500 DN.
    let policy = BracketPolicy {
        min_exposure_us: 50_000,
        initial_exposure_us: 200_000,
        ..BracketPolicy::default()
    };
    let mut darks = DarkCache::new();
    let m = measure_pose(&mut camera, &mut light, &policy, &mut darks).await.unwrap();
    assert_eq!(m.flags, flags::SATURATED | flags::FEW_FRAMES);
    assert_eq!(m.exposures_us, [50_000, 200_000]);
    let info = camera.info();
    assert_eq!(info.max_dn, 4064, "the sim's pixels clip at full well + offset");
    assert_eq!((info.dark_hint_dn, info.frame_overhead_s), (Some(64.0), 0.02));
    // And a calibration refuses it, naming why.
    let e = gonio::measure::Calibration::from_white(
        &m,
        Pose::new(0.0, 0.0, 45.0, 0.0),
        [0.99; 3],
        [0.0; 3],
    )
    .unwrap_err();
    assert!(e.to_string().contains("saturated"), "{e}");
}
