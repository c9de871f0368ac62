//! The forward model of a measured patch value. A rig does not measure f at one direction
//! pair: each region-of-interest pixel sees its own point p of the patch, with its own ωi(p),
//! ωo(p) and irradiance, and the pose's value is a weighted sum of the pixels' rates,
//! calibrated by a white reference measured the same way. Owns that functional — the patch
//! geometry, the estimator's weight, the evaluation orders (point, curvature, Gauss) and the
//! choice of order per pose. Does not own the rig's config (the caller gives lengths).
//!
//! The measured value of a BRDF f at a pose whose patch centre sees (ωi, ωo) is
//!
//!   M[f] = P[f·g/g_c] / P_w[g/g_c],   P[h] = ∫∫ c(u, v) h(u, v) du dv / 4 over u, v ∈ [−1, 1],
//!
//! p = (u·a/2, v·a/2, 0) on the patch of edge a; g(p) = cos θi(p)·d_l²/|L − p|² the light's
//! irradiance at p relative to the centre's distance (E = I·cos θi/r², DESIGN.md §5),
//! g_c = cos θi at the centre; c the estimator's weight (∫∫ c du dv/4 = 1); P_w the same for the
//! white reference's pose (the calibration divides by it: f = r/(K cos θi) with K from the
//! white's rate). A Lambertian f = ρ/π gives M = (ρ/π)·P[g/g_c]/P_w[g/g_c] — ρ/π exactly at the
//! white's own pose.
//!
//! The integral is the continuum limit of the camera's sum over an n × n region of interest;
//! the sum differs from it by O(1/n²) of the patch effect M − f (the midpoint rule).

use glam::DVec3;

use crate::models::Brdf;

/// The estimator's continuous weight c(u, v) (density over the square u, v ∈ [−1, 1], mean 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PatchWeight {
    /// The centre value of a least-squares quadratic surface fitted over the patch:
    /// c = 7/2 − 15/4·(u² + v²) (e₀ᵀ G⁻¹ φ for φ = 1, u, v, u², uv, v²). It reproduces every
    /// quadratic at the centre, so its second moment is 0: only quartic and higher terms of
    /// f·g across the patch separate the value from the centre's.
    #[default]
    Centre,
    /// The plain mean: c = 1 (second moment ∫u² = 1/3).
    Mean,
}

impl PatchWeight {
    /// c(u, v).
    #[inline]
    pub fn weight(self, u: f64, v: f64) -> f64 {
        match self {
            PatchWeight::Centre => 3.5 - 3.75 * (u * u + v * v),
            PatchWeight::Mean => 1.0,
        }
    }

    /// κ in the cheap bound |M − point| ≲ κ·|Λ| of [`PatchGeometry::choose`] (Λ the
    /// five-point Laplacian at the patch edges): the mean's value differs from the point value
    /// by Λ/6 for a quadratic f; the centre value not at all, and for a quartic by 0.043·Λ
    /// (P[u⁴] = −3/35, Λ[u⁴] = 2), so 0.05.
    pub fn point_bound_factor(self) -> f64 {
        match self {
            PatchWeight::Centre => 0.05,
            PatchWeight::Mean => 1.0 / 6.0,
        }
    }

    /// μ₂ = ∫∫ c u² du dv / 4 (the same in v): 0 for the centre value, 1/3 for the mean.
    pub fn second_moment(self) -> f64 {
        match self {
            PatchWeight::Centre => 0.0,
            PatchWeight::Mean => 1.0 / 3.0,
        }
    }
}

/// How a measured value is evaluated at one pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Order {
    /// f at the centre directions times the geometric factor P[g/g_c]/P_w: exact where f is
    /// flat over the patch. 1 BRDF evaluation.
    Point,
    /// Second-order Taylor correction with the second derivatives by central differences at
    /// the patch edges: P ≈ h₀ + ½ μ₂ (h_uu + h_vv), h = f·g/g_c. 5 evaluations. The same as
    /// `Point` for the centre estimator (μ₂ = 0).
    Curvature,
    /// k × k Gauss–Legendre product rule on the square (exact for c·h polynomial of degree
    /// 2k − 1 in each of u, v). k² evaluations.
    Gauss(u8),
}

impl Order {
    /// BRDF evaluations per pose.
    pub fn evaluations(self) -> usize {
        match self {
            Order::Point => 1,
            Order::Curvature => 5,
            Order::Gauss(k) => usize::from(k) * usize::from(k),
        }
    }

