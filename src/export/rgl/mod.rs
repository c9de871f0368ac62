//! RGL-EPFL measured BRDF files (`.bsdf`, Dupuy & Jakob 2018), as Mitsuba 3's `measured` BSDF
//! (`src/bsdfs/measured.cpp`) and RGL's reference reader (`powitacq_rgb.inl`, `BRDF::BRDF` and
//! `BRDF::eval`) read them: fields `description` (u8), `theta_i`, `phi_i` (f32, radians),
//! `ndf`, `sigma` (f32, [n, n] on the unit square), `vndf`, `luminance` (f32,
//! [φi, θi, N, N]), `rgb` (f32, [φi, θi, 3, N, N]: f·cosθo·4σ(ωi)/D(m) at the warped nodes) and
//! `jacobian` (u8 [1] = 1). Isotropic (one φi). Owns the field layout, the writer (from a
//! material or resampled samples) and the reader; the container is `tensor`; the
//! parameterization (warp, NDF, grid) is `gonio_brdf::rgl`'s.

mod resample;
pub mod tensor;

use glam::DVec3;
use gonio_brdf::rgl::{grid, ndf, warp};
use gonio_brdf::Brdf;

pub use gonio_brdf::rgl::{Grid, Node, RglResolution};
pub use resample::{Resampler, RglFill};
pub use tensor::{Dtype, Field, TensorError, TensorFile};
use warp::Marginal2D;

/// The grid of a material: its retro-reflection NDF (`ndf::retro_ndf`) on `res`.
pub fn grid_of(brdf: &dyn Brdf, res: RglResolution) -> Result<Grid, String> {
    check_resolution(res)?;
    let d = ndf::retro_ndf(brdf);
    Grid::new(&d, res).map_err(|e| format!("RGL grid {res:?}: {e}"))
}

/// Why a resolution cannot make a file.
pub fn check_resolution(res: RglResolution) -> Result<(), String> {
    if res.theta_i < 2 || res.warp < 2 || res.ndf < 2 {
        return Err(format!("RGL resolution {res:?}: every size must be at least 2"));
    }
    if res.theta_i * res.warp * res.warp > 64 << 20 || res.ndf > 4096 {
        return Err(format!("RGL resolution {res:?} is too large"));
    }
    Ok(())
}

/// The tensor file of `grid` with the value of each node from `value` (f, RGB, 1/sr, at the
/// node's ωi, ωo; not called for nodes below the horizon, which store 0).
pub fn tensor_from_values(
    grid: &Grid,
    description: &str,
    mut value: impl FnMut(&Node) -> [f64; 3],
) -> TensorFile {
    let (nt, w) = (grid.res.theta_i, grid.res.warp);
    let mut rgb = vec![0f32; nt * 3 * w * w];
    let mut lum = vec![0f32; nt * w * w];
    for k in 0..nt {
        for j in 0..w {
            for i in 0..w {
                let node = grid.node(k, i, j);
                let scale = grid.value_scale(&node);
                let f = if scale > 0.0 { value(&node) } else { [0.0; 3] };
                let r = f.map(|v| (v * scale).max(0.0));
                for (c, rc) in r.iter().enumerate() {
                    rgb[((k * 3 + c) * w + j) * w + i] = *rc as f32;
                }
                lum[(k * w + j) * w + i] = ndf::luminance(r) as f32;
            }
        }
        // A slice with no light at all still needs a density to build the luminance warp.
        let slice = &mut lum[k * w * w..(k + 1) * w * w];
        if !slice.iter().any(|&v| v > 0.0) {
            slice.iter_mut().for_each(|v| *v = 1.0);
        }
    }
    let (n, nt64, w64) = (grid.res.ndf as u64, nt as u64, w as u64);
    let mut t = TensorFile::default();
    t.insert("description", Field::u8(&[description.len() as u64], description.as_bytes()));
    t.insert("phi_i", Field::f32(&[1], &[0.0]));
    t.insert("theta_i", Field::f32(&[nt64], &grid.theta_i));
    t.insert("sigma", Field::f32(&[n, n], &grid.sigma_data));
    t.insert("ndf", Field::f32(&[n, n], &grid.ndf_data));
    t.insert("vndf", Field::f32(&[1, nt64, w64, w64], &grid.vndf_data));
    t.insert("luminance", Field::f32(&[1, nt64, w64, w64], &lum));
    t.insert("rgb", Field::f32(&[1, nt64, 3, w64, w64], &rgb));
    t.insert("jacobian", Field::u8(&[1], &[1]));
    t
}

/// The tensor file of a model: every node holds the model's f.
pub fn tensor_from_brdf(
    brdf: &dyn Brdf,
    res: RglResolution,
    description: &str,
) -> Result<TensorFile, String> {
    let grid = grid_of(brdf, res)?;
    Ok(tensor_from_values(&grid, description, |n| brdf.eval(n.wi, n.wo)))
}

