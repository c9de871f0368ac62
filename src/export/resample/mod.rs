//! The MERL table of a run resampled to its bin centres (`gonio export --format merl
//! --merl-resample`): each bin holds the value AT its centre, estimated from the samples
//! near it at their measured angles by a weighted local quadratic regression in ln f (at the
//! edge of the samples' reach a linear one, or a weighted mean) — no BRDF model — or −1 where
//! no sample lies near enough. Owns the fill rule and its account; each bin's estimate by
//! order is `estimate`'s, the bin space and its search `space`'s, the regression's kernel
//! `local`'s, the file and sidecar `merl_out`'s.
//!
//! # The rule
//! - **Distance**: Euclidean in MERL's continuous bin coordinates (√(θh°·90), θd°, φd°
//!   folded by reciprocity, periodic over 180°; `space`), one unit a bin — the table's own
//!   spacing, fine in θh where a lobe is steep — with the φd offset scaled by
//!   [`phi_d_scale`] at the bin's centre: φd is degenerate near the specular direction
//!   (θh → 0) and retro-reflection (θd → 0).
//! - **Neighbours**: a bin's estimate uses its [`Resampling::neighbours`] nearest usable
//!   samples within [`Resampling::radius_bins`] of its centre, weighted by the tricube
//!   (1 − (d/b)³)³ with b 1.1 × the farthest one's distance.
//! - **Estimate**: the quadratic in the offsets (10 terms) fitted by weighted least squares,
//!   its value at the centre — in the directions the neighbours span: along one where they
//!   spread less than [`THIN_BINS`] (a sheet, as an in-plane run's samples) the value on
//!   them is taken, for a centre within [`OFF_BINS`] of them (`local`); per channel in ln f (f > 0 in every neighbour; else in f, and
//!   a negative estimate is stored as 0). As the equivalent kernel, value = Σ lᵢ yᵢ
//!   (`local`).
//! - **Filled when trustworthy** (`estimate`), the first of these orders whose conditions
//!   hold and whose estimate is in range:
//!   1. the quadratic: at least [`MIN_SAMPLES`] samples within the radius and an effective
//!      sample count 1/Σ lᵢ² of at least [`Resampling::min_effective`] — a centre the samples
//!      do not surround (an extrapolation) has large |lᵢ| and fails it, as does one off a
//!      sheet of samples by more than [`OFF_BINS`];
//!   2. at the edge of the samples' reach — the nearest sample within
//!      [`EDGE_REACH_BINS`] of the centre — the same quadratic with an effective count of at
//!      least [`EDGE_MIN_EFFECTIVE`] (its noise under 0.71 of a sample's);
//!   3. there, the linear (same neighbours and weights, 4 terms): at least
//!      [`MIN_SAMPLES_LINEAR`] samples and an effective count of at least
//!      [`LINEAR_MIN_EFFECTIVE`] (a one-sided extrapolation over a bin or two has 1–2);
//!   4. else there, the weighted mean of the nearest [`MEAN_NEIGHBOURS`] (tricube, bandwidth
//!      1.1 × the farthest of them), at least [`MEAN_MIN_SAMPLES`].
//!
//!   **In range**: an estimate (ln f, or f) outside the span of its neighbours' values, each
//!   widened by [`RANGE_SIGMAS`] of its σ, is not trusted (an extrapolated polynomial gone
//!   wild): a quadratic is refused and the next order tried; a linear one is clamped into
//!   the span (on a steep flank the truth may lie beyond it: the clamp keeps the estimate at
//!   the data's edge, its σ the change to the mean); both counted. The mean is always in
//!   range. Every other bin — no sample within [`EDGE_REACH_BINS`] once the surrounded
//!   quadratic fails — and every bin whose centre puts ωi or ωo at or below the horizon, is
//!   −1.
//! - **Uncertainty**: the estimate's relative σ, √(Σ lᵢ² (σᵢ/fᵢ)²) from each sample's
//!   independent σ (`Sample::std`: noise, dark, angle, patch, drift; the calibration, common
//!   to all, is not averaged down); for a lower order its bias in quadrature: the linear's
//!   change to the weighted mean of the same neighbours, the mean's weighted RMS spread of
//!   its neighbours about it (the quadratic's bias is not included). Summarized in the
//!   sidecar: relative over the bins resolved from zero (the estimate above
//!   [`RESOLVED_SIGMAS`] of its σ in every channel), absolute (1/sr, to first order in ln f)
//!   over the rest — an estimate near 0 has a relative σ of anything up to ∞.
//! - **Usable samples**: with a value (`Sample::has_value`: not occluded, saturated or
//!   without one; an under-noise estimate near zero is one, with its σ), with a half vector
//!   (ωi ≠ −ωo), finite.

mod estimate;
mod local;
pub mod space;

use gonio_brdf::coords::{from_half_diff, HalfDiff};
use gonio_brdf::table::BINS;
use gonio_brdf::{MeasuredTable, HORIZON_COS};
use serde::Serialize;