    /// Name as in reports: `point`, `curvature`, `gauss-5`.
    pub fn name(self) -> String {
        match self {
            Order::Point => "point".into(),
            Order::Curvature => "curvature".into(),
            Order::Gauss(k) => format!("gauss-{k}"),
        }
    }
}

/// The Gauss orders [`PatchGeometry::choose`] tries, cheapest first.
pub const GAUSS_ORDERS: [u8; 4] = [3, 5, 8, 12];

/// One evaluation point of an order: f at (ωi, ωo) times `weight` adds to the measured value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    pub wi: DVec3,
    pub wo: DVec3,
    pub weight: f64,
}

/// What [`PatchGeometry::choose`] decided for one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    pub order: Order,
    /// The measured value M[f] at that order, 1/sr.
    pub value: [f64; 3],
    /// f at the centre directions (the point value, no geometric factor), 1/sr.
    pub point: [f64; 3],
    /// Estimated error of `value`, 1/sr per channel: the cheap curvature bound for `Point`,
    /// else the difference to the next order tried.
    pub error: [f64; 3],
    /// No order met the tolerance (the highest was taken).
    pub unresolved: bool,
}

/// Why a patch geometry is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PatchError {
    #[error("patch geometry: {field} = {value} must be a finite length > 0 mm")]
    NotPositive { field: &'static str, value: f64 },
    #[error(
        "patch geometry: the patch's half diagonal ({half_diagonal_mm:.1} mm) reaches the \
         {device} at {distance_mm} mm"
    )]
    TooLarge { half_diagonal_mm: f64, device: &'static str, distance_mm: f64 },
}

/// The patch and the two devices as the config describes them (lengths in metres inside).
#[derive(Clone, Debug, PartialEq)]
pub struct PatchGeometry {
    half_edge_m: f64,
    light_m: f64,
    camera_m: f64,
    weight: PatchWeight,
    /// P_w[g/g_c] of the white reference's pose (1 until [`PatchGeometry::with_white`]).
    white: f64,
    /// Gauss–Legendre rules of [`GAUSS_ORDERS`] on [−1, 1]: (node, weight).
    rules: Vec<(u8, Vec<(f64, f64)>)>,
}

