//! The uncertainty budget of one sample (DESIGN §5, issue 15): per channel, the standard error
//! in 1/sr of each component of a value's error, each with its model, and how they combine
//! (`independent`, `total`). Owns the components' models and their propagation to 1/sr; the
//! frame statistics they start from are `hdr`'s (noise, dark) and `patch`'s (surface fits).

use glam::DVec3;
use serde::Serialize;

use super::calibration::Calibration;
use super::cells::PixelRates;
use super::patch::PatchFit;
use super::PoseMeasurement;
use crate::config::{Coordinate, RigConfig};
use crate::pose::Pose;
pub use crate::sample::Budget;

mod unbounded;

pub use unbounded::{angle_flags, ANGLE_UNBOUNDED_SHARE};

/// A component of the budget as the sidecar lists it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Component {
    /// Field name, and the store's column prefix (`u_<name>_r`).
    pub name: &'static str,
    /// Its model in one line.
    pub model: &'static str,
    /// Whether it is common to many samples (it then does not average away in a fit or table).
    pub correlated: &'static str,
}

/// The components, in the order of [`Budget::components`].
pub const COMPONENTS: [Component; 7] = [
    Component {
        name: "noise",
        model: "photon and read noise of the merged frames, from each frame's own second \
                differences (noise::pixel_noise_var), through the patch weights",
        correlated: "no",
    },
    Component {
        name: "dark",
        model: "the subtracted dark frame's own noise: read noise²/frames per pixel through the \
                patch weights (or the dark level's variance); inside std, not beside it",
        correlated: "partly: poses sharing a cached dark of one exposure share it (counted as \
                     independent)",
    },
    Component {
        name: "calibration",
        model: "white calibration scale error ε_c·f (white-frame noise and albedo error, \
                Calibration::scale_std_rel)",
        correlated: "yes: one factor per channel for every sample of the run",
    },
    Component {
        name: "angle",
        model: "encoder tick (σ = tick/√12) and [[axis]] repeatability_deg per axis, through \
                |∇ ln(f cos θi)| estimated from the patch's own slope",
        correlated: "partly: an axis's error is drawn on each of its moves, so samples in a \
                     row with that axis unmoved share it",
    },
    Component {
        name: "patch",
        model: "bias of the patch estimate against the true centre value: the larger of the \
                quartic surface's centre value minus the estimate, where significant (beyond \
                2σ of its own noise) or where the lobe's third-order terms disagree with the \
                quartic's (a lobe's flank over a base), and the bias a lobe-shaped patch \
                (a₀·exp(quadratic)) has by its own quadratic surface; beyond a quartic the \
                sample is flagged PATCH_MODEL. A cell (measure::cells) is corrected to its \
                centre by its local surface; its patch part is how much that correction \
                changes at one order lower",
        correlated: "no",
    },
    Component {
        name: "drift",
        model: "residual of the lamp-drift correction by sentinel poses ([capture] \
                sentinel_every; store::drift: sentinel noise and the series' curvature between \
                two sentinels); 0 in a run without sentinels, whose drift is uncorrected",
        correlated: "partly: samples between the same two sentinels, and the first \
                     sentinel's noise across the run",
    },
    Component {
        name: "backlash",
        model: "[[axis]] backlash_deg/2 per axis (the coordinate sits half the play behind the \
                reading in the direction of the last move), through |∇ ln(f cos θi)| as the \
                angle part",
        correlated: "yes: one offset per axis and approach direction, common to every sample \
                     approached that way",
    },
];

/// What the budget needs from a measurement beyond its `std` (DN/s).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BudgetInputs {
    /// The dark frames' share of `std` per channel (inside it), DN/s.
    pub dark_std: [f64; 3],
    /// The patch surface fits per channel (`None`: ROI too small).
    pub patch: [Option<PatchFit>; 3],
    /// Region of interest, pixels (width, height).
    pub roi_px: (u32, u32),
    /// The merged per-pixel rates and their noise model, per channel (the cells' input,
    /// `cells::split`; empty where no merge filled them).
    pub pixels: PixelRates,
}