use crate::sample::Sample;
use estimate::{Hole, Point, Work};
pub use estimate::{
    Order, EDGE_MIN_EFFECTIVE, EDGE_REACH_BINS, LINEAR_MIN_EFFECTIVE, MEAN_MIN_SAMPLES,
    MEAN_NEIGHBOURS, MIN_SAMPLES_LINEAR, RANGE_SIGMAS, RESOLVED_SIGMAS,
};
use space::BucketGrid;

/// The least samples within the radius a bin's estimate needs: the quadratic's terms and two.
pub const MIN_SAMPLES: usize = local::TERMS + 2;

/// Edge of a bucket of the sample search, bins.
const BUCKET: usize = 3;

/// A direction along which a bin's neighbours spread less than this (standard deviation,
/// bins) is not fitted: the estimate is the value on their sheet or line (`local`).
pub const THIN_BINS: f64 = 0.25;

/// How far a bin's centre may lie off such a sheet or line, bins.
pub const OFF_BINS: f64 = 1.0;

/// How a resampled table is made (the module's rule); [`Resampling::default`] is
/// `gonio export --merl-resample`'s.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Resampling {
    /// Samples a bin's estimate uses at most: its nearest.
    pub neighbours: usize,
    /// How far a sample may lie from a bin's centre, bins.
    pub radius_bins: f64,
    /// The least effective sample count 1/Σ lᵢ² of a filled bin's estimate.
    pub min_effective: f64,
}

impl Default for Resampling {
    fn default() -> Self {
        Resampling { neighbours: 80, radius_bins: 5.0, min_effective: 4.0 }
    }
}

impl Resampling {
    /// Why these parameters cannot make a table, naming the one at fault.
    pub fn check(&self) -> Result<(), String> {
        if self.neighbours < MIN_SAMPLES || self.neighbours > 10_000 {
            return Err(format!(
                "neighbours {} must be in {MIN_SAMPLES}…10000 (the quadratic has {} terms)",
                self.neighbours,
                local::TERMS
            ));
        }
        if !(self.radius_bins.is_finite() && self.radius_bins > 0.0 && self.radius_bins <= 30.0) {
            return Err(format!("radius {} bins must be in (0, 30]", self.radius_bins));
        }
        if !(self.min_effective.is_finite() && self.min_effective >= 1.0) {
            return Err(format!("min_effective {} must be at least 1", self.min_effective));
        }
        Ok(())
    }
}

/// A distribution over filled bins: median, 10th and 90th percentiles, largest.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Spread {
    pub p10: f64,
    pub median: f64,
    pub p90: f64,
    pub max: f64,
}

impl Spread {
    fn of(mut v: Vec<f64>) -> Spread {
        if v.is_empty() {
            return Spread::default();
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Spread { p10: at(0.1), median: at(0.5), p90: at(0.9), max: v[v.len() - 1] }
    }
}

/// What a resampled table holds and why the rest are holes (the sidecar's account).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ResampleFill {
    pub samples_used: usize,
    /// No value (`Sample::has_value`), no half vector, or not finite.
    pub samples_excluded: usize,
    /// Bins holding an estimate.
    pub filled_bins: usize,
    /// Of those, by the order that filled them (the module's rule).
    pub filled_quadratic: usize,
    pub filled_quadratic_edge: usize,
    pub filled_linear: usize,
    pub filled_mean: usize,
    /// Quadratic estimates outside their neighbours' range, refused (the next order tried).
    pub out_of_range_quadratic: usize,
    /// Linear estimates outside their neighbours' range, clamped into it.
    pub out_of_range_linear: usize,
    /// Of those, bins holding a usable sample of their own (the rest are between samples).
    pub filled_with_own_samples: usize,
    /// Holes with some sample within the radius but fewer than [`MIN_SAMPLES`], none within
    /// [`EDGE_REACH_BINS`] (or too few for the lower orders).
    pub holes_too_few: usize,
    /// Holes whose quadratic failed (not surrounded, off a sheet, out of range), with no
    /// sample within [`EDGE_REACH_BINS`] (or the lower orders failing too).
    pub holes_not_surrounded: usize,
    /// Bins near samples whose centre is at or below the horizon (−1, as in MERL's files).
    pub bins_below_horizon: usize,
    /// Filled bins with a channel fitted in f rather than ln f (some neighbour ≤ 0 there).
    pub bins_fitted_in_f: usize,
    /// Of those, bins whose estimate came out negative in a channel, stored as 0.
    pub bins_clamped: usize,
    /// Effective sample count 1/Σ lᵢ² over filled bins.
    pub effective_samples: Spread,
    /// The estimate's relative σ (largest channel; of ln f where fitted in ln f) over the
    /// filled bins resolved from zero (the estimate above [`RESOLVED_SIGMAS`] of its σ in
    /// every channel; before the split, over all filled bins): from the samples' independent
    /// σ, and for a lower order its bias.
    pub relative_sigma: Spread,
    /// Filled bins whose estimate is not resolved from zero in some channel (at most
    /// [`RESOLVED_SIGMAS`] of its σ: fitted in f near or across 0, often clamped, or in ln f
    /// through neighbours barely above 0), whose relative σ would be relative to nearly
    /// nothing.
    pub bins_not_resolved: usize,
    /// Their absolute σ, 1/sr (largest of the channels not resolved).
    pub not_resolved_sigma: Spread,
}

