//! The simulated camera against closed forms: the ROI mean equals g·t·f·I·cos θi/d² + dark at
//! the patch centre within the spread the patch size implies (bounds derived below), DESIGN §5
//! calibration recovers f within 0.5 %, and blocked/off light, warm-up, saturation, readout time
//! and mounting behave as specified. Geometry here is the test's own (DESIGN §2/§4).

use crate::common;

use std::sync::Arc;
use std::time::Duration;

use common::{rig_with, Client};
use glam::DVec3;
use gonio_brdf::{Brdf, Material, MeasuredTable};
use gonio_protocol::table::{light as l, x_series as x};
use gonio_sim::{Frame, Mounted, RigSpec, SimRig};

pub(crate) const D_LIGHT: f64 = 0.5; // m, default geometry
pub(crate) const D_CAM: f64 = 0.4;
pub(crate) const PATCH: f64 = 0.020;

pub(crate) fn dir(theta_deg: f64, phi_deg: f64) -> DVec3 {
    let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
    DVec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
}

/// A rig whose arms rest at (θi, θo, φo) degrees, light on and warmed up.
async fn rig_at(
    theta_i: f64,
    theta_o: f64,
    phi_o: f64,
    noise: bool,
    material: &str,
) -> (SimRig, Client) {
    rig_at_patch(theta_i, theta_o, phi_o, noise, material, PATCH * 1e3).await
}

async fn rig_at_patch(
    theta_i: f64,
    theta_o: f64,
    phi_o: f64,
    noise: bool,
    material: &str,
    patch_mm: f64,
) -> (SimRig, Client) {
    let mut spec =
        RigSpec { noise, material: Material::preset(material).unwrap(), ..RigSpec::default_rig() };
    spec.geometry.sample_size_mm = patch_mm;
    spec.axes[0].initial_deg = theta_i;
    spec.axes[1].initial_deg = theta_o;
    spec.axes[2].initial_deg = phi_o;
    let (sim, mut c) = rig_with(spec);
    c.write_ok(10, l::LED_ON.addr, &[1]).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(c.read(10, l::READY.addr, 1).await.unwrap().params, [1]);
    (sim, c)
}

pub(crate) fn channel_means(f: &Frame) -> [f64; 3] {
    let mut m = [0.0; 3];
    for p in f.image.pixels() {
        for (acc, &v) in m.iter_mut().zip(&p.0) {
            *acc += v as f64;
        }
    }
    let n = f.image.pixels().len() as f64;
    m.map(|v| v / n)
}

/// The closed form at one patch point p: f(ωi', ωo')·I·cos θi'/r² (W·m⁻²·sr⁻¹), the test's
/// own geometry: light at D_LIGHT·ωi, camera at D_CAM·ωo, point source of intensity `i`.
pub(crate) fn closed_form(brdf: &dyn Brdf, wi: DVec3, wo: DVec3, i: f64, p: DVec3) -> [f64; 3] {
    let to_light = wi * D_LIGHT - p;
    let r2 = to_light.length_squared();
    let wi_p = to_light.normalize();
    let wo_p = (wo * D_CAM - p).normalize();
    let e = i * wi_p.z / r2;
    brdf.eval(wi_p, wo_p).map(|f| f * e)
}

