//! The camera's renderer: radiance of every region-of-interest pixel, L = f(ωi', ωo')·I·cos θi'/r²
//! at that pixel's patch point (DESIGN.md §4), from the actual joints and the mounted BRDF — the
//! frame's f in one `eval_batch`, kept for the scene's next frame (`Footprint`). No global
//! illumination, lens or spectrum. Sensor response is `sensor`'s.

use glam::DVec3;
use gonio_brdf::Brdf;

use crate::geometry::{irradiance, Scene};

/// Radiance of the `n` × `n` ROI, row-major, RGB, W·m⁻²·sr⁻¹. A blocked light or zero
/// intensity gives zeros; so does a pixel whose point the light or the camera sees from
/// below the patch's plane.
///
/// Per pixel p (`Scene::patch_point`): E = I·cos θi'/r² and ωi' (`geometry::irradiance`),
/// ωo' = normalize(camera − p); then f(ωi', ωo') for every pixel at once, L = f·E.
pub fn radiance(scene: &Scene, brdf: &dyn Brdf, intensity_w_sr: f64, n: u32) -> Vec<[f64; 3]> {
    if scene.blocked || intensity_w_sr <= 0.0 {
        return vec![[0.0; 3]; (n as usize) * (n as usize)];
    }
    Footprint::new(scene, brdf, n).radiance(intensity_w_sr)
}

/// What [`radiance`] owes to the scene and the material alone, not to the light's intensity:
/// per pixel f(ωi', ωo') and whether the camera sees the point from above. The frames of one
/// scene (a bracket at rest) share it; [`Footprint::radiance`] adds the intensity (E per
/// pixel), the same numbers as `radiance` gives.
#[derive(Clone, Debug)]
pub struct Footprint {
    scene: Scene,
    n: u32,
    /// f per pixel, row-major, 1/sr.
    f: Vec<[f64; 3]>,
    /// ωo'·z > 0 per pixel.
    seen: Vec<bool>,
}

impl Footprint {
    /// The footprint of `brdf` in `scene` on the `n` × `n` ROI: one `eval_batch`.
    pub fn new(scene: &Scene, brdf: &dyn Brdf, n: u32) -> Self {
        let px = (n as usize) * (n as usize);
        let mut wi = Vec::with_capacity(px);
        let mut wo = Vec::with_capacity(px);
        let mut seen = Vec::with_capacity(px);
        for row in 0..n {
            for col in 0..n {
                let p = scene.patch_point(col, row, n);
                let wo_p: DVec3 = (scene.camera - p).normalize();
                wi.push(irradiance(1.0, scene.light, p).1); // ωi' is the intensity's own
                wo.push(wo_p);
                seen.push(wo_p.z > 0.0);
            }
        }
        let mut f = vec![[0.0; 3]; px];
        brdf.eval_batch(&wi, &wo, &mut f);
        Footprint { scene: *scene, n, f, seen }
    }

    /// True when this is the footprint of `scene` (bit for bit: what every pixel's geometry is
    /// computed from) on an `n` × `n` ROI; the material is the caller's to match.
    pub fn is_of(&self, scene: &Scene, n: u32) -> bool {
        let bits = |s: &Scene| {
            let v = |d: DVec3| d.to_array().map(f64::to_bits);
            (v(s.light), v(s.camera), s.patch_m.to_bits(), s.blocked)
        };
        self.n == n && bits(&self.scene) == bits(scene)
    }