impl PatchGeometry {
    /// A square patch of edge `edge_mm` at the sample centre, the light (a point source) at
    /// `light_mm` and the camera's pinhole at `camera_mm` from it, values formed with `weight`.
    pub fn new(
        edge_mm: f64,
        light_mm: f64,
        camera_mm: f64,
        weight: PatchWeight,
    ) -> Result<Self, PatchError> {
        for (field, value) in
            [("patch edge", edge_mm), ("light distance", light_mm), ("camera distance", camera_mm)]
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(PatchError::NotPositive { field, value });
            }
        }
        let half_diagonal_mm = edge_mm * std::f64::consts::FRAC_1_SQRT_2;
        for (device, distance_mm) in [("light", light_mm), ("camera", camera_mm)] {
            if half_diagonal_mm >= distance_mm {
                return Err(PatchError::TooLarge { half_diagonal_mm, device, distance_mm });
            }
        }
        Ok(Self {
            half_edge_m: 0.5e-3 * edge_mm,
            light_m: 1e-3 * light_mm,
            camera_m: 1e-3 * camera_mm,
            weight,
            white: 1.0,
            rules: GAUSS_ORDERS.iter().map(|&k| (k, gauss_legendre(usize::from(k)))).collect(),
        })
    }

    /// Normalizes by the white reference measured with the light at `wi_white` (its camera
    /// direction does not matter: a Lambertian f is flat).
    pub fn with_white(mut self, wi_white: DVec3) -> Self {
        self.white = 1.0;
        self.white = self.geometric_factor(wi_white);
        self
    }

    pub fn weight(&self) -> PatchWeight {
        self.weight
    }

    /// Patch edge, light and camera distances, mm.
    pub fn lengths_mm(&self) -> [f64; 3] {
        [2e3 * self.half_edge_m, 1e3 * self.light_m, 1e3 * self.camera_m]
    }

    /// The directions at patch point (u, v) ∈ [−1, 1]² and g/g_c there (0 when the light is
    /// at or below that point's horizon).
    #[inline]
    pub fn at(&self, wi: DVec3, wo: DVec3, u: f64, v: f64) -> (DVec3, DVec3, f64) {
        let p = DVec3::new(u * self.half_edge_m, v * self.half_edge_m, 0.0);
        let l = wi * self.light_m - p;
        let r2 = l.length_squared();
        let wi_p = l / r2.sqrt();
        let wo_p = (wo * self.camera_m - p).normalize();
        let g = if wi.z > 0.0 {
            wi_p.z.max(0.0) * self.light_m * self.light_m / (r2 * wi.z)
        } else {
            0.0
        };
        (wi_p, wo_p, g)
    }

    /// P[g/g_c]/P_w: the measured value of f ≡ 1 (geometry only, by the 5-point rule, exact
    /// to degree 9: g is smooth on the scale of the patch, its terms fall like (a/2d)ᵏ).
    pub fn geometric_factor(&self, wi: DVec3) -> f64 {
        let rule = self.rule(5);
        let mut s = 0.0;
        for &(u, wu) in rule.iter() {
            for &(v, wv) in rule.iter() {
                s += 0.25 * wu * wv * self.weight.weight(u, v) * self.at(wi, wi, u, v).2;
            }
        }
        s / self.white
    }

    fn rule(&self, k: u8) -> std::borrow::Cow<'_, [(f64, f64)]> {
        match self.rules.iter().find(|(n, _)| *n == k) {
            Some((_, r)) => std::borrow::Cow::Borrowed(r.as_slice()),
            None => std::borrow::Cow::Owned(gauss_legendre(usize::from(k))),
        }
    }

    /// The nodes of `order` at the pose (ωi, ωo), appended to `out`: M[f] ≈ Σ weight·f(node).
    pub fn nodes(&self, wi: DVec3, wo: DVec3, order: Order, out: &mut Vec<Node>) {
        let scale = 1.0 / self.white;
        match order {
            Order::Point => {
                out.push(Node { wi, wo, weight: self.geometric_factor(wi) });
            }
            Order::Curvature => {
                let mu = self.weight.second_moment();
                out.push(Node { wi, wo, weight: (1.0 - 2.0 * mu) * scale });
                for (u, v) in EDGES {
                    let (a, b, g) = self.at(wi, wo, u, v);
                    out.push(Node { wi: a, wo: b, weight: 0.5 * mu * g * scale });
                }
            }
            Order::Gauss(k) => {
                let rule = self.rule(k);
                for &(u, wu) in rule.iter() {
                    for &(v, wv) in rule.iter() {
                        let (a, b, g) = self.at(wi, wo, u, v);
                        let weight = 0.25 * wu * wv * self.weight.weight(u, v) * g * scale;
                        out.push(Node { wi: a, wo: b, weight });
                    }
                }
            }
        }
    }

    /// M[f] at the pose by `order`, RGB, 1/sr.
    pub fn measured(&self, brdf: &dyn Brdf, wi: DVec3, wo: DVec3, order: Order) -> [f64; 3] {
        let mut nodes = Vec::with_capacity(order.evaluations());
        self.nodes(wi, wo, order, &mut nodes);
        sum_nodes(brdf, &nodes)
    }

    /// The cheapest order whose error is within `tol` (1/sr per channel) at this pose.
    ///
    /// The cheap curvature estimate first: the BRDF's five-point Laplacian at the patch edges,
    /// Λ = Σ_edges f − 4 f(centre) (5 evaluations, the centre's being the point value). For a
    /// quadratic f the mean estimator's value differs from the point value by Λ/6, the centre
    /// estimator's by 0 (and by ≤ 0.05·Λ for a quartic); so where κ·|Λ| ≤ tol
    /// ([`PatchWeight::point_bound_factor`]) the point value is kept at once. Elsewhere the
    /// orders are compared cheapest first — curvature (mean estimator only), Gauss 3, 5, 8,
    /// 12 — until one agrees with the next to within tol; that one is trusted, and the cheapest
    /// value tried that agrees with it (the point value included: the bound is conservative)
    /// is taken. The point value is never taken on its own agreement with Gauss 3 (a lobe
    /// narrower than the patch can fall between the nodes). If no order agrees with the next,
    /// Gauss 12, marked unresolved.
    pub fn choose(&self, brdf: &dyn Brdf, wi: DVec3, wo: DVec3, tol: [f64; 3]) -> Choice {
        let point = brdf.eval(wi, wo);
        let mut lap = point.map(|f| -4.0 * f);
        for (u, v) in EDGES {
            let (a, b, _) = self.at(wi, wo, u, v);
            let f = brdf.eval(a, b);
            for c in 0..3 {
                lap[c] += f[c];
            }
        }
        let kappa = self.weight.point_bound_factor();
        let bound = lap.map(|l| kappa * l.abs());
        let gamma = self.geometric_factor(wi);
        let point_value = point.map(|f| f * gamma);
        if (0..3).all(|c| bound[c] <= tol[c]) {
            return Choice {
                order: Order::Point,
                value: point_value,
                point,
                error: bound,
                unresolved: false,
            };
        }
        let mut candidates = Vec::with_capacity(5);
        if self.weight.second_moment() > 0.0 {
            candidates.push(Order::Curvature);
        }
        candidates.extend(GAUSS_ORDERS.iter().map(|&k| Order::Gauss(k)));
        // Computed so far, cheapest first: the point value, then each order tried.
        let mut tried = vec![(Order::Point, point_value)];
        let mut error = bound;
        for next in candidates {
            let v = self.measured(brdf, wi, wo, next);
            let prev = tried[tried.len() - 1];
            if tried.len() > 1 {
                error = std::array::from_fn(|c| (prev.1[c] - v[c]).abs());
                if (0..3).all(|c| error[c] <= tol[c]) {
                    // `prev` is trusted (it agrees with a finer order): take the cheapest order
                    // tried that agrees with it, the point value included.
                    let within = |o: &(Order, [f64; 3])| {
                        (0..3).all(|c| (o.1[c] - prev.1[c]).abs() + error[c] <= tol[c])
                    };
                    let (order, value) = *tried.iter().find(|o| within(o)).unwrap_or(&prev);
                    return Choice { order, value, point, error, unresolved: false };
                }
            }
            tried.push((next, v));
        }
        let (order, value) = tried[tried.len() - 1];
        Choice { order, value, point, error, unresolved: true }
    }
}

