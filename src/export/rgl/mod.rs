//! RGL-EPFL measured BRDF files (`.bsdf`, Dupuy & Jakob 2018) as Mitsuba 3 (`measured.cpp`),
//! pbrt-v4 (`bxdfs.cpp`, `MeasuredBxDFData::Create`, `MeasuredBxDF::f`) and RGL's `powitacq`
//! read them. Owns the field layout ([`RglLayout`]) and the writer (from a material or resampled
//! samples); the reader is `reader`'s, the container `tensor`'s, the RGB → spectrum step
//! `spectral`'s, the parameterization (warp, NDF, grid) `gonio_brdf::rgl`'s.
//!
//! Fields: `description` (u8), `theta_i`, `phi_i` (f32, radians), `ndf`, `sigma` (f32, [n, n]
//! on the unit square), `vndf`, `luminance` (f32, [φi, θi, N, N]), the values
//! f·cosθo·4σ(ωi)/D(m) at the warped nodes — `rgb` (f32, [φi, θi, 3, N, N]) or `spectra` (f32,
//! [φi, θi, W, N, N]) with `wavelengths` (f32 [W], nm) — and `jacobian` (u8 [1] = 1).
//! Mitsuba reads `rgb` files only in its RGB variants, `spectra` files only in its spectral
//! ones; pbrt-v4 reads only `spectra` files and ignores `jacobian` (it always scales by
//! D/(4σ cosθ), so the values must be jacobian = 1 ones, as ours are). Both take ≤ 2 φi values
//! as an isotropic file; pbrt-v4 reads other φi ranges only when they span the whole circle
//! ([`PhiRange::Full`]); Mitsuba also reads mirrored half and quarter ranges (we write none).

mod reader;
mod resample;
pub mod spectral;
pub mod tensor;

use gonio_brdf::rgl::ndf;
use gonio_brdf::Brdf;

pub use gonio_brdf::rgl::{Grid, Node, PhiRange, RglResolution};

use super::isotropy::Azimuths;
pub use reader::RglBsdf;
pub use resample::{Resampler, RglFill};
pub use tensor::{Dtype, Field, TensorError, TensorFile};

/// How an anisotropic run gets into a `.bsdf`, for the refusal of [`check_isotropic_run`].
const ANISOTROPIC_WAYS_OUT: &str = "the run resampler matches samples by (θi, θo, φd); for the \
    full-φi file fit the run (`gonio fit RUN --model cook-torrance-aniso`) and write the fit \
    (`gonio export --format rgl --from-fit FIT --rgl-azimuths N`), or export CSV or JSON (φi \
    in the sample frame)";

/// Refuses a run the resampler cannot hold: the resampler ([`Resampler`]) matches nodes to
/// samples by (θi, θo, φd), one orientation of the sample, so an anisotropic run
/// (`export::isotropy`'s rule) would put samples of every orientation on every φi slice.
pub fn check_isotropic_run(azimuths: &Azimuths) -> Result<(), String> {
    match azimuths.refusal("the RGL run resampler", ANISOTROPIC_WAYS_OUT) {
        Some(reason) => Err(reason),
        None => Ok(()),
    }
}

/// The channels a file stores its values in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Values {
    /// `rgb`: linear RGB (Mitsuba's RGB variants).
    #[default]
    Rgb,
    /// `spectra` + `wavelengths`: the RGB values uplifted as `spectral` says (Mitsuba's
    /// spectral variants, pbrt-v4).
    Spectral,
}

/// How a file lays out its values: the φi slices and the channels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RglLayout {
    pub phi: PhiRange,
    pub values: Values,
}

impl Default for RglLayout {
    /// Isotropic RGB.
    fn default() -> Self {
        Self { phi: PhiRange::Isotropic, values: Values::Rgb }
    }
}

/// Everything that shapes a file: resolution and layout. A bare [`RglResolution`] is the
/// isotropic RGB file of that resolution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RglOptions {
    pub res: RglResolution,
    pub layout: RglLayout,
}

impl From<RglResolution> for RglOptions {
    fn from(res: RglResolution) -> Self {
        Self { res, layout: RglLayout::default() }
    }
}

/// The isotropic grid of a material: its retro-reflection NDF (`ndf::retro_ndf`) on `res`.
pub fn grid_of(brdf: &dyn Brdf, res: RglResolution) -> Result<Grid, String> {
    grid_with(brdf, res, PhiRange::Isotropic)
}

