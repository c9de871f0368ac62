//! The conductor fit models (`cook-torrance-conductor`, classic normalization,
//! `cook-torrance-conductor-walter`, and `cook-torrance-conductor-aniso`, classic with the
//! anisotropic Beckmann D): one lobe with the exact conductor Fresnel of a complex index η + ik
//! per channel, ks held at 1, no diffuse term. Owns their parameters (bounds by
//! transformation), starts, model values and Jacobian; the optimizer and the statistics are
//! `solve`'s and `report`'s, the residual `problem`'s.
//!
//! What the data identify, and so what is fitted (7 parameters: η_r, η_g, η_b, k_r, k_g, k_b,
//! m). A metal's reflectance is its Fresnel term: f_c = F_c(ωo·h; η_c, k_c) · S(m), with S the
//! lobe's D·G term in the model's normalization (`gonio_brdf::Conductor` with ks = 1). F_c is a
//! level F0_c = ((η−1)² + k²)/((η+1)² + k²) times a shape in θd that depends on (η_c, k_c)
//! only weakly (a dip of a few % before grazing): a free weight ks would trade off with F0
//! almost exactly, so ks is held at 1 (the physical value of the named normalization). With it
//! the level fixes F0_c, and the rise towards grazing (θd up to ~80° on the default rig) splits
//! it into η_c and k_c; their errors are correlated along the F0 contour and the report's σ
//! carry that. A metal whose lobe is not a single Beckmann lobe of one of the two
//! normalizations is not described (χ²_red says so). A brushed metal's lobe is anisotropic:
//! the anisotropic model fits (m_x, m_y) along the tangent and the bitangent and the tangent's
//! azimuth τ in place of m (9 parameters; the observations are in the sample frame, as for
//! `fit::aniso`), and reports m_x ≤ m_y with τ in (−90°, 90°].

use std::f64::consts::{FRAC_PI_2, PI};

use gonio_brdf::{AnisoConductor, Brdf, Conductor, FresnelKind, Material, Normalization};
use nalgebra::DMatrix;

use super::model::{FitModel, M_MAX, M_MIN};
use super::problem::{residual_slope, Observations};

/// Fitted η lies in [ETA_MIN, ETA_MAX] (log-uniform transform): the `Material` range is
/// (0, 10].
pub const ETA_MIN: f64 = 0.01;
pub const ETA_MAX: f64 = 10.0;
/// Fitted k lies in [K_MIN, K_MAX] (log-uniform transform); metals in the visible have
/// k ≈ 1.5…10.
pub const K_MIN: f64 = 1e-3;
pub const K_MAX: f64 = 30.0;

/// Parameter names, in the order of the parameter vector.
pub const PARAM_NAMES: [&str; 7] = ["eta_r", "eta_g", "eta_b", "k_r", "k_g", "k_b", "roughness"];

/// The anisotropic model's parameter names: m_x, m_y and τ (degrees) in place of m.
pub const ANISO_PARAM_NAMES: [&str; 9] =
    ["eta_r", "eta_g", "eta_b", "k_r", "k_g", "k_b", "roughness_x", "roughness_y", "tangent_deg"];

/// Index of m (the anisotropic model's m_x; m_y follows) in the parameter vector.
const M: usize = 6;
/// Index of the anisotropic model's τ (u in radians, the physical value in degrees).
const TANGENT: usize = 8;

/// The parameter names of a conductor model.
pub fn param_names(model: FitModel) -> &'static [&'static str] {
    if model == FitModel::CookTorranceConductorAniso {
        &ANISO_PARAM_NAMES
    } else {
        &PARAM_NAMES
    }
}