/// How the angle errors reach a value: each axis's coordinate σ and the geometry that turns
/// the patch's pixel slopes into a derivative per radian.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleModel {
    /// Per axis: its coordinate and the σ of the coordinate about the reading that each move
    /// draws anew (tick and repeatability, [`AxisErrors::random_deg`]), radians.
    pub axes: Vec<(Coordinate, f64)>,
    /// Per axis (in `axes` order): half its backlash, radians ([`AxisErrors::backlash_half_deg`]:
    /// one offset per approach direction, the budget's correlated `backlash` part).
    pub backlash: Vec<f64>,
    /// Patch side (the region of interest spans it, columns along the sample's x), light and
    /// camera distance from the patch centre, mm.
    pub patch_mm: f64,
    pub light_mm: f64,
    pub camera_mm: f64,
}

impl AngleModel {
    /// The axes' errors and the geometry of `config` ([`axis_errors_deg`]). On a real port
    /// each axis has its tick (σ = tick/√12) and repeatability, and its backlash apart. On the
    /// in-process simulator (`bus.port = "sim"`) the motor settles on its goal tick, which the
    /// encoder reads exactly, so the tick's part is 0; the arm's backlash and repeatability are
    /// the config's (`sim_spec` gives the simulated drive both).
    pub fn from_config(config: &RigConfig) -> AngleModel {
        let errors = axis_errors_deg(config);
        AngleModel {
            axes: errors.iter().map(|e| (e.coordinate, e.random_deg.to_radians())).collect(),
            backlash: errors.iter().map(|e| e.backlash_half_deg.to_radians()).collect(),
            patch_mm: config.sample.size_mm,
            light_mm: config.light.distance_mm,
            camera_mm: config.camera.distance_mm,
        }
    }

    /// σ of the light arm's θi about its reading, radians (0 when no axis sets θi): the part
    /// each move draws (`axes`).
    pub fn theta_i_std(&self) -> f64 {
        let sigmas: Vec<f64> = self.axes.iter().map(|a| a.1).collect();
        self.theta_i_of(&sigmas)
    }

    /// σ of the light arm's θi about its reading with its backlash, radians: what a single
    /// pose's θi is off by (e.g. the white reference's, `Calibration::with_white_angle_std`).
    pub fn theta_i_total_std(&self) -> f64 {
        self.theta_i_std().hypot(self.theta_i_of(&self.backlash))
    }

    fn theta_i_of(&self, sigmas: &[f64]) -> f64 {
        let v: f64 = self
            .axes
            .iter()
            .zip(sigmas)
            .filter(|((c, _), _)| *c == Coordinate::ThetaI)
            .map(|(_, s)| s * s)
            .sum();
        v.sqrt()
    }

    /// The relative error of a value from the angle errors, dimensionless:
    ///
    ///   σ_rel² = (tan θi · σ_θi)² + Σ_axes (∂ln f/∂q_k · σ_k)²
    ///
    /// The first term is exact: the value is divided by cos θi at the read angle
    /// (`Calibration::brdf`), and ∂ ln cos θi/∂θi = −tan θi. The second is f's own slope along
    /// each axis's coordinate q_k ([`f_slopes`](Self::f_slopes)). Without a patch fit (ROI
    /// too small) only the first term is known.
    pub fn relative_error(
        &self,
        pose: &Pose,
        rate: f64,
        fit: Option<&PatchFit>,
        roi_px: (u32, u32),
    ) -> f64 {
        let sigmas: Vec<f64> = self.axes.iter().map(|a| a.1).collect();
        self.relative_error_of(&sigmas, pose, rate, fit, roi_px)
    }

    /// [`relative_error`](Self::relative_error) of the axes' backlash (`backlash`, σ = b/2):
    /// the same propagation, a different σ.
    pub fn backlash_relative_error(
        &self,
        pose: &Pose,
        rate: f64,
        fit: Option<&PatchFit>,
        roi_px: (u32, u32),
    ) -> f64 {
        let sigmas: Vec<f64> =
            (0..self.axes.len()).map(|k| self.backlash.get(k).copied().unwrap_or(0.0)).collect();
        if sigmas.iter().all(|s| *s == 0.0) {
            return 0.0;
        }
        self.relative_error_of(&sigmas, pose, rate, fit, roi_px)
    }

    fn relative_error_of(
        &self,
        sigmas: &[f64],
        pose: &Pose,
        rate: f64,
        fit: Option<&PatchFit>,
        roi_px: (u32, u32),
    ) -> f64 {
        let tan = pose.theta_i_deg.to_radians().tan().abs();
        let cos_part = tan * self.theta_i_of(sigmas);
        let f_part = fit.map_or(0.0, |fit| {
            let slopes = self.f_slopes(pose, rate, fit, roi_px);
            sigmas.iter().zip(slopes).map(|(s, d)| (d * s).powi(2)).sum::<f64>().sqrt()
        });
        cos_part.hypot(f_part)
    }