/// The resampled MERL table of `samples` under `r` and its account (the module's rule).
/// `r` must pass [`Resampling::check`].
pub fn merl_resampled(samples: &[Sample], r: Resampling) -> (MeasuredTable, ResampleFill) {
    let mut fill = ResampleFill::default();
    let mut points = Vec::with_capacity(samples.len());
    let mut used: Vec<Point> = Vec::with_capacity(samples.len());
    let mut own = vec![false; BINS];
    for s in samples {
        let finite = s.brdf.iter().chain(&s.std).all(|v| v.is_finite());
        match space::coords_of(s.measured.wi(), s.measured.wo()) {
            Some(q) if s.has_value() && finite => {
                points.push(q);
                used.push(Point::new(s.brdf, s.std));
                if let Some(idx) = MeasuredTable::bin_index_of(s.measured.wi(), s.measured.wo()) {
                    own[idx] = true;
                }
            }
            _ => fill.samples_excluded += 1,
        }
    }
    fill.samples_used = used.len();
    let grid = BucketGrid::new(points, BUCKET);
    let rb = r.radius_bins;
    let near = grid.near_points([rb, rb, rb / PHI_D_SCALE_MIN]);
    let mut table = MeasuredTable::empty();
    let (mut effective, mut sigma, mut not_resolved) = (Vec::new(), Vec::new(), Vec::new());
    let mut work = Work::default();
    for (idx, &has_own) in own.iter().enumerate() {
        let c = space::centre(idx);
        if !near[grid.bucket_of(c)] {
            continue;
        }
        let scale = [1.0, 1.0, phi_d_scale(c)];
        grid.k_nearest_scaled(c, r.neighbours, r.radius_bins, scale, &mut work.found);
        if work.found.is_empty() {
            continue;
        }
        if !above_horizon(idx) {
            fill.bins_below_horizon += 1;
            continue;
        }
        let trial = estimate::estimate_bin(&grid, &used, c, scale, &r, &mut work);
        fill.out_of_range_quadratic += usize::from(trial.out_of_range[0]);
        fill.out_of_range_linear += usize::from(trial.out_of_range[1]);
        let e = match trial.estimate {
            Ok(e) => e,
            Err(Hole::TooFew) => {
                fill.holes_too_few += 1;
                continue;
            }
            Err(Hole::NotSurrounded) => {
                fill.holes_not_surrounded += 1;
                continue;
            }
        };
        match e.order {
            Order::Quadratic => fill.filled_quadratic += 1,
            Order::QuadraticEdge => fill.filled_quadratic_edge += 1,
            Order::Linear => fill.filled_linear += 1,
            Order::Mean => fill.filled_mean += 1,
        }
        fill.bins_fitted_in_f += usize::from(e.in_f);
        fill.bins_clamped += usize::from(e.value.iter().any(|&v| v < 0.0));
        // ok: idx < BINS, and the value is finite (checked in `estimate`) and clamped ≥ 0.
        let _ = table.set_bin(idx, e.value.map(|v| v.max(0.0)));
        fill.filled_bins += 1;
        fill.filled_with_own_samples += usize::from(has_own);
        effective.push(e.effective);
        match e.not_resolved_sigma() {
            None => sigma.push(e.relative_sigma),
            Some(s) => not_resolved.push(s),
        }
    }
    fill.effective_samples = Spread::of(effective);
    fill.relative_sigma = Spread::of(sigma);
    fill.bins_not_resolved = not_resolved.len();
    fill.not_resolved_sigma = Spread::of(not_resolved);
    (table, fill)
}

/// How much a φd bin counts in the distance at bin coordinates `c`, against a θh or θd bin:
/// 2·min(sin θh, sin θd), within [[`PHI_D_SCALE_MIN`], 1]. Turning φd by δ moves the pair by
/// about δ·sin θd (d turns about h) and, as θh → 0, by δ·sin θh only up to a turn of the
/// whole pair about the normal (which an isotropic BRDF does not see): near the specular
/// direction and near retro-reflection φd is degenerate, and samples many φd bins away are
/// near.
pub fn phi_d_scale(c: [f64; 3]) -> f64 {
    let theta_h = (c[0] * c[0] / 90.0).to_radians();
    let theta_d = c[1].to_radians();
    (2.0 * theta_h.sin().min(theta_d.sin())).clamp(PHI_D_SCALE_MIN, 1.0)
}

/// The least φd scale: 1/18 (a radius of 5 bins then spans 90 φd bins each way, all of them).
pub const PHI_D_SCALE_MIN: f64 = 1.0 / 18.0;

/// Whether bin `idx`'s centre (φh = 0) has ωi and ωo above the horizon.
fn above_horizon(idx: usize) -> bool {
    let (theta_h, theta_d, phi_d) = MeasuredTable::bin_center(idx);
    let (wi, wo) = from_half_diff(HalfDiff { theta_h, phi_h: 0.0, theta_d, phi_d });
    wi.z > HORIZON_COS && wo.z > HORIZON_COS
}
