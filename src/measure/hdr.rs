//! HDR merge of an exposure bracket, as pure functions on frames: judging each channel of each
//! frame (saturated, under the noise floor, valid), the exposure-weighted per-pixel merge of
//! (S − dark)/t, the region-of-interest mean and its standard error. Choosing exposures is
//! `bracket`; capturing is the driver in `pose`.

use super::budget::BudgetInputs;
use super::cells::ChannelPixels;
use super::dark::DarkFrame;
use super::datacheck::{judge_bracket, pile_up_below, BracketJudgement};
use super::noise::{pixel_noise_var_of, sample_var};
use super::patch::{edge, patch_fit, weights, PatchEstimate, PatchFit};
use super::MeasureError;
use crate::camera::Frame;
use crate::sample::flags;

/// What one channel of one frame is good for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameState {
    /// Some region-of-interest pixel reached the saturation threshold.
    Saturated,
    /// Below the threshold, but pixels pile up at one value near the frame's top: clipped
    /// where the configured full scale says it cannot be (`datacheck::pile_up`).
    Clipped,
    /// Its exposure-normalized rate disagrees with the bracket's shorter frames beyond their
    /// noise (`datacheck::check_linearity`).
    Nonlinear,
    /// The mean signal above dark is below the noise floor.
    UnderNoise,
    /// Usable for the merge.
    Valid,
}

impl FrameState {
    /// Saturated, clipped or nonlinear: too bright to use, a shorter exposure may serve.
    pub fn too_bright(self) -> bool {
        matches!(self, FrameState::Saturated | FrameState::Clipped | FrameState::Nonlinear)
    }
}

/// One frame judged, per channel, with what predicts its neighbours on the ladder (the sensor
/// is linear: signal above dark scales with exposure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Judgement {
    pub states: [FrameState; 3],
    /// Factor by which the exposure could grow before the brightest pixel saturates
    /// ((threshold − dark)/(peak − dark); infinite for a flat dark frame).
    pub headroom: [f64; 3],
    /// Mean signal above dark in units of the noise floor (infinite when the floor is 0).
    pub floor_margin: [f64; 3],
}

/// How frames are judged and merged, from a `BracketPolicy` and the camera's full scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MergeSettings {
    /// A pixel value at or above this is saturated, DN.
    pub saturation_dn: f64,
    /// Noise floor in units of the per-pixel read noise.
    pub noise_floor_k: f64,
    /// Valid frames wanted per channel (fewer sets FEW_FRAMES).
    pub min_valid_frames: usize,
    /// Bin size for the pixel-noise estimate.
    pub noise_bin_px: u32,
    /// How the pixels become one value (patch centre or mean).
    pub estimate: PatchEstimate,
}

/// One lit frame and the dark it is corrected with.
#[derive(Clone, Copy, Debug)]
pub struct Exposed<'a> {
    pub exposure_us: u32,
    pub frame: &'a Frame,
    pub dark: &'a DarkFrame,
}

/// The merged result for a region of interest.
#[derive(Clone, Debug, PartialEq)]
pub struct HdrMerge {
    /// Signal rate per channel, DN/s above dark: at the patch centre or the patch mean
    /// (`MergeSettings::estimate`).
    pub signal_rate: [f64; 3],
    /// Standard error of `signal_rate` from sensor noise only (see `merge`), DN/s.
    pub std: [f64; 3],
    /// Frames that were valid per channel (and merged).
    pub valid_frames: [usize; 3],
    /// Standard deviation of the merged per-pixel rates across the region, DN/s: geometry
    /// across the patch plus noise — a description of the patch, not an error bar.
    pub patch_spread: [f64; 3],
    /// Bits of `crate::sample::flags`: FEW_FRAMES, SATURATED, UNDER_NOISE, CLIPPED, NONLINEAR.
    pub flags: u32,
    /// Per-channel state of every input frame, in input order (after the linearity check).
    pub states: Vec<[FrameState; 3]>,
    /// The dark's share of `std` and the patch surface fits the uncertainty budget needs.
    pub inputs: BudgetInputs,
}

