//! Is a run isotropic enough for an isotropic table? The rule that decides, from the run's own
//! data, whether its samples span sample-frame azimuths of incidence that a table of
//! (θh, θd, φd) (MERL) or (θi, θo, φd) (the RGL run resampler) cannot hold, and the refusal
//! that names the reason and the ways out. Binning and writing are the formats' own.
//!
//! # The rule
//! A table of isotropic coordinates keeps only the light's azimuth *relative* to the camera's:
//! it holds one orientation of the sample. A run is **anisotropic** when its poses put the
//! light at more than one sample-frame azimuth: some measured pose (one sample per pose,
//! `RunStore::pose_samples`) or plan pose with θi ≥ [`MIN_THETA_I_DEG`] has φi, folded by a half
//! turn into (−90°, 90°] (every model gonio renders and fits is unchanged by a half turn about
//! the normal, and the light arm's far side is φi = 180°), more than [`AZIMUTH_TOLERANCE_DEG`]
//! from 0°. That is what a sample stage (or a light azimuth axis) turned away from 0° does, and
//! what a four-axis plan asks for; a three-axis rig, or a four-axis rig running an isotropic
//! plan, keeps φi at 0° or 180°. Poses, not cells: a cell's sample (`[measure] cells`) sees the
//! light from its own point of the patch, a few degrees off the pose's azimuth, with the sample
//! unturned.

use serde::Serialize;

use super::ExportError;
use crate::pose::Pose;
use crate::sample::Sample;
use crate::store::RunStore;

/// Below this θi the light's azimuth means nothing (at θi = 0 every φi is the same direction).
pub const MIN_THETA_I_DEG: f64 = 1.0;

/// How far (degrees) a folded φi may lie from 0° and still count as the plane φi = 0: above
/// the encoder tick (0.088° on a 1:1 stage) and repeatability, far below any stage step a
/// plan takes.
pub const AZIMUTH_TOLERANCE_DEG: f64 = 1.0;

/// The rule of the module doc in one sentence, written into sidecars.
pub const RULE: &str = "anisotropic when some measured pose (one sample per pose, at the patch \
    centre) or plan pose with theta_i >= 1 deg has phi_i (sample frame, folded by a half turn \
    into (-90, 90] deg) more than 1 deg from 0: the light came from more than one azimuth of the \
    sample (a sample stage or a light azimuth turned), which a table of (theta_h, theta_d, \
    phi_d) cannot hold";

/// φi folded by a half turn into (−90°, 90°].
pub fn folded_phi_i_deg(phi_i_deg: f64) -> f64 {
    let f = phi_i_deg.rem_euclid(180.0);
    if f > 90.0 {
        f - 180.0
    } else {
        f
    }
}

/// The folded φi of `pose` when it says something (θi ≥ [`MIN_THETA_I_DEG`], finite), else
/// `None`.
fn azimuth_of(pose: &Pose) -> Option<f64> {
    (pose.is_finite() && pose.theta_i_deg.abs() >= MIN_THETA_I_DEG)
        .then(|| folded_phi_i_deg(pose.phi_i_deg))
}

/// The sample-frame azimuths of incidence of a run, as the rule sees them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Azimuths {
    /// The verdict of the rule ([`RULE`]).
    pub anisotropic: bool,
    /// Measured poses (θi ≥ 1°) whose folded φi is off the plane φi = 0.
    pub samples_off_plane: usize,
    /// Of how many measured poses with θi ≥ 1°.
    pub samples_with_azimuth: usize,
    /// Plan poses off the plane φi = 0.
    pub plan_poses_off_plane: usize,
    /// The distinct folded φi of the measured poses, whole degrees, ascending.
    pub sample_phi_i_deg: Vec<i64>,
    pub rule: &'static str,
}

/// The azimuths of `poses` (measured samples, one per pose) and `plan` under the rule.
pub fn azimuths(poses: &[Sample], plan: &[Pose]) -> Azimuths {
    let off = |a: f64| a.abs() > AZIMUTH_TOLERANCE_DEG;
    let measured: Vec<f64> = poses.iter().filter_map(|s| azimuth_of(&s.measured)).collect();
    let mut distinct: Vec<i64> = measured.iter().map(|a| a.round() as i64).collect();
    distinct.sort_unstable();
    distinct.dedup();
    let samples_off_plane = measured.iter().filter(|&&a| off(a)).count();
    let plan_poses_off_plane = plan.iter().filter_map(azimuth_of).filter(|&a| off(a)).count();
    Azimuths {
        anisotropic: samples_off_plane + plan_poses_off_plane > 0,
        samples_off_plane,
        samples_with_azimuth: measured.len(),
        plan_poses_off_plane,
        sample_phi_i_deg: distinct,
        rule: RULE,
    }
}

