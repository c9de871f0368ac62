//! The camera's renderer: radiance of every region-of-interest pixel, L = f(ωi', ωo')·I·cos θi'/r²
//! for that pixel's point on the patch (DESIGN.md §4), from the actual joint geometry and the
//! mounted BRDF. No global illumination, lens or spectrum. Sensor response is `sensor`'s.

use gonio_brdf::Brdf;

use crate::geometry::{irradiance, Scene};

/// Radiance of the `n` × `n` ROI, row-major, RGB, W·m⁻²·sr⁻¹. A blocked light or zero
/// intensity gives zeros.
pub fn radiance(scene: &Scene, brdf: &dyn Brdf, intensity_w_sr: f64, n: u32) -> Vec<[f64; 3]> {
    let mut out = vec![[0.0; 3]; (n as usize) * (n as usize)];
    if scene.blocked || intensity_w_sr <= 0.0 {
        return out;
    }
    for row in 0..n {
        for col in 0..n {
            let p = scene.patch_point(col, row, n);
            let (e, wi) = irradiance(intensity_w_sr, scene.light, p);
            let wo = (scene.camera - p).normalize();
            if e <= 0.0 || wo.z <= 0.0 {
                continue;
            }
            let f = brdf.eval(wi, wo);
            out[(row * n + col) as usize] = [f[0] * e, f[1] * e, f[2] * e];
        }
    }
    out
}
