//! What the frames themselves say about the camera, whatever the config claims (DESIGN.md §5):
//! clipping found as a pile-up of pixels at one value near the top of a frame, and a bracket's
//! linearity (its frames' exposure-normalized rates must agree within their noise), and the
//! bracket judged as a whole, once per frame set (`judge_bracket`). Owns those two tests;
//! judging against the configured full scale and merging are `hdr`'s.

use super::dark::DarkFrame;
use super::hdr::{exposure_s, judge, Exposed, FrameState, Judgement, MergeSettings};
use super::noise::{pixel_noise_var_of, sum};
use crate::camera::Frame;

/// Fewest pixels a pile-up must hold (and at least 1/128 of the region of interest).
pub const MIN_PILE_PX: usize = 16;

/// A pile must hold this many times more pixels than the equally wide band just below it.
pub const PILE_RATIO: usize = 8;

/// A pile must sit this many read-noise σ (at least 1 DN each) above the dark level: a frame
/// this dim piles up around its dark level by nature.
pub const PILE_MIN_SIGNAL_SIGMA: f64 = 64.0;

/// Frames whose rates differ by more than this many standard errors are not linear.
pub const LINEARITY_Z: f64 = 6.0;

/// The value channel `c` of `frame` piles up at, if it does: clipped pixels all read the same
/// value (plus the read noise added after the clip), where unclipped pixels would be spread by
/// their shot noise and the patch's geometry.
///
/// Rule, with σ the dark's read noise and b = max(1, ⌈3σ⌉) DN the spread a clipped value keeps:
/// v* is the most frequent value within 2b of the channel's maximum; the pile is the pixels
/// within b of v*, the band below the 2b + 1 values under the pile. A pile-up is a pile of at
/// least `MIN_PILE_PX` pixels (and 1/128 of the frame), `PILE_RATIO` times fuller than the band
/// below plus one, at least `PILE_MIN_SIGNAL_SIGMA`·max(σ, 1 DN) above the dark level. A smooth
/// unclipped image fails the ratio (its level sets widen below a maximum); a perfectly uniform
/// bright frame without any noise passes it and cannot be told from a clipped one.
pub fn pile_up(frame: &Frame, c: usize, dark: &DarkFrame) -> Option<u16> {
    pile_up_below(frame, c, dark, frame.pixels().map(|p| p.0[c]).max()?)
}

/// [`pile_up`] of a frame whose channel `c` is known to peak at `max`.
pub(crate) fn pile_up_below(frame: &Frame, c: usize, dark: &DarkFrame, max: u16) -> Option<u16> {
    let sigma = dark.read_noise[c];
    let b = (3.0 * sigma).ceil().clamp(1.0, 1000.0) as u32;
    let min_signal = PILE_MIN_SIGNAL_SIGMA * sigma.max(1.0);
    if f64::from(max) - dark.level[c] < min_signal {
        return None;
    }
    // counts[i]: pixels at value max − i, for i in 0 ..= 5b + 1 (every band the rule needs).
    let span = 5 * b + 2;
    let mut counts = vec![0usize; span as usize];
    for px in frame.as_raw().chunks_exact(3) {
        let below = u32::from(max.saturating_sub(px[c]));
        if below < span {
            counts[below as usize] += 1;
        }
    }
    let peak = (0..=2 * b).min_by_key(|&i| (std::cmp::Reverse(counts[i as usize]), i))?;
    let sum = |from: u32, to: u32| -> usize {
        (from..=to.min(span - 1)).map(|i| counts[i as usize]).sum()
    };
    let pile = sum(peak.saturating_sub(b), peak + b);
    let band = sum(peak + b + 1, peak + 3 * b + 1);
    let pixels = (frame.width() as usize) * (frame.height() as usize);
    let value = max - peak as u16;
    let big = pile >= MIN_PILE_PX.max(pixels / 128) && pile >= PILE_RATIO * (band + 1);
    (big && f64::from(value) - dark.level[c] >= min_signal).then_some(value)
}

/// A bracket judged as a whole: each frame's `hdr::judge` against its dark, then the
/// bracket's linearity ([`check_linearity`]). The driver's re-judgement and `hdr::merge` both
/// need it; computed once for a set of frames and darks ([`judge_bracket`]), it serves both
/// (`hdr::merge_judged`).
#[derive(Clone, Debug, PartialEq)]
pub struct BracketJudgement {
    /// Each frame's judgement, in input order, as `judge` gives it (before the linearity check).
    pub judgements: Vec<Judgement>,
    /// Per-channel state of every frame after the linearity check, in input order.
    pub states: Vec<[FrameState; 3]>,
    /// Per channel, whether the linearity check demoted a frame.
    pub nonlinear: [bool; 3],
    /// Per frame and channel, the per-pixel noise variance of S − D (its own dark,
    /// `noise::pixel_noise_var_of` with `noise_bin_px`) where the linearity check estimated
    /// it, for the merge to reuse; `None` where it did not.
    pub noise_var: Vec<[Option<f64>; 3]>,
}

