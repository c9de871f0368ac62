//! `Sample`: one measured pose as the run store keeps it and every output reads it.
//! Owns the record, its flag bits and its uncertainty budget's components (their models and
//! estimation are `measure::budget`'s); storage is `store`, formats out are `export`.

use serde::{Deserialize, Serialize};

use crate::pose::Pose;

/// Flag bits of a sample (the `flags` column of the CSV, DESIGN.md §7).
pub mod flags {
    /// Fewer than two frames of the bracket were valid in some channel.
    pub const FEW_FRAMES: u32 = 1 << 0;
    /// The shortest exposure still saturated some pixel of the region of interest (the value
    /// is then a lower bound).
    pub const SATURATED: u32 = 1 << 1;
    /// The longest exposure stayed under the noise floor: the value is an unbiased estimate
    /// near zero with its standard error, not a detection.
    pub const UNDER_NOISE: u32 = 1 << 2;
    /// The light was occluded at this pose (value is dark).
    pub const OCCLUDED: u32 = 1 << 3;
    /// The move settled only after retries or the position error exceeded tolerance.
    pub const POSITION_WARNING: u32 = 1 << 4;
    /// Some frame of the bracket clipped below the configured saturation threshold: its pixels
    /// piled up at one value (found from the data, `measure::datacheck::pile_up`). The frame
    /// was dropped from the merge; `[camera] max_dn` is probably too high (65535 for 12-bit
    /// data?).
    pub const CLIPPED: u32 = 1 << 5;
    /// Frames of the bracket disagreed in exposure-normalized rate beyond their noise (the
    /// sensor is not linear there, or it clipped): the longer ones were dropped from the merge.
    pub const NONLINEAR: u32 = 1 << 6;
    /// The patch estimate's model error dominates: the patch's pixels are not described by a
    /// quartic surface beyond their noise (structure finer than the patch: a narrow peak, a
    /// kink; `measure::patch::PatchFit::misfit`), so the budget's `patch` part does not bound
    /// it, or its bias is clearly detected and exceeds the noise (`measure::budget::flags`).
    pub const PATCH_MODEL: u32 = 1 << 7;
    /// The angle errors' effect cannot be bounded from the patch: the axes have errors
    /// (repeatability, backlash, the encoder's tick) and the value's slope along some axis
    /// lies where the patch's pixels do not look (a grazing arm turns its direction by only
    /// cos θ/d per mm across the patch), so the budget's `angle` part may be far too small
    /// (`measure::budget::angle_flags`). The value itself is measured as any other; a fit
    /// takes the slope from its own model (`fit::angles`). Never set on an exact drive.
    pub const ANGLE_UNBOUNDED: u32 = 1 << 8;
    /// No BRDF value at all: the calibration refused to convert the rate (`Calibration::brdf`
    /// → Err: cos θi ≤ 0 at the sample's measured angles, the light at or below the horizon
    /// where this pose or cell looks). `brdf` and `std` hold 0 (the store keeps only finite
    /// numbers), which is no measurement of f. Files written before this bit gave such a
    /// sample UNDER_NOISE with value and σ exactly 0 ([`super::has_value`] knows them too).
    pub const NO_VALUE: u32 = 1 << 9;

    /// The flags whose sample carries no usable BRDF value ([`super::has_value`]'s rule):
    /// - OCCLUDED: the light was blocked, the value is dark;
    /// - SATURATED: the value is a lower bound, not an estimate of f (its σ does not cover);
    /// - NO_VALUE: there is no value.
    ///
    /// Every other flag leaves a value and its σ: UNDER_NOISE is the merge's unbiased estimate
    /// near zero (`measure::hdr`), FEW_FRAMES, CLIPPED and NONLINEAR a merge of the frames
    /// that were valid, POSITION_WARNING a value at its measured angles, PATCH_MODEL and
    /// ANGLE_UNBOUNDED a value whose σ misses a part (the flag says which).
    pub const NOT_A_VALUE: u32 = OCCLUDED | SATURATED | NO_VALUE;
}

