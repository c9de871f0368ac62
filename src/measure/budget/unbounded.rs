//! The angle part a patch cannot bound (issue 15's follow-up): the part of the value's slope
//! the patch's pixels do not see, sized by a BRDF's foreshortening, and the ANGLE_UNBOUNDED
//! flag where it could exceed the budget. Owns that estimate and the flag; the measured
//! slopes and the angle part itself are `budget`'s.

use glam::DVec3;

use super::{finite, pair_dot, span_coefficients, turn, AngleModel, Budget};
use crate::config::Coordinate;
use crate::pose::Pose;

impl AngleModel {
    /// The relative error the axes' errors (drawn and backlash, σ_k = √(random² + (b/2)²))
    /// could add beyond what the patch sees, dimensionless: the part of f's slope the budget's
    /// angle part cannot measure, taken at the size a BRDF's foreshortening gives it.
    ///
    /// The patch measures ∇ln f only along its two turns v_x, v_y (`f_slopes`); of any other
    /// direction it says nothing. A non-Lambertian BRDF carries 1/cos θ of each arm (the
    /// microfacet term's 1/(4 cos θi cos θo), a Fresnel rising towards grazing): a slope of
    /// about tan θ per radian along that arm's θ, ê_θ = ∂ω/∂θ. Its part outside the patch's
    /// span, ê⊥ = ê − P ê (P the projection onto span(v_x, v_y) in the 6-D direction pair),
    /// reaches axis k as tan θ · (ê⊥ · t_k) per radian (t_k the pair's turn per radian of
    /// axis k), so
    ///
    ///   u² = Σ_arms Σ_k (tan θ_arm · ê⊥_arm · t_k · σ_k)².
    ///
    /// Where a camera grazes (θo = 80°) its patch turns ωo by only cos θo/d_c per mm: ê⊥ is
    /// nearly all of ê_θo and u is tan θo · σ_θo, while f's measured slope there says ~0 (a
    /// rough plastic's truth: 7.6 per radian). Elsewhere the patch's x turn follows the half
    /// vector that both arms move, and u is small.
    pub fn unobserved_relative_error(&self, pose: &Pose) -> f64 {
        let sigmas: Vec<f64> = (0..self.axes.len())
            .map(|k| self.axes[k].1.hypot(self.backlash.get(k).copied().unwrap_or(0.0)))
            .collect();
        if sigmas.iter().all(|s| *s == 0.0) {
            return 0.0;
        }
        let v = self.patch_turns(pose);
        let turns: Vec<(DVec3, DVec3)> = self.axes.iter().map(|&(c, _)| turn(pose, c)).collect();
        let arms = [(Coordinate::ThetaI, pose.theta_i_deg), (Coordinate::ThetaO, pose.theta_o_deg)];
        let mut u2 = 0.0;
        for (arm, theta_deg) in arms {
            let tan = theta_deg.to_radians().tan().abs();
            let e = turn(pose, arm);
            let beta = span_coefficients(&v, [pair_dot(&v[0], &e), pair_dot(&v[1], &e)])
                .unwrap_or([0.0; 2]);
            let perp = (
                e.0 - v[0].0 * beta[0] - v[1].0 * beta[1],
                e.1 - v[0].1 * beta[0] - v[1].1 * beta[1],
            );
            for (t, s) in turns.iter().zip(&sigmas) {
                u2 += (tan * pair_dot(&perp, t) * s).powi(2);
            }
        }
        finite(u2.sqrt())
    }
}

/// How much of the budget the part the patch cannot see (`AngleModel::unobserved_relative_error`)
/// may be before a sample is flagged ANGLE_UNBOUNDED: at |f| · u beyond this share of σ_total
/// in some channel, the budget's angle part is not a bound.
pub const ANGLE_UNBOUNDED_SHARE: f64 = 1.0;

/// ANGLE_UNBOUNDED where the angle errors' effect through the slope the patch cannot see
/// (`AngleModel::unobserved_relative_error`) exceeds [`ANGLE_UNBOUNDED_SHARE`] of `budget`'s
/// total in some channel of the value `f` at `actual`; 0 on an exact drive. From the pose, the
/// rig's axes' errors and the budget alone: what the measurement knows.
pub fn angle_flags(angles: &AngleModel, actual: &Pose, f: [f64; 3], budget: &Budget) -> u32 {
    let u = angles.unobserved_relative_error(actual);
    let total = budget.total();
    if u > 0.0 && (0..3).any(|c| f[c].abs() * u > ANGLE_UNBOUNDED_SHARE * total[c]) {
        crate::sample::flags::ANGLE_UNBOUNDED
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grazing_camera_leaves_its_theta_slope_unobserved_and_an_exact_drive_nothing() {
        let axes = |s: f64| AngleModel {
            axes: vec![(Coordinate::ThetaI, s), (Coordinate::ThetaO, s), (Coordinate::PhiO, s)],
            backlash: vec![0.0; 3],
            patch_mm: 20.0,
            light_mm: 500.0,
            camera_mm: 400.0,
        };
        let sigma = 4e-4;
        let model = axes(sigma);
        // Camera at θo = 80° in the light's plane: across the patch ωo turns by only
        // cos 80°/400 mm per mm against ωi's cos 30°/500: the camera arm's turn is ~97 %
        // outside what the pixels see, and the prior slope tan 80° = 5.67 reaches it whole.
        let grazing = Pose::new(30.0, 0.0, 80.0, 180.0);
        let (ci, co) = (30f64.to_radians().cos() / 500.0, 80f64.to_radians().cos() / 400.0);
        let seen = co / ci.hypot(co);
        let u = model.unobserved_relative_error(&grazing);
        let camera = 80f64.to_radians().tan() * (1.0 - seen * seen) * sigma;
        assert!(u >= camera && u < 1.2 * camera.hypot(30f64.to_radians().tan() * sigma), "{u}");
        // Overhead, both arms near the normal: tan θ ≈ 0, nothing unobserved to speak of.
        let overhead = Pose::new(1.0, 0.0, 1.0, 180.0);
        assert!(model.unobserved_relative_error(&overhead) < 0.05 * sigma);
        // An exact drive has no angle error to propagate.
        assert_eq!(axes(0.0).unobserved_relative_error(&grazing), 0.0);
        // The flag: set where u·|f| exceeds the budget's total, not where the budget is larger.
        let f = [0.1; 3];
        let small = Budget { noise: Some([1e-6; 3]), ..Default::default() };
        assert_eq!(angle_flags(&model, &grazing, f, &small), crate::sample::flags::ANGLE_UNBOUNDED);
        let large = Budget { noise: Some([1.0; 3]), ..Default::default() };
        assert_eq!(angle_flags(&model, &grazing, f, &large), 0);
        assert_eq!(angle_flags(&axes(0.0), &grazing, f, &small), 0);
    }
}