    /// ∂ln f/∂q_k per radian of each axis's coordinate (in `axes` order), from one channel's
    /// patch slopes.
    ///
    /// A pixel at patch point P sees ωi' = (L − P)/|L − P|, ωo' likewise; its rate is
    /// R ∝ f(ωi', ωo') cos θi' / |L − P|². Moving P along the patch's x (columns) or y (rows),
    /// unit e, turns the direction pair by v_e = (−Π_i e/dl, −Π_o e/dc) per mm (Π the
    /// projection across ω; a 6-vector of (dωi, dωo)), and changes ln(1/r²) by 2 (e·ωi)/dl
    /// and ln cos θi' by (e·ωi)/dl per mm — geometry known exactly, removed. What is left is
    /// f's: g_e = ∂ln R/∂e − 3 (e·ωi)/dl = ∇ln f · v_e, shrunk by its noise (|g| → √(g² −
    /// var g)⁺). Of the gradients that give these two slopes the smallest is taken,
    /// ∇ = Σ_e α_e v_e with (v_e·v_f) α = g, and each axis's slope is ∇ · t_k, t_k the
    /// directions' turn per radian of that axis. Limits: the patch sees a 2-D slice of the
    /// 4-D direction pair; what f does across it (out of the two patch directions) is taken as
    /// nothing. The in-plane and out-of-plane turns, which the patch's x and y sample, are the
    /// ones the θ arms and the turntable make. Assumes the ROI is the patch with columns along
    /// the sample's x (the simulated camera's convention).
    pub fn f_slopes(&self, pose: &Pose, rate: f64, fit: &PatchFit, roi_px: (u32, u32)) -> Vec<f64> {
        let zero = vec![0.0; self.axes.len()];
        if !(rate > 0.0 && rate.is_finite()) || roi_px.0 == 0 || roi_px.1 == 0 {
            return zero;
        }
        let wi = pose.wi();
        let pitch = [self.patch_mm / f64::from(roi_px.0), self.patch_mm / f64::from(roi_px.1)];
        let v = self.patch_turns(pose);
        let g: [f64; 2] = std::array::from_fn(|k| {
            let e = if k == 0 { DVec3::X } else { DVec3::Y };
            let g = fit.slope_px[k] / (rate * pitch[k]) - 3.0 * e.dot(wi) / self.light_mm;
            let var = fit.slope_var[k] / (rate * pitch[k]).powi(2);
            g.signum() * (g * g - var).max(0.0).sqrt()
        });
        let Some(alpha) = span_coefficients(&v, g) else {
            return zero;
        };
        let grad = (v[0].0 * alpha[0] + v[1].0 * alpha[1], v[0].1 * alpha[0] + v[1].1 * alpha[1]);
        self.axes.iter().map(|&(c, _)| pair_dot(&grad, &turn(pose, c))).collect()
    }

    /// How the patch's two directions, x (columns) and y (rows), turn the direction pair per
    /// mm: v_e = (−Π_i e/d_l, −Π_o e/d_c), Π the projection across ω (`f_slopes`).
    fn patch_turns(&self, pose: &Pose) -> [(DVec3, DVec3); 2] {
        let (wi, wo) = (pose.wi(), pose.wo());
        let across = |w: DVec3, e: DVec3| e - e.dot(w) * w;
        [DVec3::X, DVec3::Y]
            .map(|e| (-across(wi, e) / self.light_mm, -across(wo, e) / self.camera_mm))
    }
}

/// Dot product of two direction-pair vectors (dωi, dωo).
fn pair_dot(a: &(DVec3, DVec3), b: &(DVec3, DVec3)) -> f64 {
    a.0.dot(b.0) + a.1.dot(b.1)
}

/// α with Σ_f (v_e·v_f) α_f = g_e for the patch's two turns `v` (the smallest-norm
/// combination Σ α_e v_e whose products with v_e are g_e); a degenerate direction drops out,
/// `None` when both do.
fn span_coefficients(v: &[(DVec3, DVec3); 2], g: [f64; 2]) -> Option<[f64; 2]> {
    let (m00, m01, m11) = (pair_dot(&v[0], &v[0]), pair_dot(&v[0], &v[1]), pair_dot(&v[1], &v[1]));
    let det = m00 * m11 - m01 * m01;
    if det > 1e-12 * (m00 * m11).max(f64::MIN_POSITIVE) {
        Some([(m11 * g[0] - m01 * g[1]) / det, (m00 * g[1] - m01 * g[0]) / det])
    } else if m00 >= m11 && m00 > 0.0 {
        Some([g[0] / m00, 0.0])
    } else if m11 > 0.0 {
        Some([0.0, g[1] / m11])
    } else {
        None
    }
}