/// Judges each channel of `frame` against `dark`: saturated if any pixel ≥ `saturation_dn`
/// (raw value), else clipped if its pixels pile up at one value (`datacheck::pile_up`: the
/// data say it saturated, whatever the full scale), else under the noise floor if mean(S) −
/// dark level < k · read noise, else valid. A clipped channel's headroom is taken from its pile.
pub fn judge(frame: &Frame, dark: &DarkFrame, th: &MergeSettings) -> Judgement {
    let mut max = [0u16; 3];
    let mut sum = [0.0f64; 3];
    for p in frame.pixels() {
        for c in 0..3 {
            max[c] = max[c].max(p.0[c]);
            sum[c] += f64::from(p.0[c]);
        }
    }
    let n = f64::from(frame.width()) * f64::from(frame.height());
    let net: [f64; 3] = std::array::from_fn(|c| sum[c] / n - dark.level[c]);
    let floor: [f64; 3] = std::array::from_fn(|c| th.noise_floor_k * dark.read_noise[c]);
    let saturated: [bool; 3] = std::array::from_fn(|c| f64::from(max[c]) >= th.saturation_dn);
    let pile: [Option<u16>; 3] = std::array::from_fn(|c| {
        if saturated[c] {
            None
        } else {
            pile_up_below(frame, c, dark, max[c])
        }
    });
    Judgement {
        states: std::array::from_fn(|c| {
            if saturated[c] {
                FrameState::Saturated
            } else if pile[c].is_some() {
                FrameState::Clipped
            } else if net[c] < floor[c] {
                FrameState::UnderNoise
            } else {
                FrameState::Valid
            }
        }),
        headroom: std::array::from_fn(|c| {
            let peak = f64::from(max[c]) - dark.level[c];
            let top = pile[c].map_or(th.saturation_dn, f64::from);
            if peak > 0.0 {
                (top - dark.level[c]) / peak
            } else {
                f64::INFINITY
            }
        }),
        floor_margin: std::array::from_fn(|c| {
            if floor[c] > 0.0 {
                net[c] / floor[c]
            } else {
                f64::INFINITY
            }
        }),
    }
}

