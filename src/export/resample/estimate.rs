//! One bin's estimate under the resampling rule (`resample`'s module doc): the local
//! quadratic, else — at the edge of the samples' reach — the quadratic at a lower effective
//! count, the local linear, the local weighted mean, each under its own conditions; an
//! estimate outside the range its neighbours span is not trusted; its σ (noise and, for the
//! lower orders, their bias). Owns
//! the orders, their conditions and the range check; the search is `space`'s, the kernels
//! `local`'s, the account `resample`'s.

use serde::Serialize;

use super::local::{self, Fit};
use super::space::{self, BucketGrid};
use super::{Resampling, MIN_SAMPLES, OFF_BINS, THIN_BINS};

/// The least samples within the radius the linear estimate needs: its terms and two.
pub const MIN_SAMPLES_LINEAR: usize = local::LINEAR_TERMS + 2;

/// The least effective sample count 1/Σ lᵢ² of a quadratic estimate at the edge (half the
/// surrounded one's default: its noise at most 0.71 of a sample's).
pub const EDGE_MIN_EFFECTIVE: f64 = 2.0;

/// The least effective sample count of a linear estimate at the edge: its noise at most a
/// single sample's (a one-sided extrapolation over a bin or two has 1–2; 2 sent most edge
/// bins to the mean, several times farther off the truth in the tests).
pub const LINEAR_MIN_EFFECTIVE: f64 = 1.0;

/// How far a bin's centre may lie from its nearest sample for a lower-order estimate (the
/// edge fill), bins in the resampler's distance.
pub const EDGE_REACH_BINS: f64 = 2.0;

/// Samples the weighted mean uses at most: the nearest.
pub const MEAN_NEIGHBOURS: usize = 16;

/// The least samples the weighted mean needs.
pub const MEAN_MIN_SAMPLES: usize = 3;

/// How far outside its neighbours' values (each widened by this many of its σ) an estimate
/// may lie and still be trusted.
pub const RANGE_SIGMAS: f64 = 3.0;

/// A filled bin's estimate is resolved from zero where it exceeds this many of its σ in every
/// channel (in ln f: its relative σ is under 1/this); elsewhere — fitted in f near or across
/// 0, or in ln f through neighbours barely above 0, whose σ/f is huge — its relative σ is
/// relative to nearly nothing and the sidecar gives its absolute σ instead
/// (`ResampleFill::not_resolved_sigma`).
pub const RESOLVED_SIGMAS: f64 = 3.0;

/// The order of the local polynomial that filled a bin, and under which conditions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Order {
    /// Surrounded: effective count at least `Resampling::min_effective`.
    Quadratic,
    /// At the edge: effective count at least [`EDGE_MIN_EFFECTIVE`].
    QuadraticEdge,
    Linear,
    Mean,
}

/// A usable sample's value and independent σ per channel, 1/sr, with ln f and the ln of
/// f ± [`RANGE_SIGMAS`]·σ (NaN, or −∞ for the lower bound, where not positive).
pub(super) struct Point {
    f: [f64; 3],
    sigma: [f64; 3],
    ln: [f64; 3],
    ln_lo: [f64; 3],
    ln_hi: [f64; 3],
}

impl Point {
    pub(super) fn new(f: [f64; 3], sigma: [f64; 3]) -> Point {
        let ln_pos = |v: f64| if v > 0.0 { v.ln() } else { f64::NAN };
        Point {
            f,
            sigma,
            ln: f.map(ln_pos),
            ln_lo: [0, 1, 2].map(|c| {
                let v = f[c] - RANGE_SIGMAS * sigma[c];
                if v > 0.0 {
                    v.ln()
                } else {
                    f64::NEG_INFINITY
                }
            }),
            ln_hi: [0, 1, 2].map(|c| ln_pos(f[c] + RANGE_SIGMAS * sigma[c])),
        }
    }
}

/// Buffers reused from bin to bin; `found` holds the bin's neighbours (squared distance, id),
/// nearest first.
#[derive(Default)]
pub(super) struct Work {
    pub(super) found: Vec<(f64, u32)>,
    x: Vec<[f64; 3]>,
    w: Vec<f64>,
    l: Vec<f64>,
}

/// One bin's estimate.
pub(super) struct Estimate {
    pub(super) value: [f64; 3],
    pub(super) effective: f64,
    /// Relative σ, largest channel: noise and, for a lower order, its bias.
    pub(super) relative_sigma: f64,
    /// Absolute σ per channel, 1/sr: the relative one times |value| (in ln f, to first
    /// order).
    pub(super) sigma: [f64; 3],
    /// Some channel fitted in f, not ln f.
    pub(super) in_f: bool,
    pub(super) order: Order,
}

impl Estimate {
    /// `None` when the estimate exceeds [`RESOLVED_SIGMAS`] of its σ in every channel (resolved
    /// from zero); else the largest absolute σ (1/sr) of the channels where it does not.
    pub(super) fn not_resolved_sigma(&self) -> Option<f64> {
        (0..3)
            .filter(|&ch| self.value[ch] <= RESOLVED_SIGMAS * self.sigma[ch]) // finite: `fit`
            .map(|ch| self.sigma[ch])
            .reduce(f64::max)
    }
}

