//! Automatic exposure choice: a pure state machine that walks the exposure ladder from a start
//! rung, one rung at a time, until every channel has enough valid frames or no rung can help
//! (bounds reached, frame budget spent). It never sees pixels: the driver feeds it each frame's
//! per-channel `FrameState` (from `hdr::classify`).

use std::collections::BTreeMap;

use super::hdr::{FrameState, Judgement};

/// Which way the bracket grows next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dir {
    Up,
    Down,
}

/// The search over the rungs of an exposure ladder.
///
/// Rules, per channel that still has fewer than `min_valid` valid frames: with valid frames, grow
/// upwards while the longest captured exposure is valid and its brightest pixel would not
/// saturate at the next rung (longer exposures have better signal-to-noise; the sensor is
/// linear, so the headroom predicts it), else downwards while the shortest is valid and its mean
/// would stay above the noise floor at the rung below; without valid frames, go down
/// from a saturated (or clipped, or nonlinear) shortest exposure or up from an under-noise
/// longest one. Channels wanting
/// opposite directions are served by majority, ties going up. The captured rungs always form one
/// contiguous run, so the search ends after at most `rungs` or `max_frames` frames — a black
/// pose ends at the longest exposure, a blinding one at the shortest.
#[derive(Clone, Debug)]
pub struct BracketSearch {
    ladder: Vec<u32>,
    start: usize,
    min_valid: usize,
    max_frames: usize,
    judged: BTreeMap<usize, Judgement>,
}

impl BracketSearch {
    /// A search over `ladder` (exposures in µs, ascending) starting at rung `start` (clamped).
    pub fn new(ladder: Vec<u32>, start: usize, min_valid: usize, max_frames: usize) -> Self {
        let start = start.min(ladder.len().saturating_sub(1));
        Self { ladder, start, min_valid, max_frames, judged: BTreeMap::new() }
    }

    /// Records (or, after re-judging with a measured dark, replaces) a rung's judgement.
    pub fn record(&mut self, rung: usize, judgement: Judgement) {
        self.judged.insert(rung, judgement);
    }

