//! The RGL grid (Dupuy & Jakob 2018, §5; the layout Mitsuba 3's `measured`, pbrt-v4's
//! `MeasuredBxDF` and RGL's `powitacq` read): φi and θi slices ([`PhiRange`]: one φi with m's
//! azimuth relative to it, or the full φi range with m's absolute), the NDF and σ on the unit
//! square (u = √(2θ/π), v = (φ + π)/2π), the VNDF D(m)·max(0, ωi·m)/σ(ωi) in unit-square
//! measure (mixed with a uniform density, [`UNIFORM_MIX`]), and where each node of the N × N
//! value grid lands once the VNDF warp is applied. Owns the geometry of nodes; the values stored
//! there and the file layout are `gonio::export::rgl`'s.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use glam::DVec3;

use super::ndf::{at_theta, clamped_cosine_azimuth, projected_area};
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

/// The φi slices of a file. Readers take a file with at most two φi values as isotropic
/// (m's azimuth relative to ωi's: Mitsuba's and pbrt-v4's `isotropic = phi_i.shape[0] <= 2`)
/// and any other as anisotropic over φi[0]…φi[last], whose span must be the whole circle for
/// pbrt-v4 (it rejects a symmetry reduction rint(2π / span) ≠ 1; Mitsuba mirrors for 2 and 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "range")]
pub enum PhiRange {
    /// One φi slice at 0; m's azimuth is relative to ωi's. Only for isotropic materials.
    Isotropic,
    /// `azimuths` incidence azimuths φi = −π + 2πl/azimuths, l = 0…azimuths, over the whole
    /// circle (the last slice, at +π, repeats the first), m's azimuth absolute: any material.
    Full { azimuths: usize },
}

impl PhiRange {
    /// The φi of each slice (radians, f32 as stored).
    pub fn phi_i(self) -> Vec<f32> {
        match self {
            PhiRange::Isotropic => vec![0.0],
            PhiRange::Full { azimuths } => {
                (0..=azimuths).map(|l| (-PI + TAU * l as f64 / azimuths as f64) as f32).collect()
            }
        }
    }

    /// Slices whose content is computed; the full range's last slice is a copy of the first.
    pub fn distinct(self) -> usize {
        match self {
            PhiRange::Isotropic => 1,
            PhiRange::Full { azimuths } => azimuths,
        }
    }

    /// Why this range cannot make a file: a full range needs at least 3 azimuths (readers take
    /// ≤ 2 φi values as isotropic).
    pub fn check(self) -> Result<(), String> {
        match self {
            PhiRange::Full { azimuths } if !(3..=360).contains(&azimuths) => Err(format!(
                "a full φi range needs 3 to 360 azimuths, got {azimuths} (readers take ≤ 2 φi \
                 values as an isotropic file)"
            )),
            _ => Ok(()),
        }
    }
}

/// `u2theta`: θ = u² π/2.
pub fn u2theta(u: f64) -> f64 {
    u * u * FRAC_PI_2
}

/// `theta2u`: u = √(2θ/π).
pub fn theta2u(theta: f64) -> f64 {
    (theta * 2.0 / PI).sqrt()
}

/// `phi2u`: v = (φ + π)/2π.
pub fn phi2u(phi: f64) -> f64 {
    (phi + PI) / TAU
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
    pub phi_range: PhiRange,
    /// φi of each slice, radians (f32 as stored).
    pub phi_i: Vec<f32>,
    /// θi of each slice, radians (f32 as stored).
    pub theta_i: Vec<f32>,
    /// `ndf[y][x]` = D at θ = u2theta(x/(n−1)) (constant in y: isotropic), 1/sr.
    pub ndf_data: Vec<f32>,
    /// `sigma[y][x]` = σ at θ = u2theta(x/(n−1)).
    pub sigma_data: Vec<f32>,
    /// `vndf[l][k][y][x]`: the warp density of slice (φi_l, θi_k): the VNDF in unit-square
    /// measure mixed with a uniform density ([`UNIFORM_MIX`]), before normalization.
    pub vndf_data: Vec<f32>,
    pub ndf: Marginal2D,
    pub sigma: Marginal2D,
    pub vndf: Marginal2D,
}