/// Why a bin near samples holds no estimate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Hole {
    /// Fewer than [`MIN_SAMPLES`] within the radius, and no lower order could fill it.
    TooFew,
    /// The quadratic was tried and failed, and no lower order could fill it.
    NotSurrounded,
}

/// What trying a bin came to: the estimate or why not, and which orders were refused for an
/// estimate outside their neighbours' range (quadratic, linear).
pub(super) struct Trial {
    pub(super) estimate: Result<Estimate, Hole>,
    pub(super) out_of_range: [bool; 2],
}

/// The estimate at centre `c` from its neighbours `work.found` (non-empty) by the module's
/// rule: the first order whose conditions hold and whose estimate is in range.
pub(super) fn estimate_bin(
    grid: &BucketGrid,
    used: &[Point],
    c: [f64; 3],
    scale: [f64; 3],
    r: &Resampling,
    work: &mut Work,
) -> Trial {
    let n = work.found.len();
    let mut trial = Trial { estimate: Err(Hole::TooFew), out_of_range: [false; 2] };
    let quadratic = if n >= MIN_SAMPLES { fit(grid, used, c, scale, n, 2, work) } else { None };
    if n >= MIN_SAMPLES {
        trial.estimate = Err(Hole::NotSurrounded);
    }
    if let Some(f) = &quadratic {
        trial.out_of_range[0] = !f.in_range;
        if f.in_range && f.effective >= r.min_effective {
            trial.estimate = Ok(f.estimate(Order::Quadratic, [0.0; 3]));
            return trial;
        }
    }
    if work.found[0].0.sqrt() > EDGE_REACH_BINS {
        return trial;
    }
    if let Some(f) = quadratic.filter(|f| f.in_range && f.effective >= EDGE_MIN_EFFECTIVE) {
        trial.estimate = Ok(f.estimate(Order::QuadraticEdge, [0.0; 3]));
        return trial;
    }
    if n >= MIN_SAMPLES_LINEAR {
        if let Some(mut f) = fit(grid, used, c, scale, n, 1, work) {
            if f.effective >= LINEAR_MIN_EFFECTIVE {
                if !f.in_range {
                    trial.out_of_range[1] = true;
                    f.clamp_to_range();
                }
                let bias = f.change_to_mean();
                trial.estimate = Ok(f.estimate(Order::Linear, bias));
                return trial;
            }
        }
    }
    let m = n.min(MEAN_NEIGHBOURS);
    if m >= MEAN_MIN_SAMPLES {
        if let Some(f) = fit(grid, used, c, scale, m, 0, work) {
            // The weighted mean lies within its neighbours' values: always in range.
            let bias = f.spread;
            trial.estimate = Ok(f.estimate(Order::Mean, bias));
        }
    }
    trial
}

/// A local fit's value at the centre and what the rule asks of it.
struct Fitted {
    value: [f64; 3],
    /// The noise's relative variance per channel, √(Σ lᵢ² (σᵢ/fᵢ)²)² (in f: relative to
    /// `unit`).
    noise_var: [f64; 3],
    /// What a relative σ is relative to per channel, 1/sr: the value (in ln f), or its size
    /// |value|, at least √`f64::MIN_POSITIVE` so that 0 keeps its σ (in f).
    unit: [f64; 3],
    /// The weighted mean (the degree-0 estimate with the same weights) per channel.
    mean: [f64; 3],
    /// The weighted RMS spread of the neighbours about the value, relative (in ln f: of ln f).
    spread: [f64; 3],
    effective: f64,
    /// Per channel: fitted in ln f (every neighbour positive there), else in f.
    in_ln: [bool; 3],
    /// Every channel within its neighbours' range (each widened by [`RANGE_SIGMAS`]·σ).
    in_range: bool,
    /// That range per channel (in ln f, or f, as fitted).
    range: [(f64, f64); 3],
}

impl Fitted {
    /// The estimate of this order, its σ the noise and `bias` (relative, per channel) in
    /// quadrature.
    fn estimate(&self, order: Order, bias: [f64; 3]) -> Estimate {
        let relative = [0, 1, 2].map(|ch| (self.noise_var[ch] + bias[ch] * bias[ch]).sqrt());
        Estimate {
            value: self.value,
            effective: self.effective,
            relative_sigma: relative.iter().copied().fold(0.0f64, f64::max),
            sigma: [0, 1, 2].map(|ch| relative[ch] * self.unit[ch]),
            in_f: self.in_ln.contains(&false),
            order,
        }
    }