/// A `.bsdf` file read back: the warps Mitsuba builds from it, and its evaluation.
#[derive(Clone, Debug)]
pub struct RglBsdf {
    pub description: String,
    pub theta_i: Vec<f32>,
    pub phi_i: Vec<f32>,
    pub isotropic: bool,
    pub jacobian: bool,
    /// Channels of `rgb` (3) or of `spectra` (the wavelengths).
    pub channels: Vec<f32>,
    /// Resolution of the value grid (N).
    pub warp: usize,
    ndf: Marginal2D,
    sigma: Marginal2D,
    vndf: Marginal2D,
    spectra: Marginal2D,
}

fn bad(f: &Field, what: String) -> TensorError {
    TensorError { offset: f.offset, what }
}

impl RglBsdf {
    /// Checks the structure Mitsuba checks (`Measured::Measured`) and builds the warps; every
    /// mismatch names the field, its offset and the expected shape or type.
    pub fn from_tensor(t: &TensorFile) -> Result<Self, TensorError> {
        let description = t.expect("description", Dtype::UInt8, 1)?;
        let theta_i = t.expect("theta_i", Dtype::Float32, 1)?;
        let phi_i = t.expect("phi_i", Dtype::Float32, 1)?;
        let ndf = t.expect("ndf", Dtype::Float32, 2)?;
        let sigma = t.expect("sigma", Dtype::Float32, 2)?;
        let vndf = t.expect("vndf", Dtype::Float32, 4)?;
        t.expect("luminance", Dtype::Float32, 4)?;
        let jacobian = t.expect("jacobian", Dtype::UInt8, 1)?;
        let spectral = t.get("wavelengths").is_some();
        let (spectra, channels) = if spectral {
            let wl = t.expect("wavelengths", Dtype::Float32, 1)?;
            (t.expect("spectra", Dtype::Float32, 5)?, wl.as_f32())
        } else {
            (t.expect("rgb", Dtype::Float32, 5)?, vec![0.0, 1.0, 2.0])
        };
        let (np, nt) = (phi_i.shape[0], theta_i.shape[0]);
        let s = &spectra.shape;
        if vndf.shape[0] != np || vndf.shape[1] != nt {
            return Err(bad(
                vndf,
                format!("vndf shape {:?}: expected [{np}, {nt}, …]", vndf.shape),
            ));
        }
        if s[0] != np || s[1] != nt || s[2] != channels.len() as u64 || s[3] != s[4] {
            return Err(bad(
                spectra,
                format!("values shape {s:?}: expected [{np}, {nt}, {}, N, N]", channels.len()),
            ));
        }
        if vndf.shape[2] < 2 || vndf.shape[3] < 2 || s[3] < 2 || ndf.shape.iter().any(|&d| d < 2) {
            return Err(bad(vndf, "every 2D table needs at least 2 × 2 values".into()));
        }
        if jacobian.shape[0] != 1 {
            return Err(bad(
                jacobian,
                format!("jacobian shape {:?}: expected [1]", jacobian.shape),
            ));
        }
        let phi = phi_i.as_f32();
        let isotropic = phi.len() <= 2;
        if !isotropic {
            let span = phi[phi.len() - 1] - phi[0];
            let reduction = (2.0 * std::f32::consts::PI / span).round();
            if reduction != 1.0 {
                return Err(bad(
                    phi_i,
                    format!("anisotropic file with symmetry reduction {reduction}: only full φi ranges are read"),
                ));
            }
        }
        let theta = theta_i.as_f32();
        let u32s = |v: u64| v as u32;
        let w = |e: warp::WarpError, f: &Field| bad(f, e.to_string());
        let ndf_w = Marginal2D::new(
            &ndf.as_f32(),
            [u32s(ndf.shape[1]), u32s(ndf.shape[0])],
            vec![],
            false,
            false,
        )
        .map_err(|e| w(e, ndf))?;
        let sigma_w = Marginal2D::new(
            &sigma.as_f32(),
            [u32s(sigma.shape[1]), u32s(sigma.shape[0])],
            vec![],
            false,
            false,
        )
        .map_err(|e| w(e, sigma))?;
        let vndf_w = Marginal2D::new(
            &vndf.as_f32(),
            [u32s(vndf.shape[3]), u32s(vndf.shape[2])],
            vec![phi.clone(), theta.clone()],
            true,
            true,
        )
        .map_err(|e| w(e, vndf))?;
        let spectra_w = Marginal2D::new(
            &spectra.as_f32(),
            [u32s(s[4]), u32s(s[3])],
            vec![phi.clone(), theta.clone(), channels.clone()],
            false,
            false,
        )
        .map_err(|e| w(e, spectra))?;
        Ok(Self {
            description: String::from_utf8_lossy(&description.bytes).into_owned(),
            theta_i: theta,
            phi_i: phi,
            isotropic,
            jacobian: jacobian.bytes[0] != 0,
            channels,
            warp: s[3] as usize,
            ndf: ndf_w,
            sigma: sigma_w,
            vndf: vndf_w,
            spectra: spectra_w,
        })
    }

