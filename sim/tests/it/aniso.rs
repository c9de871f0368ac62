//! An anisotropic sample on the simulated sample rotation stage (`sample_phi`): the tangent turns
//! with the stage. Sign convention (DESIGN §2, `gonio_brdf::Tangent`): a stage angle s > 0
//! turns the sample counter-clockwise seen from above, so a sample whose tangent is at τ on the
//! sample shows it at τ + s in the rig's frame. The truth and the ROI mean must equal the model
//! with `tangent_deg` = τ + s evaluated at the rig-frame directions (the test's own geometry);
//! a rig without the stage renders it at s = 0.

use std::time::Duration;

use crate::camera::{channel_means, closed_form, dir, PATCH};
use crate::common::{rig_with, Client};
use glam::DVec3;
use gonio_brdf::{Brdf, Material};
use gonio_protocol::table::light as l;
use gonio_sim::{AxisSpec, Coordinate, RigSpec, SimRig};

/// `material` with its tangent turned by `delta` degrees.
fn turned(material: &Material, delta: f64) -> Material {
    let mut m = material.clone();
    match &mut m {
        Material::CookTorranceAniso(c) => c.tangent_deg += delta,
        Material::ConductorAniso(c) => c.tangent_deg += delta,
        other => panic!("not anisotropic: {other:?}"),
    }
    m
}

/// A four-axis rig (the default rig plus a direct-drive stage on ID 4) resting at
/// (θi, θo, φo) with the stage at `stage_deg`, light on and warmed up.
async fn four_axis_rig(stage_deg: f64, pose: (f64, f64, f64), material: &Material) -> SimRig {
    let mut spec = RigSpec { noise: false, material: material.clone(), ..RigSpec::default_rig() };
    spec.axes.push(AxisSpec {
        id: 4,
        name: "sample-stage".into(),
        coordinate: Coordinate::SamplePhi,
        initial_deg: stage_deg,
        ..spec.axes[2].clone()
    });
    (spec.axes[0].initial_deg, spec.axes[1].initial_deg, spec.axes[2].initial_deg) = pose;
    let (sim, c) = rig_with(spec);
    light_on(c).await;
    sim
}

async fn light_on(mut c: Client) {
    c.write_ok(10, l::LED_ON.addr, &[1]).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(c.read(10, l::READY.addr, 1).await.unwrap().params, [1]);
}

fn rot_z(v: DVec3, deg: f64) -> DVec3 {
    let (s, c) = deg.to_radians().sin_cos();
    DVec3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

#[tokio::test(start_paused = true)]
async fn a_turned_sample_renders_as_the_model_with_its_tangent_turned() {
    let satin = Material::preset("satin-plastic").unwrap();
    let (ti, to, po) = (30.0, 35.0, 160.0);
    let (wi, wo) = (dir(ti, 0.0), dir(to, po));
    let mut centre_by_stage = Vec::new();
    for stage in [0.0, 30.0, -75.0, 200.0] {
        let sim = four_axis_rig(stage, (ti, to, po), &satin).await;
        let truth = sim.truth();
        let model = turned(&satin, stage);
        // The sample frame is the rig frame turned by −s.
        assert!((truth.wi - rot_z(wi, -stage)).length() < 1e-9, "stage {stage}");
        assert!((truth.wo - rot_z(wo, -stage)).length() < 1e-9, "stage {stage}");
        let (got, want) = (truth.f(), model.eval(wi, wo));
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() <= 1e-9 * want[c], "stage {stage}: {got:?} {want:?}");
        }
        // The frame: the ROI mean against the closed form at the patch centre, within the
        // second-order spread over the patch (the ROI grid turns with the sample; it is
        // symmetric under p → −p, so first-order variation cancels — see camera.rs).
        let cam = sim.camera();
        let info = cam.sensor();
        let centre = closed_form(&model, wi, wo, 1.0, DVec3::ZERO);
        let peak = centre.iter().copied().fold(0.0, f64::max);
        let t = (2500.0 / (info.gain * peak)).min(0.05);
        let frame = cam.expose((t * 1e6).round() as u32).await.unwrap();
        let t = (t * 1e6).round() * 1e-6;
        let mut spread = [0.0f64; 3];
        for i in 0..17 {
            for j in 0..17 {
                let p = DVec3::new(
                    (i as f64 / 16.0 - 0.5) * PATCH,
                    (j as f64 / 16.0 - 0.5) * PATCH,
                    0.0,
                );
                let p = rot_z(p, stage);
                let (a, b) =
                    (closed_form(&model, wi, wo, 1.0, p), closed_form(&model, wi, wo, 1.0, -p));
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
            assert!(err.abs() <= bound, "stage {stage} ch {c}: err {err} DN, bound {bound}");
        }
        centre_by_stage.push(truth.f()[0]);
    }
    // The stage matters for this sample: the same rig pose sees a different value.
    let (lo, hi) =
        centre_by_stage.iter().fold((f64::MAX, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi > 1.2 * lo, "{centre_by_stage:?}");
}

#[tokio::test(start_paused = true)]
async fn a_three_axis_rig_renders_the_stage_at_zero() {
    let brushed = Material::preset("brushed-aluminium").unwrap();
    let mut spec = RigSpec { noise: false, material: brushed.clone(), ..RigSpec::default_rig() };
    (spec.axes[0].initial_deg, spec.axes[1].initial_deg, spec.axes[2].initial_deg) =
        (30.0, 30.0, 170.0);
    let (sim, c) = rig_with(spec);
    light_on(c).await;
    let truth = sim.truth();
    assert_eq!(truth.joints.sample_phi, 0.0);
    let (wi, wo) = (dir(30.0, 0.0), dir(30.0, 170.0));
    let (got, want) = (truth.f(), brushed.eval(wi, wo));
    for c in 0..3 {
        assert!((got[c] - want[c]).abs() <= 1e-9 * want[c], "{got:?} vs {want:?}");
    }
}
