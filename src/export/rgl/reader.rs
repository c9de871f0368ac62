//! Reading a `.bsdf` file back: the structure checks Mitsuba 3 (`Measured::Measured`) and
//! pbrt-v4 (`MeasuredBxDFData::Create`) make, the warps they build, and their evaluation
//! (`Measured::eval`, in f32) for RGB and spectral files, isotropic or over the full φi range.
//! Owns the reading; the writing is `rgl`'s, the container `tensor`'s.

use glam::DVec3;
use gonio_brdf::rgl::{grid, warp};
use gonio_brdf::Brdf;
use warp::Marginal2D;

use super::spectral;
use super::tensor::{Dtype, Field, TensorError, TensorFile};

/// A `.bsdf` file read back: the warps Mitsuba builds from it, and its evaluation.
#[derive(Clone, Debug)]
pub struct RglBsdf {
    pub description: String,
    pub theta_i: Vec<f32>,
    pub phi_i: Vec<f32>,
    pub isotropic: bool,
    pub jacobian: bool,
    /// A `spectra` + `wavelengths` file (else `rgb`).
    pub spectral: bool,
    /// Channels of `rgb` (0, 1, 2) or of `spectra` (the wavelengths, nm).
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

/// The fields the readers require, their types and ranks checked.
struct Fields<'a> {
    description: &'a Field,
    theta_i: &'a Field,
    phi_i: &'a Field,
    ndf: &'a Field,
    sigma: &'a Field,
    vndf: &'a Field,
    luminance: &'a Field,
    jacobian: &'a Field,
    /// `spectra` or `rgb`.
    values: &'a Field,
    /// `wavelengths` of a spectral file.
    wavelengths: Option<&'a Field>,
}

impl<'a> Fields<'a> {
    fn of(t: &'a TensorFile) -> Result<Self, TensorError> {
        let wavelengths = match t.get("wavelengths") {
            Some(_) => Some(t.expect("wavelengths", Dtype::Float32, 1)?),
            None => None,
        };
        let values = match wavelengths {
            Some(_) => t.expect("spectra", Dtype::Float32, 5)?,
            None => t.expect("rgb", Dtype::Float32, 5)?,
        };
        Ok(Self {
            description: t.expect("description", Dtype::UInt8, 1)?,
            theta_i: t.expect("theta_i", Dtype::Float32, 1)?,
            phi_i: t.expect("phi_i", Dtype::Float32, 1)?,
            ndf: t.expect("ndf", Dtype::Float32, 2)?,
            sigma: t.expect("sigma", Dtype::Float32, 2)?,
            vndf: t.expect("vndf", Dtype::Float32, 4)?,
            luminance: t.expect("luminance", Dtype::Float32, 4)?,
            jacobian: t.expect("jacobian", Dtype::UInt8, 1)?,
            values,
            wavelengths,
        })
    }

    /// The channel values: `wavelengths` (finite, positive, increasing: the readers search
    /// them for the interval of λ) or 0, 1, 2 for `rgb`.
    fn channels(&self) -> Result<Vec<f32>, TensorError> {
        let Some(wl) = self.wavelengths else { return Ok(vec![0.0, 1.0, 2.0]) };
        let v = wl.as_f32();
        if v.is_empty() {
            return Err(bad(wl, "field `wavelengths` is empty: expected ≥ 1 value (nm)".into()));
        }
        if let Some(k) = v.iter().position(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(bad(wl, format!("`wavelengths`[{k}] = {}: expected nm > 0", v[k])));
        }
        if let Some(k) = v.windows(2).position(|p| p[1] <= p[0]) {
            return Err(bad(
                wl,
                format!(
                    "`wavelengths` must increase: [{k}] = {} then [{}] = {}",
                    v[k],
                    k + 1,
                    v[k + 1]
                ),
            ));
        }
        Ok(v)
    }