/// How (ωi, ωo) turn per radian of coordinate `c` at `pose` (central differences of the
/// pose's own direction formulas, so every sign convention is the pose's).
fn turn(pose: &Pose, c: Coordinate) -> (DVec3, DVec3) {
    let h: f64 = 1e-4; // degrees
    let (plus, minus) = (shifted(pose, c, h), shifted(pose, c, -h));
    let k = 1.0 / (2.0 * h).to_radians();
    ((plus.wi() - minus.wi()) * k, (plus.wo() - minus.wo()) * k)
}

/// `pose` with coordinate `c` moved by `d_deg` degrees (a sample turntable turns both azimuths
/// the other way).
pub fn shifted(pose: &Pose, c: Coordinate, d_deg: f64) -> Pose {
    let mut p = *pose;
    match c {
        Coordinate::ThetaI => p.theta_i_deg += d_deg,
        Coordinate::PhiI => p.phi_i_deg += d_deg,
        Coordinate::ThetaO => p.theta_o_deg += d_deg,
        Coordinate::PhiO => p.phi_o_deg += d_deg,
        Coordinate::SamplePhi => {
            p.phi_i_deg -= d_deg;
            p.phi_o_deg -= d_deg;
        }
    }
    p
}

/// One axis's error about its reading, degrees, split by how it repeats.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisErrors {
    pub coordinate: Coordinate,
    /// Drawn anew on every move of the axis and kept while it stays: the encoder tick
    /// (uniform, σ = tick/√12; 0 on the in-process simulator, whose motor settles on the tick
    /// the encoder reads) and `repeatability_deg`, in quadrature.
    pub random_deg: f64,
    /// Half the backlash, `backlash_deg`/2: the coordinate sits this far behind the reading in
    /// the direction of the last move, one offset per approach direction (σ of the ±b/2
    /// two-point spread).
    pub backlash_half_deg: f64,
}

/// Each axis's [`AxisErrors`] as `config` states them (one place for the budget and the fit).
pub fn axis_errors_deg(config: &RigConfig) -> Vec<AxisErrors> {
    let sim = config.bus.port == "sim";
    config
        .axes
        .iter()
        .map(|a| {
            let tick = if sim { 0.0 } else { 1.0 / (a.ticks_per_deg * 12f64.sqrt()) };
            AxisErrors {
                coordinate: a.coordinate,
                random_deg: tick.hypot(a.repeatability_deg),
                backlash_half_deg: 0.5 * a.backlash_deg,
            }
        })
        .collect()
}

/// Significance (in its own standard deviations) beyond which the quartic's difference from
/// the estimate counts as the estimate's bias.
pub const PATCH_BIAS_SIGNIFICANCE: f64 = 2.0;

/// The patch part in DN/s: the larger of the quartic's bias estimate |Δ|, where significant
/// (beyond [`PATCH_BIAS_SIGNIFICANCE`]·σ_Δ) or where the lobe does not describe the patch
/// (`PatchFit::lobe_misfit`), and the lobe's predicted bias |B_lobe| (`PatchFit::lobe_bias`,
/// from the quadratic surface alone). Δ is the general measure but as noisy as the value
/// itself (σ_Δ ≈ 1.1 σ on a 32 × 32 patch), so a bias of 2–3 σ near a sharp lobe's peak went
/// undetected half the time; B_lobe sees the same bias from the lobe's well-determined
/// curvature (within ~5 % on the simulator's sharp plastics there) and is ≈ 0 where the patch
/// is flat. On a lobe's steep flank over a diffuse base (a m = 0.05 plastic 16° past
/// specular: ln f falls by ~4 across a 20 mm patch) B_lobe is 8× too low and a 3 σ_Δ bias
/// went undetected 1 time in 5, unflagged at 5.1 σ; the lobe's third-order terms show the
/// misfit, and there |Δ| counts whatever its size: E[Δ²] = B² + σ_Δ², the bias and what is
/// not known of it.
pub fn patch_part(fit: &PatchFit) -> f64 {
    let significant = fit.bias.abs() > PATCH_BIAS_SIGNIFICANCE * fit.bias_std;
    let quartic = if significant || fit.lobe_misfit { fit.bias.abs() } else { 0.0 };
    quartic.max(fit.lobe_bias.abs())
}

