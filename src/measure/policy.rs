//! `BracketPolicy`: the configurable rules of an exposure bracket (bounds, step, how many valid
//! frames, saturation and noise-floor thresholds, dark frames) and the exposure ladder they
//! define. Owns validation with field names; the search itself is `bracket`, the merge `hdr`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::hdr::MergeSettings;
use super::patch::PatchEstimate;

/// How a pose's exposures are chosen and judged (DESIGN.md §5). Carried in the rig config as
/// `[measure]`; every field has a default.
///
/// Exposures are taken from a ladder `initial_exposure_us · step_factor^j` (j any integer),
/// clamped to `[min_exposure_us, max_exposure_us]` with both bounds as rungs. Keeping every pose
/// on one ladder lets one dark frame per rung serve the whole run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BracketPolicy {
    /// Shortest exposure, µs.
    pub min_exposure_us: u32,
    /// Longest exposure, µs.
    pub max_exposure_us: u32,
    /// Where the first pose's bracket starts, µs (the ladder's anchor).
    pub initial_exposure_us: u32,
    /// Ratio between successive exposures (> 1; 4 = two stops).
    pub step_factor: f64,
    /// Valid frames wanted per channel (≥ 1; DESIGN.md asks for 2). Fewer gives FEW_FRAMES.
    pub min_valid_frames: usize,
    /// Most lit frames per pose, so a black or blinding pose ends.
    pub max_frames: usize,
    /// A channel of a frame is saturated when any region-of-interest pixel reaches this
    /// fraction of the camera's full scale (`CameraInfo::max_dn`).
    pub saturation_fraction: f64,
    /// A channel of a frame is under the noise floor when its mean minus the dark level is
    /// below `noise_floor_k` × the read noise (per pixel, measured from the dark frames).
    pub noise_floor_k: f64,
    /// Dark frames averaged per exposure.
    pub dark_frames: usize,
    /// Re-measure a cached dark frame older than this many seconds of rig time (absent = never).
    pub dark_max_age_s: Option<f64>,
    /// Bin size (pixels) for estimating pixel noise; 1 for raw sensor data, 2–4 for demosaiced
    /// images whose neighbouring pixels share noise.
    pub noise_bin_px: u32,
    /// `centre` (default): the value at the patch centre, where the actual angles are; `mean`:
    /// the patch average. See `PatchEstimate`.
    pub patch_estimate: PatchEstimate,
}

impl Default for BracketPolicy {
    fn default() -> Self {
        Self {
            min_exposure_us: 20,
            max_exposure_us: 2_000_000,
            initial_exposure_us: 10_000,
            step_factor: 4.0,
            min_valid_frames: 2,
            max_frames: 8,
            saturation_fraction: 0.95,
            noise_floor_k: 10.0,
            dark_frames: 4,
            dark_max_age_s: None,
            noise_bin_px: 1,
            patch_estimate: PatchEstimate::Centre,
        }
    }
}

/// A policy field with a value outside its range.
#[derive(Debug, Error, PartialEq)]
#[error("measure policy field `{field}` is invalid: {reason}")]
pub struct PolicyError {
    pub field: &'static str,
    pub reason: String,
}