    /// [`radiance`] under a light of `intensity_w_sr`: L = f·E per pixel, E from
    /// `geometry::irradiance`; zeros when blocked or dark.
    pub fn radiance(&self, intensity_w_sr: f64) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0; 3]; self.f.len()];
        if self.scene.blocked || intensity_w_sr <= 0.0 {
            return out;
        }
        let n = self.n;
        let pixels = (0..n).flat_map(|row| (0..n).map(move |col| (col, row)));
        for (((l, f), &seen), (col, row)) in out.iter_mut().zip(&self.f).zip(&self.seen).zip(pixels)
        {
            let p = self.scene.patch_point(col, row, n);
            let (e, _) = irradiance(intensity_w_sr, self.scene.light, p);
            if e > 0.0 && seen {
                *l = [f[0] * e, f[1] * e, f[2] * e];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::JointAngles;
    use crate::sensor;
    use crate::spec::{GeometrySpec, SensorSpec};
    use gonio_brdf::Material;
    use rand::SeedableRng;

    /// The formula pixel by pixel with the scalar `Brdf::eval` (the renderer before the batch).
    fn radiance_per_pixel(scene: &Scene, brdf: &dyn Brdf, i: f64, n: u32) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0; 3]; (n * n) as usize];
        if scene.blocked || i <= 0.0 {
            return out;
        }
        for row in 0..n {
            for col in 0..n {
                let p = scene.patch_point(col, row, n);
                let (e, wi) = irradiance(i, scene.light, p);
                let wo = (scene.camera - p).normalize();
                if e > 0.0 && wo.z > 0.0 {
                    let f = brdf.eval(wi, wo);
                    out[(row * n + col) as usize] = [f[0] * e, f[1] * e, f[2] * e];
                }
            }
        }
        out
    }

    /// Poses over the rig's range, the specular peak among them, some near grazing.
    fn scenes(g: &GeometrySpec) -> Vec<Scene> {
        let d = |x: f64| x.to_radians();
        let mut out = Vec::new();
        for ti in [-80.0, -45.0, -10.0, 0.0, 20.0, 45.0, 70.0, 84.0] {
            for to in [0.0, 15.0, 30.0, 45.0, 60.0, 84.0] {
                for po in [0.0, 90.0, 180.0, 300.0] {
                    let j = JointAngles {
                        theta_i: d(ti),
                        theta_o: d(to),
                        phi_o: d(po),
                        ..Default::default()
                    };
                    out.push(Scene::new(&j, g));
                }
            }
        }
        out
    }

    /// The batch renderer against the per-pixel formula: every pixel within 1e-12 relative
    /// (of 1e-200 for values below it: a lobe's far tail, e^−700, is 0 in the kernel), and the sensor's frames from the two, with the same seed, identical to the last bit —
    /// so a capture's samples are those of the renderer before the batch.
    #[test]
    fn batch_frames_equal_the_per_pixel_formula() {
        let g = GeometrySpec::default();
        let spec = SensorSpec::default();
        let n = spec.roi_px;
        for name in ["red-plastic", "glossy-black", "gold", "two-lobe-plastic", "satin-plastic"] {
            let m = Material::preset(name).unwrap();
            for (k, scene) in scenes(&g).iter().enumerate() {
                let want = radiance_per_pixel(scene, &m, 2.0, n);
                let got = radiance(scene, &m, 2.0, n);
                for (a, b) in got.iter().zip(&want) {
                    for c in 0..3 {
                        let tol = 1e-12 * b[c].abs().max(1e-200);
                        assert!((a[c] - b[c]).abs() <= tol, "{name} scene {k}: {a:?} {b:?}");
                    }
                }
                // A diffuse base lights every pixel of an open scene: the frames compared are real.
                let lit = want.iter().filter(|l| l[0] > 0.0).count();
                assert!(name != "red-plastic" || scene.blocked || lit > 0, "scene {k}: dark");
                // An exposure that puts the brightest pixel near 2,000 DN (noise on).
                let peak = want.iter().map(|l| l[1]).fold(0.0, f64::max);
                let t = if peak > 0.0 { 2000.0 / (spec.gain * peak) } else { 0.01 };
                let frame = |l: &[[f64; 3]]| {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(k as u64);
                    sensor::expose(l, n, n, t, &spec, true, &mut rng)
                };
                assert!(frame(&got) == frame(&want), "{name} scene {k}: frames differ");
            }
        }
    }

    /// A footprint serves every frame of its scene: under any intensity the same radiance as
    /// `radiance` renders afresh, to the bit; it is the footprint of its scene only.
    #[test]
    fn a_footprint_renders_what_radiance_does_at_any_intensity() {
        let g = GeometrySpec::default();
        let n = SensorSpec::default().roi_px;
        let m = Material::preset("two-lobe-plastic").unwrap();
        for scene in scenes(&g).iter().step_by(7) {
            let fp = Footprint::new(scene, &m, n);
            for i in [0.0, 0.5, 2.0, 2.000_000_1, 37.0] {
                assert!(fp.radiance(i) == radiance(scene, &m, i, n), "{scene:?} at {i} W/sr");
            }
            assert!(fp.is_of(scene, n) && !fp.is_of(scene, n - 1));
            let moved = Scene { light: scene.light * (1.0 + f64::EPSILON), ..*scene };
            assert!(!fp.is_of(&moved, n));
        }
    }

    #[test]
    fn blocked_or_dark_light_renders_zeros() {
        let g = GeometrySpec::default();
        let m = Material::preset("red-plastic").unwrap();
        let j = JointAngles { theta_i: 0.3, theta_o: 0.31, ..Default::default() };
        let blocked = Scene::new(&j, &g);
        assert!(blocked.blocked);
        assert!(radiance(&blocked, &m, 2.0, 8).iter().all(|l| *l == [0.0; 3]));
        let open = Scene::new(&JointAngles { theta_o: 0.8, ..j }, &g);
        assert!(radiance(&open, &m, 0.0, 8).iter().all(|l| *l == [0.0; 3]));
        assert!(radiance(&open, &m, 2.0, 8).iter().all(|l| l[0] > 0.0));
    }
}
