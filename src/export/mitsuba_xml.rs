//! Mitsuba 3 XML of a fitted material: `roughplastic` or `roughconductor` with
//! `distribution="beckmann"` (Mitsuba 3 `src/bsdfs/roughplastic.cpp`, `roughconductor.cpp`,
//! `include/mitsuba/render/microfacet.h`). Mitsuba's models are not the lecture's: Smith's G
//! instead of the V-cavity, the Walter normalization, and (plastic) a diffuse term coupled to
//! the interface through its rough transmittance and internal reflectance. So the export
//! refits Mitsuba's model to the material first; this module owns that model (written as
//! Mitsuba evaluates it), the refit and the XML text.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use glam::DVec3;
use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::{beckmann_normalized, fresnel, fresnel_conductor, Brdf, Material};

/// Points of Mitsuba's rough transmittance table (`MI_ROUGH_TRANSMITTANCE_RES`): t(μ) at
/// μ = max(1e-6, linspace(0, 1, 64)), linearly interpolated.
const TRANSMITTANCE_RES: usize = 64;

/// Smith's masking for Beckmann (Mitsuba's `smith_g1`, Walter et al. 2007's rational
/// approximation): a = 1/(α tan θv); G1 = 1 for a ≥ 1.6, else (3.535a + 2.181a²)/(1 + 2.276a +
/// 2.577a²); 1 at normal incidence; 0 when v sees the back of m (v·m · cos θv ≤ 0).
pub fn smith_g1(v: DVec3, m: DVec3, alpha: f64) -> f64 {
    if v.dot(m) * v.z <= 0.0 {
        return 0.0;
    }
    let xy = alpha * alpha * (v.x * v.x + v.y * v.y);
    if xy == 0.0 {
        return 1.0;
    }
    let a = 1.0 / (xy / (v.z * v.z)).sqrt();
    if a >= 1.6 {
        1.0
    } else {
        (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a)
    }
}

/// Mitsuba's specular lobe without F and the reflectance: D(h) G(ωi, ωo) / (4 cos θi cos θo),
/// D the normalized Beckmann distribution, G = G1(ωi) G1(ωo) ([`smith_g1`]). 1/sr.
pub fn walter_smith_lobe(wi: DVec3, wo: DVec3, alpha: f64) -> (f64, f64) {
    let h = (wi + wo).normalize();
    let d = beckmann_normalized(h.z, alpha);
    let g = smith_g1(wi, h, alpha) * smith_g1(wo, h, alpha);
    (d * g / (4.0 * wi.z * wo.z), wi.dot(h))
}

/// ∫ over microfacet normals of D_vis(m | ωi) · w(m), D_vis = G1(ωi, m) max(0, ωi·m) D(m)/cos θi
/// (the visible normals Mitsuba samples), on a grid in u = √(2θm/π) × φm.
fn visible_normal_integral(wi: DVec3, alpha: f64, w: impl Fn(DVec3) -> f64) -> f64 {
    let (nu, nphi) = (128usize, 48usize);
    let mut sum = 0.0;
    for a in 0..nu {
        let u = (a as f64 + 0.5) / nu as f64;
        let theta = u * u * FRAC_PI_2;
        let jac = PI * u * theta.sin() * (1.0 / nu as f64) * (TAU / nphi as f64);
        for b in 0..nphi {
            let m = spherical_to_vec(theta, (b as f64 + 0.5) / nphi as f64 * TAU);
            let c = wi.dot(m);
            if c <= 0.0 {
                continue;
            }
            let dvis = smith_g1(wi, m, alpha) * c * beckmann_normalized(m.z, alpha) / wi.z;
            sum += dvis * w(m) * jac;
        }
    }
    sum
}

/// Rough dielectric transmittance into the material from cos θ = μ (Mitsuba's
/// `eval_transmittance`): ∫ D_vis (1 − F(ωi·m, η)) G1(ωt, m) dm, ωt refracted through m.
fn transmittance(mu: f64, alpha: f64, eta: f64) -> f64 {
    let wi = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
    visible_normal_integral(wi, alpha, |m| {
        let c = wi.dot(m);
        let sin2t = (1.0 - c * c) / (eta * eta);
        if sin2t >= 1.0 {
            return 0.0;
        }
        let wt = -wi / eta + m * (c / eta - (1.0 - sin2t).sqrt());
        (1.0 - fresnel(c, eta)) * smith_g1(wt, m, alpha)
    })
}