    /// The value moved into its neighbours' range, channel by channel (its noise's absolute
    /// size kept: in f, the relative variance rescaled to the new `unit`).
    fn clamp_to_range(&mut self) {
        for ch in 0..3 {
            let (lo, hi) = self.range[ch];
            let v = self.value[ch];
            if self.in_ln[ch] {
                self.value[ch] = v.ln().max(lo).min(hi).exp();
                self.unit[ch] = self.value[ch];
            } else {
                self.value[ch] = v.max(lo).min(hi);
                let unit = self.value[ch].abs().max(f64::MIN_POSITIVE.sqrt());
                self.noise_var[ch] *= (self.unit[ch] / unit).powi(2);
                self.unit[ch] = unit;
            }
        }
        self.in_range = true;
    }

    /// The change from this estimate to the weighted mean of the same neighbours, relative per
    /// channel: the bias a linear estimate is given (the order's change, not only noise).
    fn change_to_mean(&self) -> [f64; 3] {
        [0, 1, 2].map(|ch| {
            let (v, m) = (self.value[ch], self.mean[ch]);
            if self.in_ln[ch] {
                (v.ln() - m.ln()).abs()
            } else {
                (v - m).abs() / self.unit[ch]
            }
        })
    }
}

/// The local polynomial of `degree` through the nearest `m` of `work.found` at centre `c`
/// (tricube weights, bandwidth 1.1 × the farthest one's distance), per channel in ln f where
/// every one of them is positive there, else in f; `None` when it cannot be solved, lies off
/// a sheet of samples, or is not finite.
fn fit(
    grid: &BucketGrid,
    used: &[Point],
    c: [f64; 3],
    scale: [f64; 3],
    m: usize,
    degree: usize,
    work: &mut Work,
) -> Option<Fitted> {
    let found = &work.found[..m];
    let farthest = found.last().map_or(0.0, |f| f.0.sqrt());
    let b = (1.1 * farthest).max(1e-6);
    work.x.clear();
    work.w.clear();
    for &(d2, id) in found {
        let o = space::offset(grid.points()[id as usize], c);
        work.x.push([0, 1, 2].map(|a| o[a] * scale[a] / b));
        let t = (d2.sqrt() / b).min(1.0);
        work.w.push((1.0 - t * t * t).powi(3));
    }
    let fit = local::equivalent_kernel(
        &work.x,
        &work.w,
        degree,
        THIN_BINS / b,
        OFF_BINS / b,
        &mut work.l,
    );
    if !matches!(fit, Fit::Kernel { .. }) {
        return None;
    }
    let (l, w) = (&work.l, &work.w);
    let sum_l2: f64 = l.iter().map(|v| v * v).sum();
    let sum_w: f64 = w.iter().sum();
    let mut out = Fitted {
        value: [0.0; 3],
        noise_var: [0.0; 3],
        unit: [0.0; 3],
        mean: [0.0; 3],
        spread: [0.0; 3],
        effective: 1.0 / sum_l2,
        in_ln: [true; 3],
        in_range: true,
        range: [(0.0, 0.0); 3],
    };
    for ch in 0..3 {
        let points = || found.iter().map(|&(_, id)| &used[id as usize]);
        let (mut est, mut var, mut mean, mut lo, mut hi) =
            (0.0, 0.0, 0.0, f64::INFINITY, f64::NEG_INFINITY);
        let in_ln = points().all(|p| p.f[ch] > 0.0);
        for ((li, wi), p) in l.iter().zip(w).zip(points()) {
            let (y, s, y_lo, y_hi) = if in_ln {
                (p.ln[ch], p.sigma[ch] / p.f[ch], p.ln_lo[ch], p.ln_hi[ch])
            } else {
                let s = RANGE_SIGMAS * p.sigma[ch];
                (p.f[ch], p.sigma[ch], p.f[ch] - s, p.f[ch] + s)
            };
            est += li * y;
            var += (li * s).powi(2);
            mean += wi * y;
            lo = lo.min(y_lo);
            hi = hi.max(y_hi);
        }
        mean /= sum_w;
        // Only the mean's σ uses its spread.
        let spread2 = if degree == 0 {
            let y = points().map(|p| if in_ln { p.ln[ch] } else { p.f[ch] });
            w.iter().zip(y).map(|(wi, yi)| wi * (yi - est).powi(2)).sum::<f64>() / sum_w
        } else {
            0.0
        };
        out.in_range &= est >= lo && est <= hi;
        out.range[ch] = (lo, hi);
        if in_ln {
            out.value[ch] = est.exp();
            out.unit[ch] = out.value[ch];
            out.noise_var[ch] = var;
            out.mean[ch] = mean.exp();
            out.spread[ch] = spread2.sqrt();
        } else {
            out.in_ln[ch] = false;
            let v2 = (est * est).max(f64::MIN_POSITIVE);
            out.unit[ch] = v2.sqrt();
            out.value[ch] = est;
            out.noise_var[ch] = var / v2;
            out.mean[ch] = mean;
            out.spread[ch] = (spread2 / v2).sqrt();
        }
    }
    let finite = out.value.iter().chain(&out.noise_var).all(|v| v.is_finite());
    (finite && sum_l2 > 0.0 && sum_l2.is_finite()).then_some(out)
}