    /// Parses and checks a `.bsdf` file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, TensorError> {
        Self::from_tensor(&TensorFile::from_bytes(bytes)?)
    }

    /// f·cosθo per channel, exactly as Mitsuba's `Measured::eval` computes it (f32): 0 when
    /// either direction is at or below the horizon.
    pub fn eval_cos(&self, wi: DVec3, wo: DVec3) -> Vec<f64> {
        let n = self.channels.len();
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return vec![0.0; n];
        }
        let (wi, wo) = (wi.as_vec3(), wo.as_vec3());
        let m = (wi + wo).normalize();
        let elevation = |d: glam::Vec3| {
            2.0 * (0.5 * (d.x * d.x + d.y * d.y + (d.z - 1.0) * (d.z - 1.0)).sqrt())
                .clamp(-1.0, 1.0)
                .asin()
        };
        let pi = std::f32::consts::PI;
        let theta2u = |t: f32| (t * (2.0 / pi)).sqrt();
        let phi2u = |p: f32| (p + pi) / (2.0 * pi);
        let (theta_i, phi_i) = (elevation(wi), wi.y.atan2(wi.x));
        let (theta_m, phi_m) = (elevation(m), m.y.atan2(m.x));
        let u_wi = [theta2u(theta_i), phi2u(phi_i)];
        let mut u_m = [theta2u(theta_m), phi2u(if self.isotropic { phi_m - phi_i } else { phi_m })];
        u_m[1] -= u_m[1].floor();
        let params = [phi_i, theta_i];
        let (sample, _) = self.vndf.invert(u_m, &params);
        let scale = if self.jacobian {
            self.ndf.eval(u_m, &params) / (4.0 * self.sigma.eval(u_wi, &params))
        } else {
            1.0
        };
        self.channels
            .iter()
            .map(|&c| f64::from(self.spectra.eval(sample, &[phi_i, theta_i, c]) * scale))
            .collect()
    }

    /// f (RGB, 1/sr) of an RGB file: [`Self::eval_cos`] / cos θo.
    pub fn eval_rgb(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let v = self.eval_cos(wi, wo);
        if wo.z <= 0.0 || v.len() < 3 {
            return [0.0; 3];
        }
        [v[0] / wo.z, v[1] / wo.z, v[2] / wo.z]
    }

    /// The direction pairs the file's value grid stands for: each θi slice (at φi = 0) and
    /// each node of its N × N grid through the file's own VNDF warp, above the horizon.
    pub fn node_pairs(&self) -> Vec<(DVec3, DVec3)> {
        let w = (self.warp - 1) as f32;
        let mut out = Vec::new();
        for &ti in &self.theta_i {
            let wi = DVec3::new(f64::from(ti).sin(), 0.0, f64::from(ti).cos());
            for j in 0..self.warp {
                for i in 0..self.warp {
                    let (u_m, _) = self.vndf.sample([i as f32 / w, j as f32 / w], &[0.0, ti]);
                    let m = gonio_brdf::coords::spherical_to_vec(
                        grid::u2theta(f64::from(u_m[0])),
                        grid::u2phi(f64::from(u_m[1])),
                    );
                    let wo = 2.0 * wi.dot(m) * m - wi;
                    if wo.z > 1e-6 && wi.z > 1e-6 {
                        out.push((wi, wo.normalize()));
                    }
                }
            }
        }
        out
    }
}

impl Brdf for RglBsdf {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        self.eval_rgb(wi, wo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_brdf::Material;

    /// Relative RMS error √(Σ(a − b)²/Σb²) of the file read back against its model, per
    /// channel, over a grid of pairs with θ ≤ 85°.
    fn read_back_error(m: &Material, res: RglResolution) -> [f64; 3] {
        let t = tensor_from_brdf(m, res, "test").unwrap();
        let b = RglBsdf::from_tensor(&t).unwrap();
        let (mut num, mut den) = ([0.0; 3], [0.0; 3]);
        for a in 0..12 {
            for c in 0..12 {
                for p in 0..12 {
                    let wi = gonio_brdf::coords::spherical_to_vec(
                        (3.0 + 7.0 * a as f64).to_radians(),
                        0.3,
                    );
                    let wo = gonio_brdf::coords::spherical_to_vec(
                        (3.0 + 7.0 * c as f64).to_radians(),
                        0.3 + (15.0 * p as f64 + 1.0).to_radians(),
                    );
                    let (x, y) = (b.eval(wi, wo), m.eval(wi, wo));
                    for ch in 0..3 {
                        num[ch] += (x[ch] - y[ch]).powi(2);
                        den[ch] += y[ch] * y[ch];
                    }
                }
            }
        }
        [0, 1, 2].map(|c| (num[c] / den[c]).sqrt())
    }

    #[test]
    fn files_read_back_close_to_their_material() {
        for name in ["red-plastic", "gold", "blue-satin", "grey-card"] {
            let m = Material::preset(name).unwrap();
            let e = read_back_error(&m, RglResolution::default());
            println!("{name}: {e:?}");
            assert!(e.iter().all(|&x| x < 0.02), "{name}: {e:?}");
        }
    }
}