/// Rough dielectric reflectance from cos θ = μ with relative index `eta` (Mitsuba's
/// `eval_reflectance`): ∫ D_vis F(ωi·m, η) G1(ωr, m) dm, ωr reflected about m, above.
fn reflectance(mu: f64, alpha: f64, eta: f64) -> f64 {
    let wi = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
    visible_normal_integral(wi, alpha, |m| {
        let c = wi.dot(m);
        let wr = 2.0 * c * m - wi;
        if wr.z <= 0.0 {
            return 0.0;
        }
        fresnel(c, eta) * smith_g1(wr, m, alpha)
    })
}

/// Mitsuba's `roughplastic` (Beckmann, `nonlinear = false`): f = F(ωi·h, η) D G/(4 cos θi
/// cos θo) · specular + diffuse / (1 − R_int) · t(θi) t(θo) / (π η²), t the rough
/// transmittance table, R_int = 2 · mean over the table's μ of μ · R(μ; 1/η).
#[derive(Clone, Debug, PartialEq)]
pub struct RoughPlastic {
    pub alpha: f64,
    pub eta: f64,
    pub diffuse: [f64; 3],
    pub specular: [f64; 3],
    transmittance: Vec<f64>,
    internal_reflectance: f64,
}

fn mu_node(i: usize) -> f64 {
    (i as f64 / (TRANSMITTANCE_RES - 1) as f64).max(1e-6)
}

impl RoughPlastic {
    pub fn new(alpha: f64, eta: f64, diffuse: [f64; 3], specular: [f64; 3]) -> Self {
        let transmittance =
            (0..TRANSMITTANCE_RES).map(|i| transmittance(mu_node(i), alpha, eta)).collect();
        let internal_reflectance = 2.0
            * (0..TRANSMITTANCE_RES)
                .map(|i| reflectance(mu_node(i), alpha, 1.0 / eta) * mu_node(i))
                .sum::<f64>()
            / TRANSMITTANCE_RES as f64;
        Self { alpha, eta, diffuse, specular, transmittance, internal_reflectance }
    }

    /// Mitsuba's `lerp_gather`: t at cos θ, linear between the table's nodes.
    fn t(&self, mu: f64) -> f64 {
        let x = mu.clamp(0.0, 1.0) * (TRANSMITTANCE_RES - 1) as f64;
        let i = (x as usize).min(TRANSMITTANCE_RES - 2);
        let w = x - i as f64;
        self.transmittance[i] * (1.0 - w) + self.transmittance[i + 1] * w
    }

    /// The specular and diffuse shapes at a pair (f per unit specular / diffuse reflectance).
    fn shapes(&self, wi: DVec3, wo: DVec3) -> (f64, f64) {
        let (lobe, c) = walter_smith_lobe(wi, wo, self.alpha);
        let spec = fresnel(c, self.eta) * lobe;
        let diff = self.t(wi.z) * self.t(wo.z)
            / (PI * self.eta * self.eta * (1.0 - self.internal_reflectance));
        (spec, diff)
    }
}

impl Brdf for RoughPlastic {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return [0.0; 3];
        }
        let (s, d) = self.shapes(wi, wo);
        [0, 1, 2].map(|c| self.specular[c] * s + self.diffuse[c] * d)
    }
}

/// Mitsuba's `roughconductor` (Beckmann): f = F_conductor(ωi·h; η + ik) D G/(4 cos θi cos θo)
/// · specular, per channel.
#[derive(Clone, Debug, PartialEq)]
pub struct RoughConductor {
    pub alpha: f64,
    pub eta: [f64; 3],
    pub k: [f64; 3],
    pub specular: [f64; 3],
}

impl Brdf for RoughConductor {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return [0.0; 3];
        }
        let (lobe, c) = walter_smith_lobe(wi, wo, self.alpha);
        [0, 1, 2]
            .map(|ch| self.specular[ch] * fresnel_conductor(c, self.eta[ch], self.k[ch]) * lobe)
    }
}

