//! `Sample`: one measured pose as the run store keeps it and every output reads it.
//! Owns the record and its flag bits; storage is `store`, formats out are `export`.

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
    /// Standard error of `brdf` per channel, 1/sr.
    pub std: [f64; 3],
    /// Bits of [`flags`].
    pub flags: u32,
    /// Rig clock when the sample was committed, seconds since the run started.
    pub rig_time_s: f64,
}