/// Lambert: E(p)/E(0) = (d/r)³ with r² = d² − 2d(p·ωi) + |p|². Expanding (1+u)^(-3/2) with
/// u = s² − 2x (s = |p|/d, x = p·ωi/d) and averaging over a patch symmetric about its centre
/// (⟨x⟩ = 0): ⟨E⟩/E(0) − 1 = −(3/2)⟨s²⟩ + (15/2)⟨x²⟩ + O((a/d)⁴). For a square of side a,
/// ⟨s²⟩ ≤ a²/(6d²) and ⟨x²⟩ ≤ a² sin²θi/(12d²), so |⟨E⟩/E(0) − 1| ≤ (a/d)²(1/4 + 5/8) + O((a/d)⁴).
/// With ADC rounding (≤ 0.5 DN a pixel): |mean − closed| ≤ S·[(7/8)(a/d)² + 10(a/d)⁴] + 0.5 DN.
#[tokio::test(start_paused = true)]
async fn lambert_roi_mean_is_the_closed_form_within_the_patch_bound() {
    for (ti, to, po) in [(30.0, 40.0, 180.0), (-60.0, 20.0, 90.0), (0.0, 70.0, 45.0)] {
        let (sim, _c) = rig_at(ti, to, po, false, "white-reference").await;
        let cam = sim.camera();
        let info = cam.sensor();
        let t = 0.010;
        let frame = cam.expose(10_000).await.unwrap();
        let truth = sim.truth();
        let wi = dir(ti.abs(), if ti < 0.0 { 180.0 } else { 0.0 });
        assert!((truth.wi - wi).length() < 1e-12 && (truth.wo - dir(to, po)).length() < 1e-12);
        let f = 0.99 / std::f64::consts::PI;
        let signal = info.gain * t * f * 1.0 * wi.z / (D_LIGHT * D_LIGHT);
        let q = PATCH / D_LIGHT;
        let bound = signal * (7.0 / 8.0 * q * q + 10.0 * q.powi(4)) + 0.5;
        for (ch, m) in channel_means(&frame).iter().enumerate() {
            let err = m - info.dark_offset_dn - signal;
            assert!(
                err.abs() <= bound,
                "θi {ti} ch {ch}: mean − dark {m} vs {signal} (bound {bound})"
            );
        }
    }
}

/// A glossy material: the per-point closed form v(p) varies over the patch. The ROI grid is
/// symmetric under p → −p, so ⟨v⟩ = ⟨(v(p) + v(−p))/2⟩ and the first-order variation cancels:
/// |⟨v⟩ − v(0)| ≤ max over the patch of |(v(p) + v(−p))/2 − v(0)| (the second-order spread,
/// evaluated here on a 17×17 grid including edges and corners), plus 0.5 DN of rounding.
#[tokio::test(start_paused = true)]
async fn glossy_roi_mean_is_the_closed_form_within_the_patch_spread() {
    for (ti, to, po) in [(30.0, 50.0, 180.0), (45.0, 30.0, 150.0), (20.0, 25.0, 180.0)] {
        let (sim, _c) = rig_at(ti, to, po, false, "red-plastic").await;
        let cam = sim.camera();
        let info = cam.sensor();
        let frame = cam.expose(20_000).await.unwrap();
        let t = 0.020;
        let brdf = Material::preset("red-plastic").unwrap();
        let (wi, wo) = (dir(ti, 0.0), dir(to, po));
        let centre = closed_form(&brdf, wi, wo, 1.0, DVec3::ZERO);
        let mut spread = [0.0f64; 3];
        for i in 0..17 {
            for j in 0..17 {
                let p = DVec3::new(
                    (i as f64 / 16.0 - 0.5) * PATCH,
                    (j as f64 / 16.0 - 0.5) * PATCH,
                    0.0,
                );
                let (a, b) =
                    (closed_form(&brdf, wi, wo, 1.0, p), closed_form(&brdf, wi, wo, 1.0, -p));
                for c in 0..3 {
                    spread[c] = spread[c].max((0.5 * (a[c] + b[c]) - centre[c]).abs());
                }
            }
        }
        let means = channel_means(&frame);
        for c in 0..3 {
            let s = info.gain * t * centre[c];
            let bound = info.gain * t * spread[c] + 0.5;
            let err = means[c] - info.dark_offset_dn - s;
            assert!(s + info.dark_offset_dn < 4000.0, "not saturated");
            assert!(
                err.abs() <= bound,
                "pose ({ti},{to},{po}) ch {c}: err {err} DN, bound {bound}"
            );
        }
    }
}