/// The refitted Mitsuba model of a material.
#[derive(Clone, Debug, PartialEq)]
pub enum MitsubaModel {
    Plastic(RoughPlastic),
    Conductor(RoughConductor),
}

impl Brdf for MitsubaModel {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        match self {
            MitsubaModel::Plastic(p) => p.eval(wi, wo),
            MitsubaModel::Conductor(c) => c.eval(wi, wo),
        }
    }
}

/// The pairs the refit compares on: θi, θo ∈ {2.5, 10, …, 77.5}°, φd ∈ {0, 30, …, 180}°.
fn refit_pairs() -> Vec<(DVec3, DVec3)> {
    let mut out = Vec::new();
    for a in 0..11 {
        for b in 0..11 {
            for p in 0..7 {
                let (ti, to) =
                    ((2.5 + 7.5 * a as f64).to_radians(), (2.5 + 7.5 * b as f64).to_radians());
                out.push((
                    spherical_to_vec(ti, 0.0),
                    spherical_to_vec(to, (30.0 * p as f64).to_radians()),
                ));
            }
        }
    }
    out
}

/// Least squares of target ≈ Σ_k x_k · basis_k with relative weights (1/target), x ≥ 0, for
/// one or two bases; returns the coefficients and the weighted squared residual.
fn nonneg_ls(target: &[f64], basis: &[Vec<f64>]) -> (Vec<f64>, f64) {
    let w: Vec<f64> = target.iter().map(|t| 1.0 / t.abs().max(1e-9)).collect();
    let solve = |idx: &[usize]| -> Vec<f64> {
        let n = idx.len();
        let mut a = [[0.0; 2]; 2];
        let mut b = [0.0; 2];
        for j in 0..target.len() {
            let w2 = w[j] * w[j];
            for (r, &p) in idx.iter().enumerate() {
                b[r] += w2 * basis[p][j] * target[j];
                for (c, &q) in idx.iter().enumerate() {
                    a[r][c] += w2 * basis[p][j] * basis[q][j];
                }
            }
        }
        let mut x = vec![0.0; basis.len()];
        if n == 1 {
            x[idx[0]] = if a[0][0] > 0.0 { b[0] / a[0][0] } else { 0.0 };
        } else {
            let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
            if det.abs() > 0.0 {
                x[idx[0]] = (b[0] * a[1][1] - b[1] * a[0][1]) / det;
                x[idx[1]] = (a[0][0] * b[1] - a[1][0] * b[0]) / det;
            }
        }
        x
    };
    let cost = |x: &[f64]| -> f64 {
        (0..target.len())
            .map(|j| {
                let m: f64 = (0..basis.len()).map(|k| x[k] * basis[k][j]).sum();
                ((m - target[j]) * w[j]).powi(2)
            })
            .sum()
    };
    let all: Vec<usize> = (0..basis.len()).collect();
    let mut x = solve(&all);
    if x.iter().any(|v| *v < 0.0) {
        // the best with one basis dropped
        let mut best: Option<(f64, Vec<f64>)> = None;
        for k in 0..basis.len() {
            let mut xk = solve(&[k]);
            xk.iter_mut().for_each(|v| *v = v.max(0.0));
            let c = cost(&xk);
            if best.as_ref().is_none_or(|b| c < b.0) {
                best = Some((c, xk));
            }
        }
        x = best.map(|b| b.1).unwrap_or(x);
    }
    let c = cost(&x);
    (x, c)
}

/// Weighted least squares of `t − fixed` ≈ x · basis with relative weights (1/t), x clamped
/// to [0, hi]; returns x.
fn scale_ls(t: &[f64], fixed: &[f64], basis: &[f64], hi: f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for j in 0..t.len() {
        let w2 = 1.0 / t[j].abs().max(1e-9).powi(2);
        num += w2 * basis[j] * (t[j] - fixed[j]);
        den += w2 * basis[j] * basis[j];
    }
    if den > 0.0 {
        (num / den).clamp(0.0, hi)
    } else {
        0.0
    }
}