    /// Captured rungs, ascending.
    pub fn rungs(&self) -> impl Iterator<Item = usize> + '_ {
        self.judged.keys().copied()
    }

    /// Valid frames per channel so far.
    pub fn valid_counts(&self) -> [usize; 3] {
        std::array::from_fn(|c| {
            self.judged.values().filter(|j| j.states[c] == FrameState::Valid).count()
        })
    }

    /// Exposure ratio between rung `r + 1` and rung `r`.
    fn ratio(&self, r: usize) -> f64 {
        f64::from(self.ladder[r + 1]) / f64::from(self.ladder[r].max(1))
    }

    /// The next rung to capture, or `None` when the bracket is complete or cannot improve.
    pub fn next_rung(&self) -> Option<usize> {
        if self.ladder.is_empty() || self.judged.len() >= self.max_frames {
            return None;
        }
        let (Some((&lo, lo_j)), Some((&hi, hi_j))) =
            (self.judged.first_key_value(), self.judged.last_key_value())
        else {
            return Some(self.start);
        };
        let (lo_s, hi_s) = (lo_j.states, hi_j.states);
        let counts = self.valid_counts();
        let can_up = hi + 1 < self.ladder.len();
        let can_down = lo > 0;
        let (mut up, mut down) = (0, 0);
        for c in 0..3 {
            if counts[c] >= self.min_valid {
                continue;
            }
            let want = if counts[c] > 0 {
                if hi_s[c] == FrameState::Valid && can_up && self.ratio(hi) < hi_j.headroom[c] {
                    Some(Dir::Up)
                } else if lo_s[c] == FrameState::Valid
                    && can_down
                    && self.ratio(lo - 1) <= lo_j.floor_margin[c]
                {
                    Some(Dir::Down)
                } else {
                    None
                }
            } else if lo_s[c].too_bright() && can_down {
                Some(Dir::Down)
            } else if hi_s[c] == FrameState::UnderNoise && can_up {
                Some(Dir::Up)
            } else {
                None
            };
            match want {
                Some(Dir::Up) => up += 1,
                Some(Dir::Down) => down += 1,
                None => {}
            }
        }
        if up == 0 && down == 0 {
            None
        } else if up >= down {
            Some(hi + 1)
        } else {
            Some(lo - 1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::FrameState::{Saturated as S, UnderNoise as U, Valid as V};
    use super::*;

    fn ladder(n: usize) -> Vec<u32> {
        (0..n as u32).map(|j| 10 * 4u32.pow(j)).collect()
    }

    /// Judgement without predictions (infinite headroom and margin).
    fn blind(states: [FrameState; 3]) -> Judgement {
        Judgement { states, headroom: [f64::INFINITY; 3], floor_margin: [f64::INFINITY; 3] }
    }

    /// Runs a search against a "scene" (the judgement at every rung); returns the rungs taken.
    fn run_judged(
        scene: &[Judgement],
        start: usize,
        min_valid: usize,
        max_frames: usize,
    ) -> Vec<usize> {
        let mut s = BracketSearch::new(ladder(scene.len()), start, min_valid, max_frames);
        let mut taken = Vec::new();
        while let Some(r) = s.next_rung() {
            assert!(!taken.contains(&r), "rung {r} taken twice");
            taken.push(r);
            s.record(r, scene[r]);
        }
        taken
    }

    fn run(
        scene: &[[FrameState; 3]],
        start: usize,
        min_valid: usize,
        max_frames: usize,
    ) -> Vec<usize> {
        let judged: Vec<Judgement> = scene.iter().map(|&s| blind(s)).collect();
        run_judged(&judged, start, min_valid, max_frames)
    }

    #[test]
    fn takes_longer_exposures_first() {
        // Rungs 2..=4 valid in every channel.
        let scene = [[U; 3], [U; 3], [V; 3], [V; 3], [V; 3], [S; 3], [S; 3]];
        assert_eq!(run(&scene, 2, 2, 8), [2, 3]);
        // Without a prediction it must try the saturated rung above to learn it.
        assert_eq!(run(&scene, 4, 2, 8), [4, 5, 3]);
        assert_eq!(run(&scene, 0, 2, 8), [0, 1, 2, 3]);
        assert_eq!(run(&scene, 6, 2, 8), [6, 5, 4, 3]);
        assert_eq!(run(&scene, 2, 3, 8), [2, 3, 4]);
    }

    #[test]
    fn predictions_skip_rungs_that_would_fail() {
        // Rung 4's brightest pixel would saturate at ×4 (headroom 3): go down at once.
        let mut scene: Vec<Judgement> =
            [[U; 3], [U; 3], [V; 3], [V; 3], [V; 3], [S; 3]].map(blind).to_vec();
        scene[4].headroom = [3.0; 3];
        assert_eq!(run_judged(&scene, 4, 2, 8), [4, 3]);
        // Headroom exactly the step still saturates (≥ threshold): also down.
        scene[4].headroom = [4.0; 3];
        assert_eq!(run_judged(&scene, 4, 2, 8), [4, 3]);
        // Rung 2's mean is only 2× the floor: a ×4 shorter exposure would be under it, and the
        // rung above would saturate: one valid frame is all there is.
        let mut scene: Vec<Judgement> = [[U; 3], [V; 3], [S; 3]].map(blind).to_vec();
        scene[1].headroom = [2.0; 3];
        scene[1].floor_margin = [2.0; 3];
        assert_eq!(run_judged(&scene, 1, 2, 8), [1]);
    }

    #[test]
    fn spans_channels_of_different_brightness() {
        // Red saturates early, blue needs long exposures: the bracket covers both.
        let scene = [[U, U, U], [V, U, U], [V, V, U], [S, V, V], [S, S, V], [S, S, S]];
        let taken = run(&scene, 2, 2, 8);
        assert_eq!(taken, [2, 3, 4, 1]);
    }

    #[test]
    fn black_and_blinding_poses_end_at_the_bounds() {
        assert_eq!(run(&[[U; 3]; 5], 1, 2, 8), [1, 2, 3, 4]);
        assert_eq!(run(&[[S; 3]; 5], 3, 2, 8), [3, 2, 1, 0]);
        // The frame budget ends it first.
        assert_eq!(run(&[[U; 3]; 10], 0, 2, 3), [0, 1, 2]);
        // A window of one rung: one valid frame, then nothing helps.
        assert_eq!(run(&[[U; 3], [V; 3], [S; 3]], 1, 2, 8), [1, 2, 0]);
        assert_eq!(run(&[], 0, 2, 8), Vec::<usize>::new());
    }
}