/// The budget of a value `f` (1/sr) measured as `m` at `actual` angles with `calibration`:
///
/// - noise = √(σ² − σ_dark²) / (K cos θi), σ = `m.std` (sensor noise, the dark inside it);
/// - dark = σ_dark / (K cos θi);
/// - calibration = ε_c · |f|;
/// - angle = |f| · σ_rel ([`AngleModel::relative_error`]);
/// - patch = [`patch_part`] / (K cos θi): the quartic's bias estimate |Δ| where |Δ| >
///   [`PATCH_BIAS_SIGNIFICANCE`] · σ_Δ (`PatchFit::bias`) or the lobe does not describe the
///   patch (`PatchFit::lobe_misfit`), or the lobe's predicted bias (`PatchFit::lobe_bias`)
///   where that is larger;
/// - drift = 0 here: the correction and its residual come later, when a reader asks the store
///   for the samples (`store::drift::apply`) and the run has sentinels;
/// - backlash = |f| · σ_rel of the axes' half play ([`AngleModel::backlash_relative_error`]),
///   apart from `angle` because it is common to the samples approached alike.
pub fn of(
    m: &PoseMeasurement,
    calibration: &Calibration,
    actual: &Pose,
    f: [f64; 3],
    angles: &AngleModel,
) -> Budget {
    let value = Value { rate: m.signal_rate, std: m.std, inputs: &m.budget_inputs };
    of_value(&value, calibration, actual, f, angles, actual.wi().z)
}

/// What one value was formed from (DN/s): its rate and sensor-noise error, and the budget's
/// inputs (a pose's `PoseMeasurement`, or one cell's, `cells`).
#[derive(Clone, Copy, Debug)]
pub struct Value<'a> {
    pub rate: [f64; 3],
    pub std: [f64; 3],
    pub inputs: &'a BudgetInputs,
}

/// [`of`] for any value whose rate became f = rate / (K · `geometry`): `geometry` is cos θi for
/// a pose (`Calibration::brdf`), cos θi'·(d_l/r')² for a cell off the patch centre
/// (`cells`). Every component's model as in [`of`].
pub fn of_value(
    m: &Value<'_>,
    calibration: &Calibration,
    actual: &Pose,
    f: [f64; 3],
    angles: &AngleModel,
    geometry: f64,
) -> Budget {
    let cos = geometry;
    let conv: [f64; 3] = std::array::from_fn(|c| {
        let d = calibration.rig_constant[c] * cos;
        if d > 0.0 && d.is_finite() {
            1.0 / d
        } else {
            0.0
        }
    });
    let inputs = m.inputs;
    let eps = calibration.scale_std_rel();
    let per = |g: &dyn Fn(usize) -> f64| Some(std::array::from_fn(|c| finite(g(c))));
    Budget {
        noise: per(&|c| (m.std[c].powi(2) - inputs.dark_std[c].powi(2)).max(0.0).sqrt() * conv[c]),
        dark: per(&|c| inputs.dark_std[c].min(m.std[c]) * conv[c]),
        calibration: per(&|c| eps[c] * f[c].abs()),
        angle: per(&|c| {
            let fit = inputs.patch[c].as_ref();
            f[c].abs() * angles.relative_error(actual, m.rate[c], fit, inputs.roi_px)
        }),
        patch: per(&|c| inputs.patch[c].as_ref().map_or(0.0, |fit| patch_part(fit) * conv[c])),
        drift: Some([0.0; 3]),
        backlash: per(&|c| {
            let fit = inputs.patch[c].as_ref();
            f[c].abs() * angles.backlash_relative_error(actual, m.rate[c], fit, inputs.roi_px)
        }),
    }
}

/// Significance of the patch bias beyond which, when it also exceeds the noise, the sample is
/// flagged PATCH_MODEL (stricter than [`PATCH_BIAS_SIGNIFICANCE`], so a flat material is
/// flagged by chance in about 1 sample in 100, not 1 in 8).
pub const PATCH_FLAG_SIGNIFICANCE: f64 = 3.0;

