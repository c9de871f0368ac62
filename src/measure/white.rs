//! The white-reference step's fixed choices: where on the rig the white reference is measured
//! and how many times. The engine performs the step (`engine::calibrate`) and the planner's
//! estimate counts its rig time; the radiometry is `calibration`'s.

use crate::pose::Pose;

/// Where the white reference is measured: light 30° off the normal, camera on the normal —
/// far from the specular direction, well inside every limit of the default rig.
pub const WHITE_POSE: Pose =
    Pose { theta_i_deg: 30.0, phi_i_deg: 0.0, theta_o_deg: 0.0, phi_o_deg: 0.0 };

/// White measurements averaged into the rig constant. The constant scales every sample of
/// the run, so its error is common to all of them: one measurement's noise (≈ a sample's)
/// would shift a whole run by up to ~2σ of each value. Eight repeats cost about a second of rig
/// time and cut that error by √8.
pub const WHITE_REPEATS: usize = 8;

/// The material the simulator mounts as the white reference.
pub const WHITE_PRESET: &str = "white-reference";
