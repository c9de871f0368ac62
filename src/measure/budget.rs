//! The uncertainty budget of one sample (DESIGN §5, issue 15): per channel, the standard error
//! in 1/sr of each component of a value's error, its model, and how they combine (`independent`,
//! `total`). Owns the components and their propagation to 1/sr — the angle errors' model is
//! `angle`'s, the angle part a patch cannot bound `unbounded`'s, the frame statistics `hdr`'s.

use serde::Serialize;

use super::calibration::Calibration;
use super::cells::PixelRates;
use super::patch::PatchFit;
use super::PoseMeasurement;
use crate::pose::Pose;
pub use crate::sample::Budget;

mod angle;
mod unbounded;

pub use angle::{axis_errors_deg, shifted, AngleModel, AxisErrors};
use angle::{pair_dot, span_coefficients, turn};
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

/// The patch estimate's bias dominates a value of sensor-noise error `std` (DN/s): clearly
/// detected (|Δ| beyond [`PATCH_FLAG_SIGNIFICANCE`]·σ_Δ) and larger than `std`.
pub fn patch_dominated(fit: &PatchFit, std: f64) -> bool {
    fit.bias.abs() > PATCH_FLAG_SIGNIFICANCE * fit.bias_std && fit.bias.abs() > std
}

/// [`flags`] of any value (a pose's or a cell's).
pub fn flags_of(m: &Value<'_>) -> u32 {
    let dominated =
        (0..3).any(|c| m.inputs.patch[c].is_some_and(|fit| patch_dominated(&fit, m.std[c])));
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
}