impl BracketPolicy {
    /// Checks every field's range; the error names the field.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let err = |field, reason: String| Err(PolicyError { field, reason });
        if self.min_exposure_us == 0 {
            return err("min_exposure_us", "must be at least 1 µs".into());
        }
        if self.max_exposure_us < self.min_exposure_us {
            return err(
                "max_exposure_us",
                format!("must be ≥ min_exposure_us = {}", self.min_exposure_us),
            );
        }
        if !(self.min_exposure_us..=self.max_exposure_us).contains(&self.initial_exposure_us) {
            return err(
                "initial_exposure_us",
                format!("must lie in [{}, {}]", self.min_exposure_us, self.max_exposure_us),
            );
        }
        if !(self.step_factor.is_finite() && self.step_factor >= 1.1 && self.step_factor <= 100.0) {
            return err("step_factor", "must be a number in [1.1, 100]".into());
        }
        if self.min_valid_frames == 0 {
            return err("min_valid_frames", "must be at least 1".into());
        }
        if self.max_frames < self.min_valid_frames || self.max_frames > 64 {
            return err(
                "max_frames",
                format!("must lie in [min_valid_frames = {}, 64]", self.min_valid_frames),
            );
        }
        if !(self.saturation_fraction > 0.0 && self.saturation_fraction <= 1.0) {
            return err("saturation_fraction", "must lie in (0, 1]".into());
        }
        if !(self.noise_floor_k.is_finite() && self.noise_floor_k >= 0.0) {
            return err("noise_floor_k", "must be a finite number ≥ 0".into());
        }
        if !(1..=256).contains(&self.dark_frames) {
            return err("dark_frames", "must lie in [1, 256]".into());
        }
        if self.dark_max_age_s.is_some_and(|a| !(a.is_finite() && a > 0.0)) {
            return err("dark_max_age_s", "must be a positive number of seconds".into());
        }
        if !(1..=64).contains(&self.noise_bin_px) {
            return err("noise_bin_px", "must lie in [1, 64]".into());
        }
        Ok(())
    }

    /// This policy with the camera's exposure bounds (µs), the start exposure clamped into them.
    pub fn with_exposure_bounds(mut self, min_us: u32, max_us: u32) -> Self {
        self.min_exposure_us = min_us;
        self.max_exposure_us = max_us;
        self.initial_exposure_us = self.initial_exposure_us.clamp(min_us, max_us.max(min_us));
        self
    }

    /// How frames are judged and merged under this policy on a camera of full scale `max_dn`.
    pub fn merge_settings(&self, max_dn: u16) -> MergeSettings {
        MergeSettings {
            saturation_dn: self.saturation_fraction * f64::from(max_dn),
            noise_floor_k: self.noise_floor_k,
            min_valid_frames: self.min_valid_frames,
            noise_bin_px: self.noise_bin_px,
            estimate: self.patch_estimate,
        }
    }

    /// The exposure ladder, ascending and without duplicates (µs). Call on a validated policy.
    pub fn ladder(&self) -> Vec<u32> {
        let (lo, hi) = (f64::from(self.min_exposure_us), f64::from(self.max_exposure_us));
        let init = f64::from(self.initial_exposure_us);
        let step = self.step_factor.max(1.1);
        let mut rungs = vec![self.min_exposure_us, self.max_exposure_us];
        let mut t = init;
        while t >= lo {
            rungs.push(t.round() as u32);
            t /= step;
        }
        let mut t = init * step;
        while t <= hi {
            rungs.push(t.round() as u32);
            t *= step;
        }
        rungs.retain(|&r| r >= self.min_exposure_us && r <= self.max_exposure_us);
        rungs.sort_unstable();
        rungs.dedup();
        rungs
    }

    /// Index of the ladder rung nearest to `exposure_us` in log terms.
    pub fn rung_near(ladder: &[u32], exposure_us: u32) -> usize {
        let want = f64::from(exposure_us.max(1)).ln();
        let dist = |r: &u32| (f64::from(*r).ln() - want).abs();
        ladder
            .iter()
            .enumerate()
            .min_by(|a, b| dist(a.1).total_cmp(&dist(b.1)))
            .map(|(i, _)| i)
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_ladder_is_geometric_with_the_bounds() {
        let p = BracketPolicy::default();
        p.validate().unwrap();
        // 10 ms · 4^j within [20 µs, 2 s], plus both bounds: worked out by hand.
        let want = [20, 39, 156, 625, 2500, 10_000, 40_000, 160_000, 640_000, 2_000_000];
        assert_eq!(p.ladder(), want);
        assert_eq!(BracketPolicy::rung_near(&want, 10_000), 5);
        assert_eq!(BracketPolicy::rung_near(&want, 30_000), 6);
        assert_eq!(BracketPolicy::rung_near(&want, 1), 0);
        assert_eq!(BracketPolicy::rung_near(&want, u32::MAX), 9);
    }

    #[test]
    fn bounds_clamp_the_start() {
        let p = BracketPolicy::default().with_exposure_bounds(50_000, 400_000);
        p.validate().unwrap();
        assert_eq!(p.initial_exposure_us, 50_000);
        assert_eq!(p.ladder(), [50_000, 200_000, 400_000]);
    }

    #[test]
    fn validation_names_the_field() {
        type Edit = fn(&mut BracketPolicy);
        let cases: [(&str, Edit); 7] = [
            ("min_exposure_us", |p| p.min_exposure_us = 0),
            ("max_exposure_us", |p| p.max_exposure_us = 10),
            ("initial_exposure_us", |p| p.initial_exposure_us = 5_000_000),
            ("step_factor", |p| p.step_factor = f64::NAN),
            ("max_frames", |p| p.max_frames = 1),
            ("saturation_fraction", |p| p.saturation_fraction = 1.5),
            ("noise_bin_px", |p| p.noise_bin_px = 0),
        ];
        for (field, edit) in cases {
            let mut p = BracketPolicy::default();
            edit(&mut p);
            assert_eq!(p.validate().unwrap_err().field, field);
        }
    }

    #[test]
    fn serde_defaults_and_unknown_fields() {
        let p: BracketPolicy = toml::from_str("step_factor = 2.0").unwrap();
        assert_eq!(p.step_factor, 2.0);
        assert_eq!(p.min_valid_frames, 2);
        let e = toml::from_str::<BracketPolicy>("stepfactor = 2.0").unwrap_err().to_string();
        assert!(e.contains("stepfactor"), "{e}");
    }
}
