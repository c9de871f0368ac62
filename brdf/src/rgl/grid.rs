//! The RGL grid of an isotropic material (Dupuy & Jakob 2018, §5; the layout Mitsuba 3's
//! `measured` and RGL's `powitacq_rgb` read): θi slices, the NDF and σ on the unit square
//! (u = √(2θ/π), v = (φ + π)/2π), the VNDF D(m)·max(0, ωi·m)/σ(ωi) in unit-square measure
//! (mixed with a uniform density, [`UNIFORM_MIX`]),
//! and where each node of the N × N value grid lands once the VNDF warp is applied. Owns the
//! geometry of nodes; the values stored there and the file layout are `gonio::export::rgl`'s.

use std::f64::consts::{FRAC_PI_2, PI};

use glam::DVec3;

use super::ndf::{at_theta, projected_area};
use super::warp::{Marginal2D, WarpError};

/// Resolution of an RGL file: θi slices, the N × N value grid per slice, the NDF/σ grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RglResolution {
    pub theta_i: usize,
    pub warp: usize,
    pub ndf: usize,
}

impl Default for RglResolution {
    /// 32 θi slices, 96 × 96 values per slice, a 64 × 64 NDF (a 5.9 MB file).
    fn default() -> Self {
        Self { theta_i: 32, warp: 96, ndf: 64 }
    }
}

/// The last θi slice (degrees): at 90° every BRDF value is 0 (horizon), so the slices stop
/// short of it; readers clamp beyond.
pub const THETA_I_MAX_DEG: f64 = 87.5;

/// The stored warp density is the VNDF (unit-square measure) plus this many times its mean
/// over the slice, i.e. a mixture of ⅓ VNDF and ⅔ uniform. Readers evaluate exactly whatever
/// warp the file holds (Mitsuba's `eval` inverts it, its `sample` and `pdf` use it
/// consistently), so the mixture only moves the value nodes: the pure VNDF crowds them into
/// the lobe and leaves the region near the normal at grazing incidence (where F and the 1/cos
/// factors change fastest) and the lobe's tails with too few. Measured on classic plastics
/// m = 0.1…0.4 and a conductor at 2,000 random pairs: relative RMS error 1.5–8 % with the pure
/// VNDF, ≤ 1.6 % with this mixture (32 θi × 96² nodes).
pub const UNIFORM_MIX: f64 = 2.0;

/// `u2theta`: θ = u² π/2.
pub fn u2theta(u: f64) -> f64 {
    u * u * FRAC_PI_2
}

/// `theta2u`: u = √(2θ/π).
pub fn theta2u(theta: f64) -> f64 {
    (theta * 2.0 / PI).sqrt()
}

/// `u2phi`: φ = (2v − 1)π.
pub fn u2phi(v: f64) -> f64 {
    (2.0 * v - 1.0) * PI
}

/// The θi of slice `k` of `n` (radians): θ = THETA_I_MAX_DEG · (1 − (1 − t)²), t = k/(n − 1),
/// denser towards grazing, where f changes fastest with θi (f·cosθo ∝ 1/cosθi for the
/// lecture's classic normalization).
pub fn theta_i_node(k: usize, n: usize) -> f64 {
    if n <= 1 {
        return 0.0;
    }
    let t = 1.0 - k as f64 / (n - 1) as f64;
    (THETA_I_MAX_DEG * (1.0 - t * t)).to_radians()
}

/// The parameterization of one material: its grids and the warps built on them.
#[derive(Clone, Debug)]
pub struct Grid {
    pub res: RglResolution,
    /// θi of each slice, radians (f32 as stored).
    pub theta_i: Vec<f32>,
    /// `ndf[y][x]` = D at θ = u2theta(x/(n−1)) (constant in y: isotropic), 1/sr.
    pub ndf_data: Vec<f32>,
    /// `sigma[y][x]` = σ at θ = u2theta(x/(n−1)).
    pub sigma_data: Vec<f32>,
    /// `vndf[k][y][x]`: the warp density of slice k: the VNDF in unit-square measure mixed with
    /// a uniform density ([`UNIFORM_MIX`]), before normalization.
    pub vndf_data: Vec<f32>,
    pub ndf: Marginal2D,
    pub sigma: Marginal2D,
    pub vndf: Marginal2D,
}

/// One node of the value grid: slice k, column i, row j, the directions it stands for and
/// its warped microfacet coordinates.
#[derive(Clone, Copy, Debug)]
pub struct Node {
    pub k: usize,
    pub i: usize,
    pub j: usize,
    pub wi: DVec3,
    /// ωi reflected about m; may lie below the horizon (then the node stores 0).
    pub wo: DVec3,
    /// (u, v) of m.
    pub u_m: [f32; 2],
}