/// Judges every frame of `frames` with its own dark (`hdr::judge`), then the bracket's
/// linearity with `th.noise_bin_px` ([`check_linearity`]).
pub fn judge_bracket(frames: &[Exposed<'_>], th: &MergeSettings) -> BracketJudgement {
    let judgements: Vec<Judgement> = frames.iter().map(|e| judge(e.frame, e.dark, th)).collect();
    let mut states: Vec<[FrameState; 3]> = judgements.iter().map(|j| j.states).collect();
    let mut noise_var = vec![[None; 3]; frames.len()];
    let nonlinear = linearity(frames, &mut states, th.noise_bin_px, &mut noise_var);
    BracketJudgement { judgements, states, nonlinear, noise_var }
}

/// A [`BracketJudgement`] with what it was judged on: each frame's key (the driver's rung) and
/// dark. [`JudgedOn::for_frames`] gives it back only for the same frames and the same darks.
#[derive(Clone, Debug)]
pub struct JudgedOn {
    on: Vec<(usize, DarkKey)>,
    judgement: BracketJudgement,
}

impl JudgedOn {
    /// `judgement` of `frames` (`judge_bracket`), the frames known by `keys` (one each).
    pub fn new(keys: &[usize], frames: &[Exposed<'_>], judgement: BracketJudgement) -> Self {
        JudgedOn { on: Self::key(keys, frames), judgement }
    }

    /// The judgement, if `frames` (known by `keys`) are the frames it was made of, each with
    /// the same dark.
    pub fn for_frames(&self, keys: &[usize], frames: &[Exposed<'_>]) -> Option<&BracketJudgement> {
        let same = keys.len() == frames.len() && self.on == Self::key(keys, frames);
        same.then_some(&self.judgement)
    }

    fn key(keys: &[usize], frames: &[Exposed<'_>]) -> Vec<(usize, DarkKey)> {
        keys.iter().zip(frames).map(|(&k, e)| (k, DarkKey::of(e.dark))).collect()
    }
}

/// Which dark a frame was judged with: a measured one by its exposure and when it was taken
/// (a `DarkCache` holds one per exposure), a level-only estimate by its numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
struct DarkKey {
    exposure_us: u32,
    frames: usize,
    taken_at: Option<tokio::time::Instant>,
    level: [u64; 3],
    read_noise: [u64; 3],
}

impl DarkKey {
    fn of(d: &DarkFrame) -> Self {
        DarkKey {
            exposure_us: d.exposure_us,
            frames: d.frames,
            taken_at: (d.frames > 0).then_some(d.taken_at),
            level: d.level.map(f64::to_bits),
            read_noise: d.read_noise.map(f64::to_bits),
        }
    }
}

/// One valid frame's patch-mean rate for the linearity test.
struct Rate {
    k: usize,
    rate: f64,
    var: f64,
    /// The frame's per-pixel noise variance (DN²), which `var` is made of.
    pixel_var: f64,
}

/// The bracket's linearity, channel by channel: among the frames `states` calls valid, taken
/// in order of exposure, each frame's patch-mean rate (S − D)/t must agree with the mean of the
/// shorter ones kept before it within `LINEARITY_Z` combined standard errors (each frame's from
/// its own pixel noise, `noise::pixel_noise_var` with `bin`). The first frame that does not,
/// and every longer one (further into the nonlinear or clipped range), become
/// `FrameState::Nonlinear`. Returns per channel whether any frame was demoted.
pub fn check_linearity(
    frames: &[Exposed<'_>],
    states: &mut [[FrameState; 3]],
    bin: u32,
) -> [bool; 3] {
    linearity(frames, states, bin, &mut vec![[None; 3]; frames.len()])
}

/// [`check_linearity`], keeping each frame's noise variance where it estimated one in
/// `noise_var` (by frame and channel).
fn linearity(
    frames: &[Exposed<'_>],
    states: &mut [[FrameState; 3]],
    bin: u32,
    noise_var: &mut [[Option<f64>; 3]],
) -> [bool; 3] {
    let mut demoted = [false; 3];
    for c in 0..3 {
        let mut order: Vec<usize> =
            (0..frames.len()).filter(|&k| states[k][c] == FrameState::Valid).collect();
        if order.len() < 2 {
            continue;
        }
        order.sort_by_key(|&k| frames[k].exposure_us);
        let rates: Vec<Rate> =
            order.iter().filter_map(|&k| rate_of(&frames[k], c, bin, k)).collect();
        for r in &rates {
            noise_var[r.k][c] = Some(r.pixel_var);
        }
        let (mut w_sum, mut wr_sum) = (0.0, 0.0);
        for (i, r) in rates.iter().enumerate() {
            if i > 0 && w_sum > 0.0 {
                let mean = wr_sum / w_sum;
                let z = (r.rate - mean) / (r.var + 1.0 / w_sum).sqrt();
                if z.is_nan() || z.abs() > LINEARITY_Z {
                    for later in &rates[i..] {
                        states[later.k][c] = FrameState::Nonlinear;
                    }
                    demoted[c] = true;
                    break;
                }
            }
            let w = if r.var > 0.0 { 1.0 / r.var } else { 1e300 };
            w_sum += w;
            wr_sum += w * r.rate;
        }
    }
    demoted
}

/// Patch-mean rate of channel `c` of one frame and its variance, from the frame's own noise.
fn rate_of(f: &Exposed<'_>, c: usize, bin: u32, k: usize) -> Option<Rate> {
    let (w, h) = f.frame.dimensions();
    let per_pixel = f.dark.matches(w, h);
    let mut net = Vec::with_capacity((w as usize) * (h as usize));
    f.dark.net_into(f.frame, c, &mut net);
    let n = f64::from(w) * f64::from(h);
    let total = sum(&net);
    let v = pixel_noise_var_of(w, h, bin, &net)?;
    let t = exposure_s(f.exposure_us);
    let level_var = if per_pixel { 0.0 } else { f.dark.level_var[c] };
    Some(Rate { k, rate: total / n / t, var: (v / n + level_var) / (t * t), pixel_var: v })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::noise::tests::gauss;
    use image::Rgb;
    use rand::SeedableRng;

    /// 32×32 of `level(x, y)` + N(0, σ²), clipped at `clip` before read noise 0.6 DN is added.
    fn frame(level: impl Fn(u32, u32) -> f64, shot: f64, clip: f64, seed: u64) -> Frame {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Frame::from_fn(32, 32, |x, y| {
            let s = (level(x, y) + shot * gauss(&mut rng)).min(clip) + 0.6 * gauss(&mut rng);
            Rgb([(64.0 + s).round().clamp(0.0, 65535.0) as u16; 3])
        })
    }

    fn dark() -> DarkFrame {
        DarkFrame::hint(1000, [64.0; 3], [0.66; 3])
    }

    #[test]
    fn a_clipped_patch_piles_up_and_a_bright_one_does_not() {
        // Fully clipped at 4000 DN above dark: the pile is at 4064.
        let f = frame(|_, _| 5000.0, 30.0, 4000.0, 1);
        assert_eq!(pile_up(&f, 0, &dark()), Some(4064));
        // A specular highlight clipped in the middle of a falling patch.
        let lobe = |x: u32, y: u32| {
            let r2 = (f64::from(x) - 15.5).powi(2) + (f64::from(y) - 15.5).powi(2);
            6000.0 * (-r2 / 60.0).exp()
        };
        assert_eq!(pile_up(&frame(lobe, 20.0, 4000.0, 2), 0, &dark()), Some(4064));
        // The same lobe unclipped, a flat bright patch and a smooth ramp: no pile-up.
        assert_eq!(pile_up(&frame(lobe, 20.0, 1e9, 3), 0, &dark()), None);
        assert_eq!(pile_up(&frame(|_, _| 3900.0, 28.0, 1e9, 4), 0, &dark()), None);
        let ramp = |x: u32, y: u32| 2000.0 + 40.0 * f64::from(x) + 3.0 * f64::from(y);
        assert_eq!(pile_up(&frame(ramp, 0.0, 1e9, 5), 0, &dark()), None);
        // Even without shot noise (read noise only) a ramp is not a pile.
        let ramp = |x: u32, _y: u32| 3000.0 + 2.0 * f64::from(x);
        assert_eq!(pile_up(&frame(ramp, 0.0, 1e9, 6), 0, &dark()), None);
        // A dark frame piles up at its dark level: not saturation.
        assert_eq!(pile_up(&frame(|_, _| 0.0, 0.0, 1e9, 7), 0, &dark()), None);
    }
}