/// Relative squared misfit Σ((model − t)/t)².
fn misfit2(model: &[[f64; 3]], target: &[[f64; 3]]) -> f64 {
    model
        .iter()
        .zip(target)
        .map(|(m, t)| (0..3).map(|c| ((m[c] - t[c]) / t[c].abs().max(1e-9)).powi(2)).sum::<f64>())
        .sum()
}

/// The model for one α and its relative squared misfit to `target`. The specular reflectance
/// is one grey value (the fitted ks is grey, and Mitsuba takes a float above 1 where an RGB
/// reflectance must stay in [0, 1]): the per-channel least-squares values' mean; the diffuse
/// reflectance is per channel, re-solved given it and kept in [0, 1].
fn fit_at(
    material: &Material,
    alpha: f64,
    pairs: &[(DVec3, DVec3)],
    target: &[[f64; 3]],
) -> Option<(MitsubaModel, f64)> {
    let channel = |c: usize| -> Vec<f64> { target.iter().map(|v| v[c]).collect() };
    let model = match material {
        Material::CookTorrance(ct) => {
            let probe = RoughPlastic::new(alpha, ct.ior, [0.0; 3], [0.0; 3]);
            let shapes: Vec<(f64, f64)> = pairs.iter().map(|(a, b)| probe.shapes(*a, *b)).collect();
            let spec_shape: Vec<f64> = shapes.iter().map(|s| s.0).collect();
            let diff_shape: Vec<f64> = shapes.iter().map(|s| s.1).collect();
            let basis = vec![spec_shape.clone(), diff_shape.clone()];
            let s = (0..3).map(|c| nonneg_ls(&channel(c), &basis).0[0]).sum::<f64>() / 3.0;
            let fixed: Vec<f64> = spec_shape.iter().map(|v| s * v).collect();
            let diff = [0, 1, 2].map(|c| scale_ls(&channel(c), &fixed, &diff_shape, 1.0));
            MitsubaModel::Plastic(RoughPlastic { diffuse: diff, specular: [s; 3], ..probe })
        }
        Material::Conductor(cd) => {
            let probe = RoughConductor { alpha, eta: cd.eta, k: cd.k, specular: [1.0; 3] };
            let unit: Vec<[f64; 3]> = pairs.iter().map(|(a, b)| probe.eval(*a, *b)).collect();
            let zero = vec![0.0; pairs.len()];
            let s = (0..3)
                .map(|c| {
                    scale_ls(
                        &channel(c),
                        &zero,
                        &unit.iter().map(|u| u[c]).collect::<Vec<_>>(),
                        f64::INFINITY,
                    )
                })
                .sum::<f64>()
                / 3.0;
            MitsubaModel::Conductor(RoughConductor { specular: [s; 3], ..probe })
        }
        Material::Lambert(_) | Material::Sum(_) => return None,
        Material::CookTorranceAniso(_) | Material::ConductorAniso(_) => return None,
    };
    let values: Vec<[f64; 3]> = pairs.iter().map(|(a, b)| model.eval(*a, *b)).collect();
    let cost = misfit2(&values, target);
    Some((model, cost))
}

/// The refit: α by golden-section search over [0.5 m, 1.5 m] (within Mitsuba's range), the
/// reflectances by non-negative weighted least squares for each α, on relative error over
/// [`refit_pairs`]. Returns the model and its relative RMS misfit to the material; `None` for a
/// Lambert material (it needs no refit: Mitsuba's `diffuse`) and a sum of lobes (one
/// `roughplastic` is one lobe).
pub fn refit(material: &Material) -> Option<(MitsubaModel, f64)> {
    let m = match material {
        Material::CookTorrance(c) => c.roughness,
        Material::Conductor(c) => c.roughness,
        Material::Lambert(_) | Material::Sum(_) => return None,
        Material::CookTorranceAniso(_) | Material::ConductorAniso(_) => return None,
    };
    let pairs = refit_pairs();
    let target: Vec<[f64; 3]> = pairs.iter().map(|(a, b)| material.eval(*a, *b)).collect();
    let (mut lo, mut hi) = ((0.5 * m).max(1e-3), (1.5 * m).min(1.0));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let cost = |a: f64| fit_at(material, a, &pairs, &target).map_or(f64::INFINITY, |r| r.1);
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut c1, mut c2) = (cost(x1), cost(x2));
    for _ in 0..14 {
        if c1 < c2 {
            hi = x2;
            x2 = x1;
            c2 = c1;
            x1 = hi - g * (hi - lo);
            c1 = cost(x1);
        } else {
            lo = x1;
            x1 = x2;
            c1 = c2;
            x2 = lo + g * (hi - lo);
            c2 = cost(x2);
        }
    }
    let alpha = 0.5 * (lo + hi);
    let (model, c) = fit_at(material, alpha, &pairs, &target)?;
    Some((model, (c / (3 * pairs.len()) as f64).sqrt()))
}

