//! Saturation and linearity judged from the data, not the config (DESIGN.md §5): simulated
//! cameras described with a wrong `max_dn`, as a `[camera]` table would describe them.
//!
//! Too high (65535 for the simulator's 12-bit pixels, which clip at the full well, 4064 DN):
//! the clip is found from the pile-up of pixels, the clipped frame is dropped (the value still
//! matches the simulator's closed form), the bracket stops climbing at the first clipped rung,
//! the sample is flagged CLIPPED and a white reference measured so is refused, naming max_dn.
//! Too low (2047): a frame above it is a clear error naming max_dn. Right (4095): the white
//! calibrates to the closed-form K. And a sensor that compresses its top end (synthetic frames)
//! is found nonlinear: the longer frame is dropped and the sample flagged.

use gonio::camera::{Camera, CameraError, CommandSettings, SimCameraBackend};
use gonio::measure::{
    calibrate, hdr, measure_pose_from, BracketPolicy, CalibrationError, DarkCache, FrameState,
    Light, MeasureError, PatchEstimate,
};
use gonio::sample::flags;
use gonio_sim::{Mounted, SimRig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::rig;

/// The white reference on the default simulated rig, light at θi = 0 and camera at 45°, and
/// the simulator's camera described as a command camera with full scale `max_dn`.
async fn white_rig(max_dn: u16) -> (SimRig, Camera, rig::BusLight) {
    let sim = SimRig::start(gonio_sim::RigSpec::default()).unwrap();
    let mut wire = rig::Wire::new(&sim);
    let mut light = rig::BusLight(rig::Wire::new(&sim));
    sim.mount(Mounted::Material(gonio_brdf::Material::preset("white-reference").unwrap()));
    rig::move_to(&sim, &mut wire, 0.0, 45.0, 0.0).await;
    light.set_on(true).await.unwrap();
    let settings = CommandSettings { max_dn, ..CommandSettings::default() };
    let camera = Camera::Sim(SimCameraBackend::new(sim.camera()).described_by(settings));
    (sim, camera, light)
}

/// The white's signal rate at the patch centre in closed form, g·f·I·cos θi/d² (DN/s).
fn white_rate(sim: &SimRig) -> f64 {
    let t = sim.truth();
    let spec = sim.spec();
    let d = spec.geometry.light_distance_mm * 1e-3;
    spec.sensor.gain * t.f()[1] * t.intensity_w_sr * t.wi.z / (d * d)
}

#[tokio::test(start_paused = true)]
async fn twelve_bit_data_taken_for_sixteen_bit_clips_where_the_data_say() {
    let (sim, mut camera, mut light) = white_rig(65535).await;
    let rate = white_rate(&sim);
    // ≈1.9e5 DN/s: 10 ms is 1,900 DN (valid), 40 ms would be 7,600 DN but the pixels clip at
    // the full well, 4,000 DN above the 64 DN offset — far below 0.95 × 65535.
    let full_well = sim.spec().sensor.full_well_e / sim.spec().sensor.electrons_per_dn;
    assert!(rate * 0.01 < 0.95 * full_well && rate * 0.04 > full_well, "{rate}");
    let policy = BracketPolicy::default();
    let mut darks = DarkCache::new();
    let m = measure_pose_from(&mut camera, &mut light, &policy, &mut darks, 10_000).await.unwrap();
    // The clip was found from the data: the 40 ms frame is clipped, the bracket went down.
    let state_at = |t: u32| m.frame_states.iter().find(|s| s.0 == t).map(|s| s.1);
    assert_eq!(state_at(40_000), Some([FrameState::Clipped; 3]), "{m:?}");
    assert_eq!(m.exposures_us, [2500, 10_000, 40_000], "{m:?}");
    assert_eq!(m.flags, flags::CLIPPED, "{m:?}");
    // The clipped frame is out of the merge: the value matches the closed form (the green
    // channel's truth; the white is grey), where merging it would be ~45 % low.
    for c in 0..3 {
        let z = (m.signal_rate[c] - rate) / m.std[c];
        assert!(z.abs() < 4.5, "channel {c}: {} vs {rate} (z = {z})", m.signal_rate[c]);
    }
    // And such a white reference is refused before any sample, naming the setting.
    let e = calibrate(
        &mut camera,
        &mut light,
        &policy,
        &mut darks,
        gonio::pose::Pose::new(0.0, 0.0, 45.0, 0.0),
        [0.99; 3],
        [0.0; 3],
    )
    .await
    .unwrap_err();
    match &e {
        MeasureError::Calibration(CalibrationError::BadWhite(why)) => {
            assert!(why.contains("max_dn") && why.contains("piled up"), "{why}")
        }
        other => panic!("expected a refused white, got {other}"),
    }
}

#[tokio::test(start_paused = true)]
async fn a_bracket_blind_to_clipping_stops_climbing_at_the_clip() {
    // Starting where the last pose left off, at 160 ms: every pixel is at the clip. Under a
    // 65535 full scale that frame has 15× headroom, and a search blind to the clip would climb
    // to 640 ms and 2 s and merge clipped frames (the 1.2 s exposures, K 51× low).
    // Judged from the data it goes down until the frames are valid, and never up.
    let (sim, mut camera, mut light) = white_rig(65535).await;
    let rate = white_rate(&sim);
    let policy = BracketPolicy::default();
    let mut darks = DarkCache::new();
    let m = measure_pose_from(&mut camera, &mut light, &policy, &mut darks, 160_000).await.unwrap();
    assert_eq!(m.exposures_us, [2500, 10_000, 40_000, 160_000], "{m:?}");
    let clipped = m.frame_states.iter().filter(|s| s.1 == [FrameState::Clipped; 3]).count();
    assert_eq!(clipped, 2, "{m:?}");
    assert_eq!(m.flags, flags::CLIPPED, "{m:?}");
    for c in 0..3 {
        let z = (m.signal_rate[c] - rate) / m.std[c];
        assert!(z.abs() < 4.5, "channel {c}: {} vs {rate} (z = {z})", m.signal_rate[c]);
    }
    // The frame overhead was measured: the simulator's 20 ms readout per frame (lit and dark),
    // and what else its camera spends in rig time (a fraction of a millisecond).
    assert!((0.02..0.021).contains(&m.frame_overhead_s), "{}", m.frame_overhead_s);
}

#[tokio::test(start_paused = true)]
async fn a_full_scale_set_too_low_is_a_clear_error() {
    let (_sim, mut camera, mut light) = white_rig(2047).await;
    let mut darks = DarkCache::new();
    let policy = BracketPolicy::default();
    // 40 ms: the pixels reach the 4064 DN clip, above 2047.
    let e =
        measure_pose_from(&mut camera, &mut light, &policy, &mut darks, 40_000).await.unwrap_err();
    match &e {
        MeasureError::Camera(CameraError::BadConfig { field: "max_dn", reason }) => {
            assert!(reason.contains("above max_dn = 2047") && reason.contains("4095"), "{reason}")
        }
        other => panic!("expected a max_dn error, got {other}"),
    }
}

#[tokio::test(start_paused = true)]
async fn the_right_full_scale_calibrates_to_the_closed_form() {
    // `max_dn = 4095`, as `gonio init` tells a user of 12-bit data right-aligned in 16 bits.
    let (sim, mut camera, mut light) = white_rig(4095).await;
    let (cal, white) = calibrate(
        &mut camera,
        &mut light,
        &BracketPolicy::default(),
        &mut DarkCache::new(),
        gonio::pose::Pose::new(0.0, 0.0, 45.0, 0.0),
        [0.99; 3],
        [0.0; 3],
    )
    .await
    .unwrap();
    assert_eq!(white.flags, 0, "{white:?}");
    let spec = sim.spec();
    let k = spec.sensor.gain * spec.light.intensity_w_sr
        / (spec.geometry.light_distance_mm * 1e-3).powi(2);
    for c in 0..3 {
        assert!((cal.rig_constant[c] / k - 1.0).abs() < 0.005, "{} vs {k}", cal.rig_constant[c]);
    }
    assert!((0.02..0.021).contains(&cal.frame_overhead_s), "{}", cal.frame_overhead_s);
}

#[test]
fn a_compressive_sensor_is_found_nonlinear() {
    // Frames of a sensor whose response bends over at the top, S' = S (1 − S / 20,000): 2.5 %
    // low at 500 DN, 10 % at 2,000 DN — below every saturation threshold, no pile-up.
    let rate = super::patch([2e5, 2e5, 2e4]);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let bend = |f: gonio::camera::Frame| {
        let mut f = f;
        for p in f.pixels_mut() {
            for v in p.0.iter_mut() {
                let s = f64::from(*v) - super::DARK;
                *v = (super::DARK + s * (1.0 - s / 20_000.0)).round() as u16;
            }
        }
        f
    };
    let exposures = [2500u32, 10_000];
    let frames: Vec<_> =
        exposures.iter().map(|&t| bend(super::synth(&rate, t, 2.0, &mut rng))).collect();
    let darks: Vec<_> = exposures.iter().map(|&t| super::dark(t, 2.0, &mut rng)).collect();
    let exposed: Vec<hdr::Exposed> = (0..2)
        .map(|k| hdr::Exposed { exposure_us: exposures[k], frame: &frames[k], dark: &darks[k] })
        .collect();
    let m = hdr::merge(&exposed, &super::settings(1, PatchEstimate::Centre)).unwrap();
    use FrameState::{Nonlinear, Valid};
    // Red and green bend 7.5 % between the frames, ~100 σ: the longer frame is dropped. Blue
    // (2e4 DN/s: 50 and 200 DN, bent 0.25 % and 1 %) differs by 0.75 % against σ ≈ 0.26 %: kept.
    assert_eq!(m.states, vec![[Valid; 3], [Nonlinear, Nonlinear, Valid]]);
    assert_eq!(m.flags, flags::NONLINEAR | flags::FEW_FRAMES);
    assert_eq!(m.valid_frames, [1, 1, 2]);
    // Red from the short frame alone: 2.5 % low, as the bend at 500 DN says, not the 7.5 %
    // that merging the long one would add.
    let centre = 2e5 * (1.0 - 500.0 / 20_000.0);
    assert!((m.signal_rate[0] / centre - 1.0).abs() < 0.01, "{}", m.signal_rate[0]);
    // The same frames from a linear sensor pass.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let frames: Vec<_> = exposures.iter().map(|&t| super::synth(&rate, t, 2.0, &mut rng)).collect();
    let exposed: Vec<hdr::Exposed> = (0..2)
        .map(|k| hdr::Exposed { exposure_us: exposures[k], frame: &frames[k], dark: &darks[k] })
        .collect();
    let m = hdr::merge(&exposed, &super::settings(1, PatchEstimate::Centre)).unwrap();
    assert_eq!(m.flags, 0, "{:?}", m.states);
}

/// One pose's measurement as the golden file holds it: the integers exactly, then every
/// number of the value and its errors (`{:?}`, which reads back to the same f64).
fn golden_line(at: &str, m: &gonio::measure::PoseMeasurement) -> String {
    let ints: Vec<String> = [m.flags as usize, m.frames, m.dark_frames]
        .iter()
        .chain(&m.valid_frames)
        .map(|v| v.to_string())
        .chain(m.exposures_us.iter().map(|t| format!("t{t}")))
        .collect();
    let floats: Vec<String> = m
        .signal_rate
        .iter()
        .chain(&m.std)
        .chain(&m.patch_spread)
        .chain(&m.budget_inputs.dark_std)
        .map(|v| format!("{v:?}"))
        .collect();
    format!("{at} | {} | {}", ints.join(" "), floats.join(" "))
}

/// Where a golden line and a measured one differ: the labels and integers exactly, each number
/// within 1e-12 relative.
fn golden_mismatch(want: &str, got: &str) -> Option<String> {
    let parts = |l: &str| l.split(" | ").map(str::to_string).collect::<Vec<_>>();
    let (w, g) = (parts(want), parts(got));
    if w.len() != 3 || g.len() != 3 || w[..2] != g[..2] {
        return Some(format!("want {want}\n got {got}"));
    }
    let nums = |s: &str| s.split(' ').map(|x| x.parse::<f64>().ok()).collect::<Vec<_>>();
    let (wn, gn) = (nums(&w[2]), nums(&g[2]));
    let close = wn.len() == gn.len()
        && wn.iter().zip(&gn).all(|(a, b)| match (a, b) {
            (Some(a), Some(b)) => (a - b).abs() <= 1e-12 * a.abs().max(b.abs()),
            _ => false,
        });
    (!close).then(|| format!("want {want}\n got {got}"))
}

/// The bracket's judgement (each frame judged, then the linearity check) is computed once per
/// frame set and serves the merge too. The values must be those of the path that judged twice:
/// a seeded series of poses on the simulator — the white reference (clipped rungs among them,
/// as a 16-bit full scale leaves them), red plastic and gold over a grid — against
/// `golden_poses.txt`, written by that path at commit 7111ef3, every number within 1e-12.
///
/// The golden moves only with a change meant to move the values (the sensor's noise draws:
/// rewritten with `GONIO_BLESS=1 cargo test -p gonio --test it measure::datacheck::the_bracket`
/// in the commit that makes such a change, and said so there).
#[tokio::test(start_paused = true)]
async fn the_bracket_judged_once_gives_the_golden_values() {
    let golden =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/it/measure/golden_poses.txt");
    let (sim, mut camera, mut light) = white_rig(65535).await;
    let mut wire = rig::Wire::new(&sim);
    let policy = BracketPolicy::default();
    let mut darks = DarkCache::new();
    let mut lines = Vec::new();
    let mut start = 160_000;
    let white = measure_pose_from(&mut camera, &mut light, &policy, &mut darks, start).await;
    lines.push(golden_line("white 0/45/0", &white.unwrap()));
    for material in ["red-plastic", "gold"] {
        sim.mount(Mounted::Material(gonio_brdf::Material::preset(material).unwrap()));
        for ti in [-50.0, -20.0, 20.0, 50.0] {
            for to in [10.0, 20.0, 50.0, 70.0] {
                for po in [0.0, 180.0] {
                    rig::move_to(&sim, &mut wire, ti, to, po).await;
                    let m = measure_pose_from(&mut camera, &mut light, &policy, &mut darks, start)
                        .await
                        .unwrap();
                    start = m.next_start_us().unwrap_or(start);
                    lines.push(golden_line(&format!("{material} {ti}/{to}/{po}"), &m));
                }
            }
        }
    }
    if std::env::var_os("GONIO_BLESS").is_some() {
        std::fs::write(&golden, lines.join("\n") + "\n").unwrap();
        return;
    }
    let want = std::fs::read_to_string(&golden).unwrap_or_else(|e| {
        panic!("{}: {e} (written by GONIO_BLESS=1, see the doc comment)", golden.display())
    });
    let want: Vec<&str> = want.lines().collect();
    assert_eq!(want.len(), lines.len(), "poses in {}", golden.display());
    let bad: Vec<String> =
        want.iter().zip(&lines).filter_map(|(w, g)| golden_mismatch(w, g)).collect();
    assert!(bad.is_empty(), "{} of {} poses differ:\n{}", bad.len(), lines.len(), bad.join("\n"));
    // The series is not trivial: clipped white rungs, dark frames reused, lobes and diffuse.
    assert!(want[0]
        .split(" | ")
        .nth(1)
        .is_some_and(|i| i.starts_with(&flags::CLIPPED.to_string())));
}