/// The normalization of a conductor model.
pub fn normalization(model: FitModel) -> Normalization {
    if model == FitModel::CookTorranceConductorWalter {
        Normalization::Walter
    } else {
        Normalization::Classic
    }
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// x = lo·(hi/lo)^s(u) and dx/du (a log-uniform bounded transform).
fn log_bounded(u: f64, lo: f64, hi: f64) -> (f64, f64) {
    let s = logistic(u);
    let span = (hi / lo).ln();
    let x = lo * (span * s).exp();
    (x, x * span * s * (1.0 - s))
}

fn log_bounded_inv(x: f64, lo: f64, hi: f64) -> f64 {
    let s = ((x / lo).ln() / (hi / lo).ln()).clamp(1e-6, 1.0 - 1e-6);
    logit(s)
}

/// Physical values (η ×3, k ×3, m; or m_x, m_y, τ) of u and their derivatives d(value)/du.
pub fn physical(u: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut value = Vec::with_capacity(u.len());
    let mut slope = Vec::with_capacity(u.len());
    for (i, &x) in u.iter().enumerate() {
        let (v, d) = match i {
            0..=2 => log_bounded(x, ETA_MIN, ETA_MAX),
            3..=5 => log_bounded(x, K_MIN, K_MAX),
            TANGENT => (x.to_degrees(), 1f64.to_degrees()),
            _ => {
                let s = logistic(x);
                (M_MIN + (M_MAX - M_MIN) * s, (M_MAX - M_MIN) * s * (1.0 - s))
            }
        };
        value.push(v);
        slope.push(d);
    }
    (value, slope)
}

/// u of physical values (clamped strictly inside their ranges).
pub fn unbounded(eta: [f64; 3], k: [f64; 3], m: f64) -> Vec<f64> {
    let mut u: Vec<f64> = eta.iter().map(|&e| log_bounded_inv(e, ETA_MIN, ETA_MAX)).collect();
    u.extend(k.iter().map(|&k| log_bounded_inv(k.max(K_MIN), K_MIN, K_MAX)));
    u.push(logit(((m - M_MIN) / (M_MAX - M_MIN)).clamp(1e-6, 1.0 - 1e-6)));
    u
}

/// u of the anisotropic model's physical values: η, k, [m_x, m_y], τ in degrees.
pub fn unbounded_aniso(eta: [f64; 3], k: [f64; 3], m: [f64; 2], tangent_deg: f64) -> Vec<f64> {
    let mut u = unbounded(eta, k, m[0]);
    u.extend(unbounded(eta, k, m[1]).get(M).copied());
    u.push(tangent_deg.to_radians());
    u
}

/// The anisotropic model's canonical form of an optimum: the model is the same under
/// (m_x, m_y, τ) → (m_y, m_x, τ + 90°) and τ → τ + 180°, so it is reported with m_x ≤ m_y and
/// τ in (−90°, 90°] (as `fit::aniso::canonical`).
pub fn canonical(u: &mut [f64]) {
    if u.len() <= TANGENT {
        return;
    }
    if u[M] > u[M + 1] {
        u.swap(M, M + 1);
        u[TANGENT] += FRAC_PI_2;
    }
    let t = (u[TANGENT] + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
    u[TANGENT] = if t <= -FRAC_PI_2 { t + PI } else { t };
}

/// Which parameters sit on a bound (within a relative 1e-6 of an end of their range).
pub fn at_bound(u: &[f64]) -> Vec<bool> {
    let (p, _) = physical(u);
    let near = |v: f64, lo: f64, hi: f64| v <= lo * (1.0 + 1e-6) || v >= hi * (1.0 - 1e-6);
    p.iter()
        .enumerate()
        .map(|(i, &v)| match i {
            0..=2 => near(v, ETA_MIN, ETA_MAX),
            3..=5 => near(v, K_MIN, K_MAX),
            TANGENT => false,
            _ => !(M_MIN + 1e-6..=M_MAX - 1e-6).contains(&v),
        })
        .collect()
}

/// The conductor of physical parameters `p` (η ×3, k ×3, m).
pub fn conductor(model: FitModel, p: &[f64]) -> Conductor {
    Conductor {
        ks: [1.0; 3],
        roughness: p[M],
        eta: [p[0], p[1], p[2]],
        k: [p[3], p[4], p[5]],
        normalization: normalization(model),
        fresnel: FresnelKind::Exact,
    }
}

/// The anisotropic conductor of physical parameters `p` (η ×3, k ×3, m_x, m_y, τ).
pub fn conductor_aniso(p: &[f64]) -> AnisoConductor {
    AnisoConductor {
        ks: [1.0; 3],
        roughness: [p[M], p[M + 1]],
        tangent_deg: p[TANGENT],
        eta: [p[0], p[1], p[2]],
        k: [p[3], p[4], p[5]],
        normalization: Normalization::Classic,
        fresnel: FresnelKind::Exact,
    }
}

/// The BRDF of a conductor model at physical parameters `p`.
fn brdf_of(model: FitModel, p: &[f64]) -> Box<dyn Brdf> {
    if model == FitModel::CookTorranceConductorAniso {
        Box::new(conductor_aniso(p))
    } else {
        Box::new(conductor(model, p))
    }
}

/// The material of a parameter vector u.
pub fn material(model: FitModel, u: &[f64]) -> Material {
    let p = physical(u).0;
    if model == FitModel::CookTorranceConductorAniso {
        return conductor_aniso(&p).into();
    }
    conductor(model, &p).into()
}

/// The model's measured value at every observation and channel for physical parameters `p`:
/// f_c at the measured angles, or Σ_q w_q f_c(node q) through the patch forward model's nodes.
pub fn values(obs: &Observations, model: FitModel, p: &[f64]) -> Vec<[f64; 3]> {
    let brdf = brdf_of(model, p);
    match &obs.patch {
        None => {
            let mut v = vec![[0.0; 3]; obs.len()];
            brdf.eval_batch(&obs.wi, &obs.wo, &mut v);
            v
        }
        Some(nodes) => {
            let mut v = vec![[0.0; 3]; nodes.wi.len()];
            brdf.eval_batch(&nodes.wi, &nodes.wo, &mut v);
            nodes
                .offsets
                .windows(2)
                .map(|r| {
                    let mut s = [0.0; 3];
                    for (w, f) in nodes.weight[r[0]..r[1]].iter().zip(&v[r[0]..r[1]]) {
                        for c in 0..3 {
                            s[c] += w * f[c];
                        }
                    }
                    s
                })
                .collect()
        }
    }
}

/// The central-difference step of physical parameter `i` at `p`: relative 1e-6, and for τ
/// (degrees) the step of 1e-6 rad.
fn step(p: &[f64], i: usize) -> f64 {
    if i == TANGENT {
        1e-6f64.to_degrees()
    } else {
        1e-6 * p[i]
    }
}

/// The model's values with parameters stepped up and down.
type Stepped = (Vec<[f64; 3]>, Vec<[f64; 3]>);

/// Jacobian of the residuals with respect to u. Channel c's value depends on η_c, k_c and the
/// lobe's shape only, so the three channels' η (then k) are stepped together: two evaluations
/// per kind and per shape parameter (m; or m_x, m_y, τ), central differences
/// ([`step`]), through the residual's slope and the transforms.
pub fn jacobian(obs: &Observations, model: FitModel, u: &[f64]) -> DMatrix<f64> {
    let (p, slope) = physical(u);
    let base = values(obs, model, &p);
    let stepped = |idx: &[usize]| -> Stepped {
        let (mut a, mut b) = (p.clone(), p.clone());
        for &i in idx {
            a[i] += step(&p, i);
            b[i] -= step(&p, i);
        }
        let (va, vb) = (values(obs, model, &a), values(obs, model, &b));
        (va, vb)
    };
    let (eta_a, eta_b) = stepped(&[0, 1, 2]);
    let (k_a, k_b) = stepped(&[3, 4, 5]);
    let shape: Vec<(usize, Stepped)> = (M..p.len()).map(|k| (k, stepped(&[k]))).collect();
    let mut j = DMatrix::zeros(3 * obs.len(), p.len());
    for i in 0..obs.len() {
        for c in 0..3 {
            let row = 3 * i + c;
            let g = residual_slope(base[i][c], obs.f[i][c], obs.sigma[i][c]);
            let d = |a: &[[f64; 3]], b: &[[f64; 3]], k: usize| {
                (a[i][c] - b[i][c]) / (2.0 * step(&p, k)) * slope[k]
            };
            j[(row, c)] = g * d(&eta_a, &eta_b, c);
            j[(row, 3 + c)] = g * d(&k_a, &k_b, 3 + c);
            for (k, (a, b)) in &shape {
                j[(row, *k)] = g * d(a, b, *k);
            }
        }
    }
    j
}

/// Starting indices η tried (a noble metal's low η, a transition metal's higher one). At a high
/// F0 (red gold: 0.96) the F0 contour runs out to large η and k, whose Fresnel curve lies lower
/// towards grazing (−1.5 % at θd = 70°, −6 % at 80°), as the patch mean of a lobe lies lower
/// than its centre value: on point values that branch can fit best, and the patch model's
/// re-fits then stay on it, with k at its bound (one seed in five of the synthetic gold test).
/// `solve` therefore tries the starts again under the patch model when its optimum misfits.
pub const ETA_STARTS: [f64; 2] = [0.2, 1.5];

/// The roughnesses the start scan tries: log-spaced over [0.01, 0.8] (ratio ≈ 1.3).
fn m_grid() -> impl Iterator<Item = f64> {
    (0..=16).map(|i| 0.01 * 80f64.powf(f64::from(i) / 16.0))
}

/// The lobe's scan at roughness `m`: per channel the F0 of the weighted least-squares fit
/// f_c ≈ F0_c · S(m) (S the lobe with F ≡ 1, through the same forward model as the fit), and
/// that fit's χ². A cheap profile of m: F taken as constant in angle.
fn scan(obs: &Observations, model: FitModel, m: f64) -> ([f64; 3], f64) {
    // k ≫ 1 makes F ≡ 1 to 1e-8.
    let s = values(obs, model, &[1.0, 1.0, 1.0, 1e4, 1e4, 1e4, m]);
    let mut f0 = [0.0; 3];
    let mut chi2 = 0.0;
    for c in 0..3 {
        let (mut fs, mut ss) = (0.0, 0.0);
        for ((f, sigma), s) in obs.f.iter().zip(&obs.sigma).zip(&s) {
            let w = sigma[c].powi(-2);
            fs += w * f[c] * s[c];
            ss += w * s[c] * s[c];
        }
        f0[c] = if ss > 0.0 { fs / ss } else { 0.0 };
        chi2 += (0..obs.len())
            .map(|i| ((f0[c] * s[i][c] - obs.f[i][c]) / obs.sigma[i][c]).powi(2))
            .sum::<f64>();
    }
    (f0, chi2)
}

/// Starts: the two best roughnesses of a log-spaced scan ([`scan`]: F0 per channel by linear
/// least squares at each m), each with η of [`ETA_STARTS`] and k per channel from F0 at that
/// η: k² = (F0 (η+1)² − (η−1)²)/(1 − F0), F0 clamped into [0.02, 0.98].
/// The anisotropic model's starts take `aniso`, the physical optimum of `cook-torrance-aniso`
/// when `auto` has it (kd ×3, ks, m_x, m_y, τ, n): see [`starts_aniso`].
pub fn starts(
    obs: &Observations,
    model: FitModel,
    aniso: Option<&[f64]>,
) -> Vec<super::solve::Start> {
    if model == FitModel::CookTorranceConductorAniso {
        return starts_aniso(obs, aniso);
    }
    let mut scanned: Vec<(f64, [f64; 3], f64)> = m_grid()
        .map(|m| {
            let (f0, chi2) = scan(obs, model, m);
            (m, f0, chi2)
        })
        .filter(|s| s.2.is_finite())
        .collect();
    scanned.sort_by(|a, b| a.2.total_cmp(&b.2));
    let mut out = Vec::new();
    for &(m0, f0, _) in scanned.iter().take(2) {
        for &eta0 in &ETA_STARTS {
            let k: [f64; 3] = std::array::from_fn(|c| {
                let f0 = f0[c].clamp(0.02, 0.98);
                let k2 = (f0 * (eta0 + 1.0).powi(2) - (eta0 - 1.0).powi(2)) / (1.0 - f0);
                k2.max(1e-4).sqrt()
            });
            out.push((Some((m0, eta0)), unbounded([eta0; 3], k, m0)));
        }
    }
    out
}

/// Ratios m_y/m_x of the anisotropic starts (the geometric mean kept) and their tangents,
/// degrees: every 45° (with m_x ≤ m_y that covers all orientations), as `fit::aniso`'s.
const START_RATIOS: [f64; 2] = [3.0, 8.0];
const START_TANGENTS: [f64; 4] = [0.0, 45.0, 90.0, 135.0];

/// The anisotropic model's starts: each isotropic start of the classic model ([`starts`]: the
/// scan's roughness as the geometric mean √(m_x m_y), its η and k) first with the lobe of
/// `cook-torrance-aniso`'s optimum `aniso` when given (its (m_x, m_y, τ): the lobe's shape
/// hardly depends on the Fresnel term), then at each ratio of [`START_RATIOS`] and each
/// tangent of [`START_TANGENTS`] (tried when no earlier start describes the data).
fn starts_aniso(obs: &Observations, aniso: Option<&[f64]>) -> Vec<super::solve::Start> {
    let (mut seeded, mut out) = (Vec::new(), Vec::new());
    for (start, u) in starts(obs, FitModel::CookTorranceConductor, None) {
        let p = physical(&u).0;
        let (eta, k, m) = ([p[0], p[1], p[2]], [p[3], p[4], p[5]], p[M]);
        if let Some(a) = aniso {
            let (mx, my, t) = (a[4], a[5], a[6]);
            seeded.push((start.map(|(_, eta0)| (mx, eta0)), unbounded_aniso(eta, k, [mx, my], t)));
        }
        for r in START_RATIOS {
            let mx = (m / r.sqrt()).clamp(2.0 * M_MIN, 0.5);
            let my = (m * r.sqrt()).clamp(2.0 * M_MIN, 0.95);
            for t in START_TANGENTS {
                out.push((start.map(|(_, eta0)| (mx, eta0)), unbounded_aniso(eta, k, [mx, my], t)));
            }
        }
    }
    seeded.extend(out);
    seeded
}