    /// The shape checks of Mitsuba and pbrt-v4: φi and θi counts, the channels, N × N.
    fn check_shapes(&self, channels: usize) -> Result<(), TensorError> {
        let (np, nt) = (self.phi_i.shape[0], self.theta_i.shape[0]);
        let name = if self.wavelengths.is_some() { "spectra" } else { "rgb" };
        let (vndf, lum, s) = (self.vndf, self.luminance, &self.values.shape);
        if vndf.shape[0] != np || vndf.shape[1] != nt {
            return Err(bad(
                vndf,
                format!("vndf shape {:?}: expected [{np}, {nt}, …]", vndf.shape),
            ));
        }
        if s[0] != np || s[1] != nt || s[3] != s[4] {
            return Err(bad(
                self.values,
                format!("`{name}` shape {s:?}: expected [{np}, {nt}, {channels}, N, N]"),
            ));
        }
        if s[2] != channels as u64 {
            let what = match self.wavelengths {
                Some(w) => format!(
                    "`spectra` has {} channels (shape {s:?}) but `wavelengths` has shape {:?}: \
                     expected one wavelength per channel",
                    s[2], w.shape
                ),
                None => format!("`rgb` shape {s:?}: expected 3 channels on axis 2"),
            };
            return Err(bad(self.values, what));
        }
        if lum.shape[0] != np || lum.shape[1] != nt || lum.shape[2] != s[3] || lum.shape[3] != s[4]
        {
            return Err(bad(
                lum,
                format!(
                    "luminance shape {:?}: expected [{np}, {nt}, {}, {}]",
                    lum.shape, s[3], s[4]
                ),
            ));
        }
        if vndf.shape[2] < 2
            || vndf.shape[3] < 2
            || s[3] < 2
            || self.ndf.shape.iter().any(|&d| d < 2)
        {
            return Err(bad(vndf, "every 2D table needs at least 2 × 2 values".into()));
        }
        if self.jacobian.shape[0] != 1 {
            return Err(bad(
                self.jacobian,
                format!("jacobian shape {:?}: expected [1]", self.jacobian.shape),
            ));
        }
        Ok(())
    }
}

impl RglBsdf {
    /// Checks the structure Mitsuba checks (`Measured::Measured`) and builds the warps; every
    /// mismatch names the field, its offset and the expected shape or type.
    pub fn from_tensor(t: &TensorFile) -> Result<Self, TensorError> {
        let f = Fields::of(t)?;
        let channels = f.channels()?;
        f.check_shapes(channels.len())?;
        let phi = f.phi_i.as_f32();
        let isotropic = phi.len() <= 2;
        if !isotropic {
            let span = phi[phi.len() - 1] - phi[0];
            let reduction = (2.0 * std::f32::consts::PI / span).round();
            if reduction != 1.0 {
                return Err(bad(
                    f.phi_i,
                    format!("anisotropic file with symmetry reduction {reduction}: only full φi ranges are read"),
                ));
            }
        }
        let theta = f.theta_i.as_f32();
        let u32s = |v: u64| v as u32;
        let w = |e: warp::WarpError, f: &Field| bad(f, e.to_string());
        let plain = |f: &Field| {
            Marginal2D::new(&f.as_f32(), [u32s(f.shape[1]), u32s(f.shape[0])], vec![], false, false)
                .map_err(|e| w(e, f))
        };
        let vndf = f.vndf;
        let vndf_w = Marginal2D::new(
            &vndf.as_f32(),
            [u32s(vndf.shape[3]), u32s(vndf.shape[2])],
            vec![phi.clone(), theta.clone()],
            true,
            true,
        )
        .map_err(|e| w(e, vndf))?;
        let s = &f.values.shape;
        let spectra_w = Marginal2D::new(
            &f.values.as_f32(),
            [u32s(s[4]), u32s(s[3])],
            vec![phi.clone(), theta.clone(), channels.clone()],
            false,
            false,
        )
        .map_err(|e| w(e, f.values))?;
        Ok(Self {
            description: String::from_utf8_lossy(&f.description.bytes).into_owned(),
            theta_i: theta,
            phi_i: phi,
            isotropic,
            jacobian: f.jacobian.bytes[0] != 0,
            spectral: f.wavelengths.is_some(),
            channels,
            warp: s[3] as usize,
            ndf: plain(f.ndf)?,
            sigma: plain(f.sigma)?,
            vndf: vndf_w,
            spectra: spectra_w,
        })
    }