async fn goto(c: &mut Client, sim: &SimRig, theta_i: f64, theta_o: f64, phi_o: f64) {
    let per_deg = 4096.0 / 360.0;
    for id in [1u8, 2, 3] {
        c.write_ok(id, x::PROFILE_VELOCITY.addr, &100u32.to_le_bytes()).await;
        c.write_ok(id, x::PROFILE_ACCELERATION.addr, &20u32.to_le_bytes()).await;
        c.write_ok(id, x::TORQUE_ENABLE.addr, &[1]).await;
    }
    let goals = [
        (1u8, theta_i * per_deg * 3.0),
        (2, 1024.0 + theta_o * per_deg * 3.0),
        (3, phi_o * per_deg),
    ];
    let g: Vec<(u8, u32)> = goals.iter().map(|&(id, t)| (id, t.round() as i32 as u32)).collect();
    c.sync_write_u32(x::GOAL_POSITION.addr, &g).await;
    loop {
        tokio::time::sleep(Duration::from_millis(20)).await;
        let m = c.sync_read(x::MOVING.addr, 1, &[1, 2, 3]).await;
        if m.len() == 3 && m.iter().all(|s| s.params == [0]) {
            break;
        }
    }
    for (id, goal) in g {
        assert_eq!(sim.servo(id).unwrap().present, goal as i32);
    }
}

/// DESIGN §5: f = [(S − dark)/t] / [(Sw − dark)/tw] · (ρw/π) · (cos θw / cos θi), with noise on.
/// The ROI mean differs from f at the patch centre by a second-order term ∝ (patch/distance)²
/// times the BRDF's curvature (see the glossy test); with a 10 mm patch at 400–500 mm it is
/// below 0.2 % for red-plastic off the specular peak, so the identity holds within 0.5 %.
/// (With the 20 mm default patch the G channel at (35°, 50°, 120°) is biased by ≈ 0.7 %.)
#[tokio::test(start_paused = true)]
async fn white_reference_calibration_recovers_f_within_half_a_percent() {
    let (sim, mut c) = rig_at_patch(0.0, 0.0, 0.0, true, "white-reference", 10.0).await;
    let cam = sim.camera();
    let dark = {
        c.write_ok(10, l::LED_ON.addr, &[0]).await;
        let d = channel_means(&cam.expose(10_000).await.unwrap());
        c.write_ok(10, l::LED_ON.addr, &[1]).await;
        tokio::time::sleep(Duration::from_millis(100)).await;
        d
    };
    goto(&mut c, &sim, 10.0, 45.0, 90.0).await;
    let white_truth = sim.truth();
    let tw = 10_000u32;
    let white = channel_means(&cam.expose(tw).await.unwrap());
    sim.mount(Mounted::Material(Material::preset("red-plastic").unwrap()));
    for (ti, to, po, t) in
        [(35.0, 50.0, 120.0, 20_000u32), (-40.0, 30.0, 30.0, 20_000), (25.0, 60.0, 180.0, 15_000)]
    {
        goto(&mut c, &sim, ti, to, po).await;
        let truth = sim.truth();
        let frame = cam.expose(t).await.unwrap();
        assert!(frame.image.pixels().all(|p| p.0.iter().all(|&v| v < 4000)), "not saturated");
        let s = channel_means(&frame);
        let f_true = truth.f();
        for ch in 0..3 {
            let ratio = ((s[ch] - dark[ch]) / t as f64) / ((white[ch] - dark[ch]) / tw as f64);
            let f = ratio * (0.99 / std::f64::consts::PI) * (white_truth.wi.z / truth.wi.z);
            let rel = f / f_true[ch] - 1.0;
            assert!(
                rel.abs() < 0.005,
                "pose ({ti},{to},{po}) ch {ch}: f {f} vs {} ({rel:+.4})",
                f_true[ch]
            );
        }
    }
}