/// [`grid_of`] with the φi slices of `phi`.
pub fn grid_with(brdf: &dyn Brdf, res: RglResolution, phi: PhiRange) -> Result<Grid, String> {
    check_resolution(res)?;
    phi.check()?;
    if phi.phi_i().len() * res.theta_i * res.warp * res.warp > 256 << 20 {
        return Err(format!("RGL resolution {res:?} with {phi:?} is too large"));
    }
    let d = ndf::retro_ndf(brdf);
    Grid::with_phi_range(&d, res, phi).map_err(|e| format!("RGL grid {res:?}: {e}"))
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

/// The isotropic RGB tensor file of `grid`: [`tensor_with`] with [`Values::Rgb`].
pub fn tensor_from_values(
    grid: &Grid,
    description: &str,
    value: impl FnMut(&Node) -> [f64; 3],
) -> TensorFile {
    tensor_with(grid, Values::Rgb, description, value)
}

/// The tensor file of `grid` (its φi and θi slices) with the value of each node from `value`
/// (f, RGB, 1/sr, at the node's ωi, ωo; not called for nodes below the horizon, which store
/// 0, nor for the full φi range's last slice, a copy of the first), stored as `values`.
/// `luminance` is the BT.709 luminance of f·cosθo·4σ/D — for spectral files also CIE Y of the
/// uplifted spectrum (`spectral`).
pub fn tensor_with(
    grid: &Grid,
    values: Values,
    description: &str,
    mut value: impl FnMut(&Node) -> [f64; 3],
) -> TensorFile {
    let (np, nt, w) = (grid.phi_i.len(), grid.res.theta_i, grid.res.warp);
    let block = nt * w * w;
    let mut data = vec![0f32; np * 3 * block];
    let mut lum = vec![0f32; np * block];
    for k in 0..nt {
        for j in 0..w {
            for i in 0..w {
                for node in grid.nodes_across_phi(k, i, j) {
                    let scale = grid.value_scale(&node);
                    let f = if scale > 0.0 { value(&node) } else { [0.0; 3] };
                    let r = f.map(|v| (v * scale).max(0.0));
                    let ch = match values {
                        Values::Rgb => r,
                        Values::Spectral => spectral::at_knots(r),
                    };
                    let lk = node.l * nt + k;
                    for (c, v) in ch.iter().enumerate() {
                        data[((lk * 3 + c) * w + j) * w + i] = *v as f32;
                    }
                    lum[(lk * w + j) * w + i] = ndf::luminance(r) as f32;
                }
            }
        }
    }
    // A slice with no light at all still needs a density to build the luminance warp.
    for slice in lum.chunks_mut(w * w) {
        if !slice.iter().any(|&v| v > 0.0) {
            slice.iter_mut().for_each(|v| *v = 1.0);
        }
    }
    if np > grid.phi_range.distinct() {
        data.copy_within(..3 * block, (np - 1) * 3 * block);
        lum.copy_within(..block, (np - 1) * block);
    }
    let (n, np64, nt64, w64) = (grid.res.ndf as u64, np as u64, nt as u64, w as u64);
    let mut t = TensorFile::default();
    t.insert("description", Field::u8(&[description.len() as u64], description.as_bytes()));
    t.insert("phi_i", Field::f32(&[np64], &grid.phi_i));
    t.insert("theta_i", Field::f32(&[nt64], &grid.theta_i));
    t.insert("sigma", Field::f32(&[n, n], &grid.sigma_data));
    t.insert("ndf", Field::f32(&[n, n], &grid.ndf_data));
    t.insert("vndf", Field::f32(&[np64, nt64, w64, w64], &grid.vndf_data));
    t.insert("luminance", Field::f32(&[np64, nt64, w64, w64], &lum));
    let shape = [np64, nt64, 3, w64, w64];
    match values {
        Values::Rgb => t.insert("rgb", Field::f32(&shape, &data)),
        Values::Spectral => {
            t.insert("wavelengths", Field::f32(&[3], &spectral::WAVELENGTHS_NM));
            t.insert("spectra", Field::f32(&shape, &data));
        }
    }
    t.insert("jacobian", Field::u8(&[1], &[1]));
    t
}

/// The isotropic RGB tensor file of a model: every node holds the model's f.
pub fn tensor_from_brdf(
    brdf: &dyn Brdf,
    res: RglResolution,
    description: &str,
) -> Result<TensorFile, String> {
    tensor_of_brdf(brdf, res.into(), description)
}

/// The tensor file of a model in any layout: every node holds `brdf.eval(ωi, ωo)`, so an
/// anisotropic model is written by the same code (with [`PhiRange::Full`]; its grid's NDF is
/// then the retro-reflection NDF at φ = 0, a valid if not optimal parameterization).
pub fn tensor_of_brdf(
    brdf: &dyn Brdf,
    opts: RglOptions,
    description: &str,
) -> Result<TensorFile, String> {
    let grid = grid_with(brdf, opts.res, opts.layout.phi)?;
    Ok(tensor_with(&grid, opts.layout.values, description, |n| brdf.eval(n.wi, n.wo)))
}