impl Grid {
    /// The grids of an isotropic NDF given on the fine θ grid (`ndf::retro_ndf`).
    pub fn new(d_fine: &[f64], res: RglResolution) -> Result<Self, WarpError> {
        let theta_i: Vec<f32> =
            (0..res.theta_i).map(|k| theta_i_node(k, res.theta_i) as f32).collect();
        Self::with_theta_i(d_fine, res, theta_i)
    }

    /// [`Grid::new`] with the θi slices given (radians, increasing; `res.theta_i` is set to
    /// their number).
    pub fn with_theta_i(
        d_fine: &[f64],
        mut res: RglResolution,
        theta_i: Vec<f32>,
    ) -> Result<Self, WarpError> {
        res.theta_i = theta_i.len();
        let n = res.ndf;
        let node_theta = |x: usize| u2theta(x as f64 / (n - 1) as f64);
        let d_row: Vec<f32> = (0..n).map(|x| at_theta(d_fine, node_theta(x)) as f32).collect();
        let s_row: Vec<f32> =
            (0..n).map(|x| projected_area(d_fine, node_theta(x)) as f32).collect();
        let ndf_data: Vec<f32> = (0..n).flat_map(|_| d_row.iter().copied()).collect();
        let sigma_data: Vec<f32> = (0..n).flat_map(|_| s_row.iter().copied()).collect();
        let size = [n as u32, n as u32];
        let ndf = Marginal2D::new(&ndf_data, size, vec![], false, false)?;
        let sigma = Marginal2D::new(&sigma_data, size, vec![], false, false)?;
        let w = res.warp;
        let mut vndf_data = Vec::with_capacity(res.theta_i * w * w);
        for &ti in &theta_i {
            let wi = DVec3::new(f64::from(ti).sin(), 0.0, f64::from(ti).cos());
            let sigma_i = sigma.eval([theta2u(f64::from(ti)) as f32, 0.5], &[]) as f64;
            for y in 0..w {
                let phi = u2phi(y as f64 / (w - 1) as f64);
                for x in 0..w {
                    let u = x as f64 / (w - 1) as f64;
                    let theta = u2theta(u);
                    let m = crate::coords::spherical_to_vec(theta, phi);
                    let d =
                        f64::from(ndf.eval([u as f32, (y as f64 / (w - 1) as f64) as f32], &[]));
                    // D_vis(m) = D(m) max(0, ωi·m)/σ(ωi); × 2π² u sin θ (dω = 2π² u sinθ du dv)
                    let jac = 2.0 * PI * PI * u * theta.sin();
                    vndf_data.push((d * wi.dot(m).max(0.0) / sigma_i * jac) as f32);
                }
            }
        }
        for slice in vndf_data.chunks_mut(w * w) {
            let mean = slice.iter().map(|&v| f64::from(v)).sum::<f64>() / (w * w) as f64;
            slice.iter_mut().for_each(|v| *v = (f64::from(*v) + UNIFORM_MIX * mean) as f32);
        }
        let vndf = Marginal2D::new(
            &vndf_data,
            [w as u32, w as u32],
            vec![vec![0.0], theta_i.clone()],
            true,
            true,
        )?;
        Ok(Self { res, theta_i, ndf_data, sigma_data, vndf_data, ndf, sigma, vndf })
    }

    /// Node (k, i, j): sample-space point (i, j)/(N − 1) of slice k through the VNDF warp.
    pub fn node(&self, k: usize, i: usize, j: usize) -> Node {
        let w = (self.res.warp - 1) as f32;
        let ti = self.theta_i[k];
        let (u_m, _) = self.vndf.sample([i as f32 / w, j as f32 / w], &[0.0, ti]);
        let theta_m = u2theta(f64::from(u_m[0]));
        let phi_m = u2phi(f64::from(u_m[1]));
        let m = crate::coords::spherical_to_vec(theta_m, phi_m);
        let wi = DVec3::new(f64::from(ti).sin(), 0.0, f64::from(ti).cos());
        let wo = 2.0 * wi.dot(m) * m - wi;
        Node { k, i, j, wi, wo, u_m }
    }

    /// cos θo · 4σ(ωi) / D(m) at a node, with D and σ as the readers interpolate them: the
    /// factor that turns f into the stored value. 0 for a node below the horizon.
    pub fn value_scale(&self, node: &Node) -> f64 {
        if node.wo.z <= 0.0 {
            return 0.0;
        }
        let ti = f64::from(self.theta_i[node.k]);
        let d = f64::from(self.ndf.eval(node.u_m, &[]));
        let s = f64::from(self.sigma.eval([theta2u(ti) as f32, 0.5], &[]));
        if d > 0.0 {
            node.wo.z * 4.0 * s / d
        } else {
            0.0
        }
    }
}