/// One node of the value grid: slice (l, k) = (φi, θi), column i, row j, the directions it
/// stands for and its warped microfacet coordinates.
#[derive(Clone, Copy, Debug)]
pub struct Node {
    pub l: usize,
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
        res: RglResolution,
        theta_i: Vec<f32>,
    ) -> Result<Self, WarpError> {
        Self::with_layout(d_fine, res, theta_i, PhiRange::Isotropic)
    }

    /// The grids with the θi slices of `res` and the φi slices of `phi_range`.
    pub fn with_phi_range(
        d_fine: &[f64],
        res: RglResolution,
        phi_range: PhiRange,
    ) -> Result<Self, WarpError> {
        let theta_i: Vec<f32> =
            (0..res.theta_i).map(|k| theta_i_node(k, res.theta_i) as f32).collect();
        Self::with_layout(d_fine, res, theta_i, phi_range)
    }

    /// The grids with θi slices given (radians, increasing; `res.theta_i` is set to their
    /// number) and the φi slices of `phi_range`. For the full range ωi of slice l lies at
    /// azimuth φi_l, m's azimuth is absolute, and the warp density is the VNDF averaged over
    /// φi ([`azimuthal_mean_cosine`] for max(0, ωi·m)): the same in every φi slice, so a node
    /// stands for the same m in all of them, the readers' interpolation in φi blends values at
    /// one m, and the warp is sampled once per node, not once per node and φi slice. (The VNDF
    /// itself, which turns with ωi, is no more accurate: relative RMS error 4.6, 2.5, 1.7 %
    /// against 6.5, 2.2, 1.3 % for plastics m = 0.25, 0.1 and gold, 24 × 64² nodes, 16
    /// azimuths, our reader at 2,000 random pairs.)
    pub fn with_layout(
        d_fine: &[f64],
        mut res: RglResolution,
        theta_i: Vec<f32>,
        phi_range: PhiRange,
    ) -> Result<Self, WarpError> {
        res.theta_i = theta_i.len();
        let phi_i = phi_range.phi_i();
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
        let mut vndf_data = Vec::with_capacity(phi_i.len() * res.theta_i * w * w);
        for &ti in &theta_i {
            let ti = f64::from(ti);
            let wi = crate::coords::spherical_to_vec(ti, 0.0);
            let sigma_i = f64::from(sigma.eval([theta2u(ti) as f32, 0.5], &[]));
            let visible = |m: DVec3| match phi_range {
                PhiRange::Isotropic => wi.dot(m).max(0.0),
                PhiRange::Full { .. } => azimuthal_mean_cosine(wi, m),
            };
            vndf_slice(&ndf, visible, sigma_i, w, &mut vndf_data);
        }
        let slice_set = vndf_data.len();
        for _ in 1..phi_i.len() {
            vndf_data.extend_from_within(..slice_set);
        }
        for slice in vndf_data.chunks_mut(w * w) {
            let mean = slice.iter().map(|&v| f64::from(v)).sum::<f64>() / (w * w) as f64;
            slice.iter_mut().for_each(|v| *v = (f64::from(*v) + UNIFORM_MIX * mean) as f32);
        }
        let vndf = Marginal2D::new(
            &vndf_data,
            [w as u32, w as u32],
            vec![phi_i.clone(), theta_i.clone()],
            true,
            true,
        )?;
        Ok(Self {
            res,
            phi_range,
            phi_i,
            theta_i,
            ndf_data,
            sigma_data,
            vndf_data,
            ndf,
            sigma,
            vndf,
        })
    }

    /// The number of nodes: φi slices × θi slices × N × N.
    pub fn node_count(&self) -> usize {
        self.phi_i.len() * self.res.theta_i * self.res.warp * self.res.warp
    }

    /// Node (k, i, j) of the first φi slice.
    pub fn node(&self, k: usize, i: usize, j: usize) -> Node {
        self.node_in(0, k, i, j)
    }

    /// Node (l, k, i, j): sample-space point (i, j)/(N − 1) of slice (φi_l, θi_k) through the
    /// VNDF warp; m's azimuth is relative to φi_l (isotropic, where φi_l = 0) or absolute.
    pub fn node_in(&self, l: usize, k: usize, i: usize, j: usize) -> Node {
        let w = (self.res.warp - 1) as f32;
        let (pi, ti) = (self.phi_i[l], self.theta_i[k]);
        let (u_m, _) = self.vndf.sample([i as f32 / w, j as f32 / w], &[pi, ti]);
        self.node_at_m(l, k, i, j, u_m)
    }

    /// Node (k, i, j) in each distinct φi slice, l = 0, 1, …: [`Self::node_in`], the warp
    /// sampled once (over the full range it is the same in every φi slice).
    pub fn nodes_across_phi(&self, k: usize, i: usize, j: usize) -> Vec<Node> {
        let first = self.node_in(0, k, i, j);
        let mut out = vec![first];
        out.extend((1..self.phi_range.distinct()).map(|l| self.node_at_m(l, k, i, j, first.u_m)));
        out
    }

    fn node_at_m(&self, l: usize, k: usize, i: usize, j: usize, u_m: [f32; 2]) -> Node {
        let (pi, ti) = (self.phi_i[l], self.theta_i[k]);
        let theta_m = u2theta(f64::from(u_m[0]));
        let phi_m = u2phi(f64::from(u_m[1]));
        let m = crate::coords::spherical_to_vec(theta_m, phi_m);
        let wi = crate::coords::spherical_to_vec(f64::from(ti), f64::from(pi));
        let wo = 2.0 * wi.dot(m) * m - wi;
        Node { l, k, i, j, wi, wo, u_m }
    }

    /// cos θo · 4σ(ωi) / D(m) at a node, with D and σ as the readers interpolate them: the
    /// factor that turns f into the stored value. 0 for a node below the horizon.
    pub fn value_scale(&self, node: &Node) -> f64 {
        if node.wo.z <= 0.0 {
            return 0.0;
        }
        let (ti, pi) = (f64::from(self.theta_i[node.k]), f64::from(self.phi_i[node.l]));
        let d = f64::from(self.ndf.eval(node.u_m, &[]));
        let s = f64::from(self.sigma.eval([theta2u(ti) as f32, phi2u(pi) as f32], &[]));
        if d > 0.0 {
            node.wo.z * 4.0 * s / d
        } else {
            0.0
        }
    }
}