/// Flag bits the budget sets from a measurement: PATCH_MODEL where, in some channel, the patch
/// estimate's bias is clearly detected (beyond [`PATCH_FLAG_SIGNIFICANCE`] of its own noise) and
/// larger than the value's noise — the model error dominates the value's error, and the budget's
/// patch part is an estimate of it, not a bound.
pub fn flags(m: &PoseMeasurement) -> u32 {
    flags_of(&Value { rate: m.signal_rate, std: m.std, inputs: &m.budget_inputs })
}

/// [`flags`] of any value (a pose's or a cell's).
pub fn flags_of(m: &Value<'_>) -> u32 {
    let dominated = (0..3).any(|c| {
        m.inputs.patch[c].is_some_and(|fit| {
            fit.bias.abs() > PATCH_FLAG_SIGNIFICANCE * fit.bias_std && fit.bias.abs() > m.std[c]
        })
    });
    if dominated {
        crate::sample::flags::PATCH_MODEL
    } else {
        0
    }
}

fn finite(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_combine_in_quadrature_and_calibration_stays_apart() {
        let b = Budget {
            noise: Some([3.0; 3]),
            dark: Some([0.0; 3]),
            calibration: Some([12.0; 3]),
            angle: Some([4.0; 3]),
            patch: Some([0.0; 3]),
            drift: Some([0.0; 3]),
            backlash: Some([0.0; 3]),
        };
        assert_eq!(b.independent(), [5.0; 3]);
        assert_eq!(b.total(), [13.0; 3]);
        // The backlash, common to samples approached alike, stays out of the independent part.
        let b = Budget { backlash: Some([84.0; 3]), ..b };
        assert_eq!(b.independent(), [5.0; 3]);
        assert_eq!(b.total(), [85.0; 3]);
        assert!(!Budget::default().is_known());
        assert_eq!(COMPONENTS.len(), b.components().len());
    }

    #[test]
    fn a_lambert_patch_has_no_slope_of_its_own_and_its_angle_error_is_tan_theta_i() {
        // Light at θi = 60° in the x–z plane, camera overhead and far: across the patch only
        // the geometry varies (cos θi', 1/r²), so f's own slope is 0 and the angle error is the
        // cosine's, tan θi · σ_θi.
        let pose = Pose::new(60.0, 0.0, 0.0, 0.0);
        let model = AngleModel {
            axes: vec![(Coordinate::ThetaI, 1e-4)],
            backlash: vec![0.0],
            patch_mm: 20.0,
            light_mm: 500.0,
            camera_mm: 1e9,
        };
        let (dl, th) = (500.0, 60f64.to_radians());
        // Along x the light's direction turns by cos θi/dl per mm; ln cos θi' changes by
        // tan θi · cos θi/dl per mm (moving towards the light lowers θi'), and ln(1/r²) by
        // 2 sin θi/dl (r shrinks): the slope the pixels show, per mm.
        let per_mm = th.tan() * th.cos() / dl + 2.0 * th.sin() / dl;
        let rate = 1000.0;
        let pitch = 20.0 / 32.0;
        let fit = PatchFit {
            slope_px: [per_mm * rate * pitch, 0.0],
            slope_var: [0.0; 2],
            bias: 0.0,
            bias_std: 0.0,
            lobe_bias: 0.0,
            lobe_misfit: false,
            misfit: false,
        };
        assert!(model.f_slopes(&pose, rate, &fit, (32, 32))[0].abs() < 1e-6);
        let rel = model.relative_error(&pose, rate, Some(&fit), (32, 32));
        assert!((rel / (th.tan() * 1e-4) - 1.0).abs() < 1e-6, "{rel}");
        // A lobe with a slope of its own along θi, 10 per radian: moving along x turns the
        // light by cos θi/dl per mm (towards lower θi), so the pixels show −10 · cos θi/dl per
        // mm on top of the geometry; the slope comes back along the light arm's θi.
        let lobe =
            PatchFit { slope_px: [(per_mm - 10.0 * th.cos() / dl) * rate * pitch, 0.0], ..fit };
        let d = model.f_slopes(&pose, rate, &lobe, (32, 32))[0];
        assert!((d / 10.0 - 1.0).abs() < 1e-6, "{d}");
        let rel = model.relative_error(&pose, rate, Some(&lobe), (32, 32));
        assert!((rel / (th.tan().hypot(10.0) * 1e-4) - 1.0).abs() < 1e-6, "{rel}");
    }
}