/// Merges a bracket (DESIGN.md §5), channel by channel.
///
/// Frames used for channel c: the valid ones; if none, every frame not too bright in c (all
/// under the noise floor: UNDER_NOISE, the value is the best estimate there is, near zero); if
/// every frame is too bright, only the shortest (SATURATED: the value is a lower bound). Fewer
/// valid frames than wanted sets FEW_FRAMES. Frames clipped by the data's own evidence
/// (`FrameState::Clipped`, flag CLIPPED) and frames whose rate disagrees with the shorter
/// frames' (`check_linearity`, `FrameState::Nonlinear`, flag NONLINEAR) are not valid.
///
/// Per pixel p, with exposures t_k (s): R_p = Σ_k t_k · (S_kp − D_kp)/t_k / Σ_k t_k, the
/// exposure-weighted mean rate (inverse-variance weights when shot noise dominates). D is the
/// dark frame per pixel when its size matches, else its level. The value is Σ_p c_p R_p with the
/// weights of `patch::weights` (Σ c_p = 1): the patch-centre value of a quadratic fit, or the
/// plain mean (c_p = 1/N).
///
/// Standard error: var = Σ_k (v_k·Σ_p c_p² + var(D̄_k)) / (Σ_k t_k)², where v_k is the per-pixel
/// noise variance of frame k estimated from the frame itself (`noise::pixel_noise_var`: second
/// differences, so the patch's smooth geometric variation does not count as noise) and var(D̄_k)
/// the dark level's own variance when the level (not the per-pixel dark) is subtracted. It is
/// the error of the value from sensor noise (shot, read, quantization, dark) — not the spread of
/// the patch (`patch_spread`), and not calibration or angle errors. A cached dark frame serves
/// every pose that uses its exposure, so its (small: read noise / √frames) share is common to
/// those poses rather than independent. For the uncertainty budget (`budget::of`) the dark's
/// share of that variance is kept apart too (`inputs.dark_std`: read noise²/frames · Σ c_p²
/// per frame for a per-pixel dark — inside v, so not added twice — or var(D̄_k)), with the
/// patch surface fits of the merged rates (`patch::patch_fit`, per-pixel variance Σ_k v_k /
/// (Σ_k t_k)²); a patch the quartic does not describe sets PATCH_MODEL.
pub fn merge(frames: &[Exposed<'_>], th: &MergeSettings) -> Result<HdrMerge, MeasureError> {
    merge_judged(frames, th, &judge_bracket(frames, th))
}

/// [`merge`] of a bracket already judged: `judged` is `datacheck::judge_bracket` of these
/// same frames and darks (the driver's last re-judgement), so it is not computed again.
pub fn merge_judged(
    frames: &[Exposed<'_>],
    th: &MergeSettings,
    judged: &BracketJudgement,
) -> Result<HdrMerge, MeasureError> {
    let first = frames.first().ok_or(MeasureError::NoFrames)?;
    let (w, h) = first.frame.dimensions();
    if let Some(f) = frames.iter().find(|f| f.frame.dimensions() != (w, h)) {
        return Err(MeasureError::FrameSize { expected: (w, h), found: f.frame.dimensions() });
    }
    let c_p = weights(th.estimate, w, h);
    let sum_c2: f64 = c_p.iter().map(|c| c * c).sum();
    if judged.states.len() != frames.len() {
        return merge(frames, th); // not these frames' judgement: judge them
    }
    let (states, nonlinear) = (judged.states.clone(), judged.nonlinear);
    let noise_var = |k: usize, c: usize| judged.noise_var.get(k).and_then(|v| v[c]);
    let mut out = HdrMerge {
        signal_rate: [0.0; 3],
        std: [0.0; 3],
        valid_frames: [0; 3],
        patch_spread: [0.0; 3],
        flags: 0,
        states: Vec::new(),
        inputs: BudgetInputs::default(),
    };
    out.inputs.roi_px = (w, h);
    let weights = Weights { c_p, sum_c2 };
    for c in 0..3 {
        let mut ch = merge_channel(frames, &states, c, th, &weights, |k| noise_var(k, c))?;
        // A patch the quadratic does not describe: the centre value by a narrower surface.
        let centre = th.estimate == PatchEstimate::Centre;
        let narrowed = edge::narrowed(&ch.pixels, (w, h), ch.std, ch.fit.as_ref());
        if let Some(n) = narrowed.filter(|_| centre) {
            (ch.rate, ch.std, ch.fit) = (n.rate, n.std, Some(n.fit));
        }
        out.signal_rate[c] = ch.rate;
        out.std[c] = ch.std;
        out.valid_frames[c] = ch.valid;
        out.patch_spread[c] = ch.spread;
        out.flags |= ch.flags;
        out.inputs.dark_std[c] = ch.dark_std;
        out.inputs.patch[c] = ch.fit;
        out.inputs.pixels.set_channel(c, ch.pixels);
        if ch.fit.is_some_and(|f| f.misfit) {
            out.flags |= flags::PATCH_MODEL;
        }
        if states.iter().any(|s| s[c] == FrameState::Clipped) {
            out.flags |= flags::CLIPPED;
        }
        if nonlinear[c] {
            out.flags |= flags::NONLINEAR;
        }
    }
    out.states = states;
    Ok(out)
}

/// The patch weights and Σ c_p².
struct Weights {
    c_p: Vec<f64>,
    sum_c2: f64,
}

/// One channel's share of `HdrMerge`.
struct Channel {
    rate: f64,
    std: f64,
    valid: usize,
    spread: f64,
    flags: u32,
    /// The dark frames' share of `std` (in it, not beside it), DN/s.
    dark_std: f64,
    fit: Option<PatchFit>,
    /// The merged per-pixel rates and their noise model, for the cells (`cells`).
    pixels: ChannelPixels,
}

/// `merge` for channel `c` (frames already checked to be of one size). `known_var(k)`: frame
/// k's per-pixel noise variance in this channel where the bracket's judgement estimated it
/// already (the same S − D and bin: `BracketJudgement::noise_var`).
fn merge_channel(
    frames: &[Exposed<'_>],
    states: &[[FrameState; 3]],
    c: usize,
    th: &MergeSettings,
    weights: &Weights,
    known_var: impl Fn(usize) -> Option<f64>,
) -> Result<Channel, MeasureError> {
    let (w, h) = frames[0].frame.dimensions(); // ok: merge checked frames is non-empty
    let state = |k: usize| states[k][c];
    let valid: Vec<usize> = (0..frames.len()).filter(|&k| state(k) == FrameState::Valid).collect();
    let mut flags = 0;
    if valid.len() < th.min_valid_frames {
        flags |= flags::FEW_FRAMES;
    }
    let n_valid = valid.len();
    let used = if !valid.is_empty() {
        valid
    } else {
        let unsaturated: Vec<usize> =
            (0..frames.len()).filter(|&k| !state(k).too_bright()).collect();
        if unsaturated.is_empty() {
            flags |= flags::SATURATED;
            let shortest = (0..frames.len()).min_by_key(|&k| frames[k].exposure_us);
            shortest.into_iter().collect()
        } else {
            flags |= flags::UNDER_NOISE;
            unsaturated
        }
    };
    let total_s: f64 = used.iter().map(|&k| exposure_s(frames[k].exposure_us)).sum();
    // Σ_k (S_kp − D_kp) per pixel; divided by Σ t_k it is the exposure-weighted rate.
    let mut net = vec![0.0f64; (w * h) as usize];
    let mut var_sum = 0.0;
    let (mut pixel_var_sum, mut dark_var_sum) = (0.0, 0.0);
    // Per pixel, Σ_k over the frames: the signal-independent part of v (read noise of the
    // frame and of its dark), the per-pixel dark's part, and the subtracted levels' variance.
    let (mut floor_sum, mut pixel_dark_sum, mut level_sum) = (0.0, 0.0, 0.0);
    let mut values = Vec::with_capacity(net.len());
    for &k in &used {
        let f = &frames[k];
        let per_pixel = f.dark.matches(w, h);
        f.dark.net_into(f.frame, c, &mut values);
        for (acc, v) in net.iter_mut().zip(&values) {
            *acc += v;
        }
        let v = known_var(k)
            .or_else(|| pixel_noise_var_of(w, h, th.noise_bin_px, &values))
            .ok_or(MeasureError::RoiTooSmall { width: w, height: h })?;
        // The dark as subtracted: per pixel, its noise (read noise²/frames) is inside v (the
        // second differences of S − D see it); as a level, its variance is added.
        let dark_var = if per_pixel {
            f.dark.read_noise[c].powi(2) / f.dark.frames.max(1) as f64 * weights.sum_c2
        } else {
            f.dark.level_var[c]
        };
        var_sum += v * weights.sum_c2 + if per_pixel { 0.0 } else { dark_var };
        dark_var_sum += dark_var;
        pixel_var_sum += v;
        let read = f.dark.read_noise[c].powi(2);
        if per_pixel {
            let dark_px = read / f.dark.frames.max(1) as f64;
            floor_sum += (read + dark_px).min(v);
            pixel_dark_sum += dark_px.min(v);
        } else {
            floor_sum += read.min(v);
            level_sum += dark_var;
        }
    }
    let rates: Vec<f64> = net.iter().map(|v| v / total_s).collect();
    let spread = sample_var(&rates).sqrt();
    let fit = patch_fit(w, h, &rates, pixel_var_sum / (total_s * total_s), &weights.c_p);
    let t2 = total_s * total_s;
    let rate = net.iter().zip(&weights.c_p).map(|(v, c)| v * c).sum::<f64>() / total_s;
    let pixels = ChannelPixels {
        rate: rates,
        var: pixel_var_sum / t2,
        floor: floor_sum / t2,
        dark_var: pixel_dark_sum / t2,
        level_var: level_sum / t2,
    };
    Ok(Channel {
        rate,
        std: var_sum.sqrt() / total_s,
        valid: n_valid,
        spread,
        flags,
        dark_std: dark_var_sum.min(var_sum).sqrt() / total_s,
        fit,
        pixels,
    })
}

/// Exposure in seconds.
pub fn exposure_s(exposure_us: u32) -> f64 {
    f64::from(exposure_us) * 1e-6
}