/// Whether a sample with these `flags`, value and σ carries a usable BRDF value: none of
/// [`flags::NOT_A_VALUE`], and not a no-value sample of a file written before
/// [`flags::NO_VALUE`] (UNDER_NOISE with value and σ exactly 0 in every channel — a measured
/// value always has σ > 0: read noise alone gives it). The one rule every consumer of values
/// uses (MERL tables binned and resampled, the table reader, the coverage study); the ones
/// that also leave out UNDER_NOISE say so ([`is_detection`]).
pub fn has_value(flags: u32, brdf: [f64; 3], std: [f64; 3]) -> bool {
    let legacy_none = flags & flags::UNDER_NOISE != 0 && brdf.iter().chain(&std).all(|&v| v == 0.0);
    flags & flags::NOT_A_VALUE == 0 && !legacy_none
}

/// [`has_value`] and not UNDER_NOISE: a value detected above the noise floor. For consumers
/// that take f without its σ or on a log scale, where an estimate near zero (possibly
/// negative) reads as a value it is not: the renderer and exchange formats written from
/// samples (ASTM, PAB-Opto, RGL, whose gaps a reader interpolates or the fit fills) and the
/// fit (`fit::problem`, which counts them apart).
pub fn is_detection(flags: u32, brdf: [f64; 3], std: [f64; 3]) -> bool {
    has_value(flags, brdf, std) && flags & flags::UNDER_NOISE == 0
}

/// One measured plan index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Index into the plan; unique within a run.
    pub plan_index: u32,
    /// Commanded geometry.
    pub nominal: Pose,
    /// Geometry from the encoders after settling; the BRDF value belongs to these angles.
    pub measured: Pose,
    /// f per channel, 1/sr.
    pub brdf: [f64; 3],
    /// Standard error of `brdf` per channel, 1/sr: the part independent from sample to sample
    /// (`Budget::independent`: noise, dark, angle, patch, drift), DESIGN §5's `std_*`.
    pub std: [f64; 3],
    /// Bits of [`flags`].
    pub flags: u32,
    /// Rig clock when the sample was committed, seconds since the run started.
    pub rig_time_s: f64,
    /// The uncertainty budget by component (unknown in runs written before it was kept).
    #[serde(default)]
    pub budget: Budget,
}

impl Sample {
    /// Whether this sample carries a usable BRDF value ([`has_value`]).
    pub fn has_value(&self) -> bool {
        has_value(self.flags, self.brdf, self.std)
    }

    /// Whether its value is detected above the noise floor ([`is_detection`]).
    pub fn is_detection(&self) -> bool {
        is_detection(self.flags, self.brdf, self.std)
    }

    /// Standard error against absolute truth per channel, 1/sr (`std_total_*`): the budget's
    /// total (calibration included); `std` alone when the budget is unknown.
    pub fn std_total(&self) -> [f64; 3] {
        if self.budget.is_known() {
            self.budget.total()
        } else {
            self.std
        }
    }
}

/// A sample's uncertainty budget (DESIGN §5; models and estimation: `measure::budget`): per
/// component, the standard error per channel (R, G, B), 1/sr. `None` = unknown (a run file written before the budget was kept), never a silent 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    pub noise: Option<[f64; 3]>,
    pub dark: Option<[f64; 3]>,
    pub calibration: Option<[f64; 3]>,
    pub angle: Option<[f64; 3]>,
    pub patch: Option<[f64; 3]>,
    pub drift: Option<[f64; 3]>,
    /// The axes' backlash: one offset per axis and approach direction, common to the samples
    /// approached alike — correlated like the calibration, so outside `independent` (unknown
    /// in runs written before it was kept apart, whose `angle` holds it).
    #[serde(default)]
    pub backlash: Option<[f64; 3]>,
}

impl Budget {
    /// The components in order of `measure::budget::COMPONENTS`.
    pub fn components(&self) -> [Option<[f64; 3]>; 7] {
        [self.noise, self.dark, self.calibration, self.angle, self.patch, self.drift, self.backlash]
    }

    /// True when the budget was measured (a run file from before it has none).
    pub fn is_known(&self) -> bool {
        self.noise.is_some()
    }

    /// Everything but the calibration and the backlash, in quadrature: the part independent
    /// from sample to sample (a sample's `std`). Unknown components count 0.
    pub fn independent(&self) -> [f64; 3] {
        quadrature(&[self.noise, self.dark, self.angle, self.patch, self.drift])
    }

    /// All components in quadrature: the error of one value against absolute truth.
    pub fn total(&self) -> [f64; 3] {
        quadrature(&self.components())
    }
}

fn quadrature(parts: &[Option<[f64; 3]>]) -> [f64; 3] {
    std::array::from_fn(|c| parts.iter().flatten().map(|p| p[c] * p[c]).sum::<f64>().sqrt())
}