fn rgb(v: [f64; 3]) -> String {
    format!("{:?}, {:?}, {:?}", v[0], v[1], v[2])
}

/// The XML document (root `<bsdf version="3.0.0">`, loadable by `mitsuba.load_file` and
/// includable in a scene) of a refitted model, with the comment saying what was refitted.
pub fn xml_text(material: &Material, model: &MitsubaModel, misfit: f64) -> String {
    let head = format!(
        "<!-- gonio {}: Mitsuba 3 equivalent of a fitted {} material.\n     Mitsuba's model \
         differs from the lecture's (Smith G instead of the V-cavity, Walter normalization{}), \
         so it was refitted to the material first: alpha and the reflectances by least squares \
         on relative error over theta_i, theta_o 2.5..77.5 deg, phi_d 0..180 deg; relative RMS \
         misfit {:.2}%. The fitted material itself: {} -->\n",
        env!("CARGO_PKG_VERSION"),
        material.model_name(),
        if matches!(model, MitsubaModel::Plastic(_)) {
            ", diffuse coupled to the rough interface"
        } else {
            ""
        },
        100.0 * misfit,
        serde_json::to_string(material).unwrap_or_default().replace("--", "- -"),
    );
    let body = match model {
        MitsubaModel::Plastic(p) => format!(
            "<bsdf type=\"roughplastic\" version=\"3.0.0\">\n    <string name=\"distribution\" value=\"beckmann\"/>\n    \
             <float name=\"alpha\" value=\"{:?}\"/>\n    <float name=\"int_ior\" value=\"{:?}\"/>\n    \
             <float name=\"ext_ior\" value=\"1.0\"/>\n    <boolean name=\"nonlinear\" value=\"false\"/>\n    \
             <rgb name=\"diffuse_reflectance\" value=\"{}\"/>\n    <float name=\"specular_reflectance\" value=\"{:?}\"/>\n</bsdf>\n",
            p.alpha, p.eta, rgb(p.diffuse), p.specular[0]
        ),
        MitsubaModel::Conductor(c) => format!(
            "<bsdf type=\"roughconductor\" version=\"3.0.0\">\n    <string name=\"distribution\" value=\"beckmann\"/>\n    \
             <float name=\"alpha\" value=\"{:?}\"/>\n    <rgb name=\"eta\" value=\"{}\"/>\n    <rgb name=\"k\" value=\"{}\"/>\n    \
             <float name=\"specular_reflectance\" value=\"{:?}\"/>\n</bsdf>\n",
            c.alpha, rgb(c.eta), rgb(c.k), c.specular[0]
        ),
    };
    head + &body
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_interface_transmits_one_minus_f0() {
        let t = transmittance(1.0, 0.01, 1.5);
        assert!((t - 0.96).abs() < 2e-3, "{t}");
        let r = reflectance(1.0, 0.01, 1.5);
        assert!((r - 0.04).abs() < 2e-3, "{r}");
    }

    #[test]
    fn refit_of_a_conductor_keeps_alpha_near_m() {
        let gold = Material::preset("gold").unwrap();
        let (model, misfit) = refit(&gold).unwrap();
        let MitsubaModel::Conductor(c) = model else { panic!() };
        assert!((c.alpha - 0.2).abs() < 0.05, "{}", c.alpha);
        assert!(misfit < 0.5, "{misfit}");
    }
}