/// The mean over the azimuth of ωi of max(0, ωi·m) (dimensionless):
/// clamped_cosine_azimuth(cosθi cosθm, sinθi sinθm) / 2π — a function of θi and θm only.
pub fn azimuthal_mean_cosine(wi: DVec3, m: DVec3) -> f64 {
    let (si, sm) = (wi.truncate().length(), m.truncate().length());
    clamped_cosine_azimuth(wi.z * m.z, si * sm) / TAU
}

/// Appends one slice of the warp density: D(m)·visible(m)/σ(ωi) × 2π² u sin θ at the N × N
/// nodes of (u, v) — the VNDF D(m)·max(0, ωi·m)/σ(ωi) in unit-square measure (dω = 2π² u sinθ
/// du dv) when `visible` is max(0, ωi·m).
fn vndf_slice(
    ndf: &Marginal2D,
    visible: impl Fn(DVec3) -> f64,
    sigma_i: f64,
    w: usize,
    out: &mut Vec<f32>,
) {
    for y in 0..w {
        let phi = u2phi(y as f64 / (w - 1) as f64);
        for x in 0..w {
            let u = x as f64 / (w - 1) as f64;
            let theta = u2theta(u);
            let m = crate::coords::spherical_to_vec(theta, phi);
            let d = f64::from(ndf.eval([u as f32, (y as f64 / (w - 1) as f64) as f32], &[]));
            let jac = 2.0 * PI * PI * u * theta.sin();
            out.push((d * visible(m) / sigma_i * jac) as f32);
        }
    }
}