    /// Parses and checks a `.bsdf` file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, TensorError> {
        Self::from_tensor(&TensorFile::from_bytes(bytes)?)
    }

    /// f·cosθo per channel of the file ([`Self::channels`]).
    pub fn eval_cos(&self, wi: DVec3, wo: DVec3) -> Vec<f64> {
        self.eval_cos_at(wi, wo, &self.channels)
    }

    /// f·cosθo at the channel values `at` (wavelengths in nm for a spectral file, linearly
    /// interpolated and clamped at the ends as the readers do), exactly as Mitsuba's
    /// `Measured::eval` computes it (f32): 0 when either direction is at or below the horizon.
    pub fn eval_cos_at(&self, wi: DVec3, wo: DVec3, at: &[f32]) -> Vec<f64> {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return vec![0.0; at.len()];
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
        at.iter()
            .map(|&c| f64::from(self.spectra.eval(sample, &[phi_i, theta_i, c]) * scale))
            .collect()
    }

    /// f (RGB, 1/sr): [`Self::eval_cos`] / cos θo; for a spectral file the spectrum at the
    /// uplift's knots turned back into RGB (`spectral::rgb_of_knots`: exact for our files).
    pub fn eval_rgb(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        if wo.z <= 0.0 {
            return [0.0; 3];
        }
        let v = if self.spectral {
            let s = self.eval_cos_at(wi, wo, &spectral::WAVELENGTHS_NM);
            spectral::rgb_of_knots([s[0], s[1], s[2]])
        } else {
            let v = self.eval_cos(wi, wo);
            [v[0], v[1], v[2]]
        };
        v.map(|x| x / wo.z)
    }

    /// The direction pairs the file's value grid stands for: each (φi, θi) slice (the full
    /// range's last slice, a repeat of the first, left out) and each node of its N × N grid
    /// through the file's own VNDF warp, above the horizon.
    pub fn node_pairs(&self) -> Vec<(DVec3, DVec3)> {
        let w = (self.warp - 1) as f32;
        let slices: &[f32] =
            if self.isotropic { &[0.0] } else { &self.phi_i[..self.phi_i.len() - 1] };
        let mut out = Vec::new();
        for &pi in slices {
            for &ti in &self.theta_i {
                let wi = gonio_brdf::coords::spherical_to_vec(f64::from(ti), f64::from(pi));
                for j in 0..self.warp {
                    for i in 0..self.warp {
                        let (u_m, _) = self.vndf.sample([i as f32 / w, j as f32 / w], &[pi, ti]);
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
    use super::super::{tensor_from_brdf, tensor_of_brdf, RglLayout, RglOptions, Values};
    use super::*;
    use gonio_brdf::rgl::{PhiRange, RglResolution};
    use gonio_brdf::Material;

    /// Relative RMS error √(Σ(a − b)²/Σb²) of a file read back against its model, per
    /// channel, over a grid of pairs with θ ≤ 85° (ωi at azimuth `phi_i`).
    fn read_back_error(m: &Material, b: &RglBsdf, phi_i: f64) -> [f64; 3] {
        let (mut num, mut den) = ([0.0; 3], [0.0; 3]);
        for a in 0..12 {
            for c in 0..12 {
                for p in 0..12 {
                    let wi = gonio_brdf::coords::spherical_to_vec(
                        (3.0 + 7.0 * a as f64).to_radians(),
                        phi_i,
                    );
                    let wo = gonio_brdf::coords::spherical_to_vec(
                        (3.0 + 7.0 * c as f64).to_radians(),
                        phi_i + (15.0 * p as f64 + 1.0).to_radians(),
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
            let t = tensor_from_brdf(&m, RglResolution::default(), "test").unwrap();
            let e = read_back_error(&m, &RglBsdf::from_tensor(&t).unwrap(), 0.3);
            println!("{name}: {e:?}");
            assert!(e.iter().all(|&x| x < 0.02), "{name}: {e:?}");
        }
    }

    /// A spectral file holds the RGB file's values at the uplift's knots: read back as RGB it
    /// is the RGB file to the bit; over the full φi range it reads back as well on its slices.
    #[test]
    fn spectral_and_full_range_files_read_back_as_their_material() {
        let m = Material::preset("red-plastic").unwrap();
        let res = RglResolution { theta_i: 12, warp: 32, ndf: 32 };
        let rgb = RglBsdf::from_tensor(&tensor_from_brdf(&m, res, "x").unwrap()).unwrap();
        let layout = RglLayout { phi: PhiRange::Isotropic, values: Values::Spectral };
        let t = tensor_of_brdf(&m, RglOptions { res, layout }, "x").unwrap();
        let spec = RglBsdf::from_tensor(&t).unwrap();
        assert!(spec.spectral && spec.isotropic);
        for (wi, wo) in rgb.node_pairs().into_iter().step_by(97) {
            assert_eq!(spec.eval(wi, wo), rgb.eval(wi, wo));
        }
        // On its φi slices (here l = 3 and 13 of 16) a full-range file holds the nodes of
        // the material as an isotropic file does; between them the readers interpolate (the
        // Mitsuba test in tests/it/formats.rs measures that).
        let layout = RglLayout { phi: PhiRange::Full { azimuths: 16 }, values: Values::Spectral };
        let t = tensor_of_brdf(&m, RglOptions { res, layout }, "x").unwrap();
        let full = RglBsdf::from_tensor(&t).unwrap();
        assert!(!full.isotropic && full.phi_i.len() == 17);
        let iso = read_back_error(&m, &rgb, 0.3);
        for l in [3, 13] {
            let phi = f64::from(full.phi_i[l]);
            let e = read_back_error(&m, &full, phi);
            println!("full φi at slice {l} ({phi:.3}): {e:?} (isotropic file {iso:?})");
            assert!(e.iter().zip(&iso).all(|(f, i)| *f < 1.5 * i + 0.005), "{e:?} vs {iso:?}");
        }
    }
}