#[tokio::test(start_paused = true)]
async fn blocked_or_switched_off_light_gives_a_dark_frame() {
    // Camera 2° from the light: the camera (0.4 m out, 30 mm radius) blocks it (< 4.3°).
    let (sim, mut c) = rig_at(20.0, 22.0, 0.0, false, "white-reference").await;
    assert!(sim.truth().blocked);
    let cam = sim.camera();
    let dark = cam.sensor().dark_offset_dn as u16;
    assert!(cam.expose(10_000).await.unwrap().image.pixels().all(|p| p.0 == [dark; 3]));
    let (sim2, _c2) = rig_at(20.0, 26.0, 0.0, false, "white-reference").await;
    assert!(!sim2.truth().blocked, "6° apart: not blocked");
    assert!(channel_means(&sim2.camera().expose(10_000).await.unwrap())[0] > 1000.0);
    // Light off.
    c.write_ok(10, l::LED_ON.addr, &[0]).await;
    let (sim3, mut c3) = rig_at(20.0, 40.0, 180.0, false, "white-reference").await;
    let lit = channel_means(&sim3.camera().expose(10_000).await.unwrap());
    c3.write_ok(10, l::LED_ON.addr, &[0]).await;
    assert!(sim3.camera().expose(10_000).await.unwrap().image.pixels().all(|p| p.0 == [dark; 3]));
    // Half intensity halves the signal; the warm-up ramp dims a frame taken at switch-on.
    c3.write_ok(10, l::INTENSITY.addr, &500u16.to_le_bytes()).await;
    c3.write_ok(10, l::LED_ON.addr, &[1]).await;
    let ramp = channel_means(&sim3.camera().expose(10_000).await.unwrap());
    tokio::time::sleep(Duration::from_millis(100)).await;
    let half = channel_means(&sim3.camera().expose(10_000).await.unwrap());
    let d = dark as f64;
    assert!(((half[0] - d) / (lit[0] - d) - 0.5).abs() < 0.002, "{half:?} vs {lit:?}");
    // Mean of a 0→1 ramp over the first 10 ms of a 50 ms warm-up: 0.1 (± 1 ms of start time).
    let r = (ramp[0] - d) / (half[0] - d);
    assert!((r - 0.1).abs() < 0.025, "warm-up fraction {r}");
}

#[tokio::test(start_paused = true)]
async fn exposure_and_readout_take_their_time_and_saturate_at_full_well() {
    let (sim, _c) = rig_at(30.0, 40.0, 180.0, false, "white-reference").await;
    let cam = sim.camera();
    let info = cam.sensor();
    let t0 = sim.rig_time_s();
    let frame = cam.expose(250_000).await.unwrap();
    let took = sim.rig_time_s() - t0;
    let want = 0.250 + info.readout_s;
    assert!(took >= want && took <= want + 1e-3, "took {took} s, want {want} s");
    assert_eq!(frame.rig_time_s, t0);
    let full = (info.full_well_dn + info.dark_offset_dn).round().min(4095.0) as u16;
    assert!(frame.image.pixels().all(|p| p.0 == [full; 3]), "saturated at the full well");
    assert_eq!((frame.image.width(), frame.image.height()), (info.width, info.height));
}

#[tokio::test(start_paused = true)]
async fn a_measured_table_renders_like_its_material_and_noise_is_seeded() {
    let (sim, _c) = rig_at(30.0, 40.0, 180.0, false, "white-reference").await;
    let cam = sim.camera();
    let model = cam.expose(10_000).await.unwrap();
    let white = Material::preset("white-reference").unwrap();
    sim.mount(Mounted::Table(Arc::new(MeasuredTable::filled_from(&white))));
    let table = cam.expose(10_000).await.unwrap();
    let diff = model
        .image
        .pixels()
        .zip(table.image.pixels())
        .map(|(a, b)| (0..3).map(|c| (a.0[c] as i32 - b.0[c] as i32).abs()).max().unwrap_or(0));
    assert!(diff.max().unwrap_or(0) <= 1, "a Lambert table is the Lambert material");
    let frames = |seed: u64| async move {
        let mut spec = RigSpec { seed, ..RigSpec::default_rig() };
        spec.axes[1].initial_deg = 40.0;
        let (sim, mut c) = rig_with(spec);
        c.write_ok(10, l::LED_ON.addr, &[1]).await;
        tokio::time::sleep(Duration::from_millis(100)).await;
        sim.camera().expose(10_000).await.unwrap().image
    };
    let a = frames(5).await;
    assert_eq!(a, frames(5).await, "same seed, same noise");
    assert_ne!(a, frames(6).await, "another seed, other noise");
}