/// The patch edges' midpoints (u, v), the curvature stencil.
const EDGES: [(f64, f64); 4] = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)];

/// Σ weight·f(node), RGB.
pub fn sum_nodes(brdf: &dyn Brdf, nodes: &[Node]) -> [f64; 3] {
    let mut s = [0.0; 3];
    for n in nodes {
        let f = brdf.eval(n.wi, n.wo);
        for c in 0..3 {
            s[c] += n.weight * f[c];
        }
    }
    s
}

/// The k-point Gauss–Legendre rule on [−1, 1] (nodes ascending, weights summing to 2):
/// Newton's method on P_k from the Chebyshev-like initial guesses cos(π(i − ¼)/(k + ½)).
pub fn gauss_legendre(k: usize) -> Vec<(f64, f64)> {
    let mut rule = Vec::with_capacity(k);
    for i in 1..=k {
        let mut x = (std::f64::consts::PI * (i as f64 - 0.25) / (k as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // P_k(x) and P_k'(x) by the three-term recurrence.
            let (mut p0, mut p1) = (1.0, x);
            for n in 2..=k {
                let p2 = ((2 * n - 1) as f64 * x * p1 - (n - 1) as f64 * p0) / n as f64;
                p0 = p1;
                p1 = p2;
            }
            let (pk, pkm1) = (p1, p0);
            dp = k as f64 * (x * pk - pkm1) / (x * x - 1.0);
            let dx = pk / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        rule.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    rule.reverse();
    rule
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_of_degree_2k_minus_1() {
        for k in [1usize, 3, 5, 8, 12] {
            let rule = gauss_legendre(k);
            assert!((rule.iter().map(|r| r.1).sum::<f64>() - 2.0).abs() < 1e-14);
            for d in 0..(2 * k) {
                let got: f64 = rule.iter().map(|&(x, w)| w * x.powi(d as i32)).sum();
                let want = if d % 2 == 1 { 0.0 } else { 2.0 / (d as f64 + 1.0) };
                assert!((got - want).abs() < 1e-13, "k {k}, degree {d}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn weights_have_mean_one_and_the_documented_second_moment() {
        let rule = gauss_legendre(5);
        for w in [PatchWeight::Centre, PatchWeight::Mean] {
            let (mut m0, mut m2) = (0.0, 0.0);
            for &(u, a) in &rule {
                for &(v, b) in &rule {
                    m0 += 0.25 * a * b * w.weight(u, v);
                    m2 += 0.25 * a * b * w.weight(u, v) * u * u;
                }
            }
            assert!((m0 - 1.0).abs() < 1e-14 && (m2 - w.second_moment()).abs() < 1e-14, "{w:?}");
        }
    }
}
