//! How the angle errors reach a sample's value (the budget's `angle` and `backlash` parts):
//! each axis's error about its reading as the config states it, and its propagation to a
//! relative error through the value's own slope, which the patch's pixels show. Owns that
//! model; the other components and how they combine are `budget`'s.

use glam::DVec3;

use crate::config::{Coordinate, RigConfig};
use crate::measure::patch::PatchFit;
use crate::pose::Pose;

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
    pub(super) fn patch_turns(&self, pose: &Pose) -> [(DVec3, DVec3); 2] {
        let (wi, wo) = (pose.wi(), pose.wo());
        let across = |w: DVec3, e: DVec3| e - e.dot(w) * w;
        [DVec3::X, DVec3::Y]
            .map(|e| (-across(wi, e) / self.light_mm, -across(wo, e) / self.camera_mm))
    }
}

/// Dot product of two direction-pair vectors (dωi, dωo).
pub(super) fn pair_dot(a: &(DVec3, DVec3), b: &(DVec3, DVec3)) -> f64 {
    a.0.dot(b.0) + a.1.dot(b.1)
}

/// α with Σ_f (v_e·v_f) α_f = g_e for the patch's two turns `v` (the smallest-norm
/// combination Σ α_e v_e whose products with v_e are g_e); a degenerate direction drops out,
/// `None` when both do.
pub(super) fn span_coefficients(v: &[(DVec3, DVec3); 2], g: [f64; 2]) -> Option<[f64; 2]> {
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
pub(super) fn turn(pose: &Pose, c: Coordinate) -> (DVec3, DVec3) {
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

#[cfg(test)]
mod tests {
    use super::*;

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