/// The azimuths of a run: its measured poses (`pose_samples`) and its plan's poses.
pub fn run_azimuths(store: &RunStore) -> Result<Azimuths, ExportError> {
    Ok(azimuths(&store.pose_samples()?, &store.plan_poses()?))
}

impl Azimuths {
    /// Why an isotropic `table` cannot hold this run, and the ways out (`ways_out`), or `None`
    /// when the run is isotropic.
    pub fn refusal(&self, table: &str, ways_out: &str) -> Option<String> {
        if !self.anisotropic {
            return None;
        }
        let list = |v: &[i64]| {
            let shown: Vec<String> = v.iter().take(12).map(|a| format!("{a}°")).collect();
            let more = if v.len() > 12 { format!(", … ({} in all)", v.len()) } else { "".into() };
            format!("{}{more}", shown.join(", "))
        };
        let seen = if self.samples_off_plane > 0 {
            format!(
                "{} of its {} measured poses have the light at a sample-frame azimuth other \
                 than φi = 0°/180° (folded φi: {})",
                self.samples_off_plane,
                self.samples_with_azimuth,
                list(&self.sample_phi_i_deg)
            )
        } else {
            format!(
                "{} of its plan's poses put the light at a sample-frame azimuth other than \
                 φi = 0°/180°",
                self.plan_poses_off_plane
            )
        };
        Some(format!(
            "the run is anisotropic: {seen}, so the sample was measured in more than one \
             orientation, and {table} holds one orientation only; {ways_out}"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(theta_i: f64, phi_i: f64) -> Sample {
        let p = Pose::new(theta_i, phi_i, 30.0, phi_i + 180.0);
        Sample {
            plan_index: 0,
            nominal: p,
            measured: p,
            brdf: [0.1; 3],
            std: [0.0; 3],
            flags: 0,
            rig_time_s: 0.0,
            budget: Default::default(),
        }
    }

    #[test]
    fn the_far_side_and_the_tolerance_count_as_the_plane_and_a_turn_does_not() {
        assert_eq!(folded_phi_i_deg(180.0), 0.0);
        assert_eq!(folded_phi_i_deg(-179.5), 0.5);
        assert_eq!(folded_phi_i_deg(135.0), -45.0);
        assert_eq!(folded_phi_i_deg(90.0), 90.0);
        let three_axis = [at(30.0, 0.0), at(45.0, 180.0), at(20.0, 359.6), at(10.0, 0.5)];
        let a = azimuths(&three_axis, &[]);
        assert!(!a.anisotropic, "{a:?}");
        assert_eq!(a.refusal("a MERL table", "x"), None);
        // θi = 0: any φi is the same direction.
        assert!(!azimuths(&[at(0.0, 77.0), at(0.5, 40.0)], &[]).anisotropic);

        let turned = [at(30.0, 0.0), at(30.0, 45.0), at(30.0, 225.0), at(30.0, 1.5)];
        let a = azimuths(&turned, &[]);
        assert!(a.anisotropic);
        assert_eq!((a.samples_off_plane, a.samples_with_azimuth), (3, 4));
        assert_eq!(a.sample_phi_i_deg, vec![0, 2, 45]);
        let why = a.refusal("a MERL table", "give --isotropic-average").unwrap();
        assert!(why.contains("3 of its 4 measured poses") && why.contains("45°"), "{why}");
        assert!(why.ends_with("give --isotropic-average"), "{why}");
        // The plan alone (nothing measured off the plane yet) decides too.
        let plan = [Pose::new(30.0, 90.0, 30.0, 270.0)];
        let a = azimuths(&three_axis, &plan);
        assert!(a.anisotropic && a.plan_poses_off_plane == 1);
        assert!(a.refusal("t", "w").unwrap().contains("plan's poses"));
    }
}
