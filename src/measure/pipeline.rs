//! The order of a bracket's frames on a camera with overlapped exposure: which frames to start
//! before any is read (the previous pose's bracket as the guess), which of the frames at hand
//! the bracket search takes, and when the last frame in flight need not be read before the rig
//! moves on. Pure logic, shared by the engine (`driver`) and the plan's forecast; the search
//! itself is `bracket`'s, the camera's timing `FrameClock`'s. A bracket is always the one the
//! search takes frame by frame: frames guessed and not asked for are dropped.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use super::bracket::BracketSearch;
use super::hdr::{FrameState, Judgement};

/// A frame predicted from a neighbour must clear the ladder step by this factor (headroom or
/// floor margin) for its state to count as known: the brightest pixel's and the mean's noise
/// stay well inside it (for the default sensor ~1 % at the top of the range). The sensor is
/// linear, so headroom and margin scale with the exposure.
pub const PREDICTION_MARGIN: f64 = 1.1;

/// What the bracket does next.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Next {
    /// Start these rungs' frames, in this order, before reading any.
    Start(Vec<usize>),
    /// Read the oldest frame in flight (this rung) and [`Walk::record`] it.
    Read(usize),
    /// The last frame in flight (this rung) completes the bracket whatever it shows within
    /// what its neighbours predict: once its shutter closes the rig may move; read it then.
    Last(usize),
    /// The search wants nothing more.
    Done,
}

/// One bracket's frames: those the search took, those read but not (yet) asked for, those in
/// flight; and the guess of which rungs it will want.
#[derive(Clone, Debug)]
pub struct Walk {
    ladder: Vec<u32>,
    search: BracketSearch,
    /// Judgements of the frames the search took (the search's own).
    taken: BTreeMap<usize, Judgement>,
    /// Read frames the search has not asked for.
    spare: BTreeMap<usize, Judgement>,
    /// Started, not read, in the order started.
    in_flight: VecDeque<usize>,
    /// The guessed rungs, used once (the first start that asks for one of them).
    guess: BTreeSet<usize>,
    /// The last frame may be left reading out ([`Next::Last`]).
    overlap: bool,
}

impl Walk {
    /// A walk of `search` over `ladder`. `guess`: exposures (µs) the bracket is expected to
    /// take (on a camera that overlaps exposures; [`worth_guessing`]), started together with
    /// the first frame when they include it. `overlap`: the last frame may read out while the
    /// rig moves on.
    pub fn new(ladder: Vec<u32>, search: BracketSearch, guess: &[u32], overlap: bool) -> Self {
        let guess = guess.iter().filter_map(|t| ladder.iter().position(|l| l == t)).collect();
        Walk {
            ladder,
            search,
            taken: BTreeMap::new(),
            spare: BTreeMap::new(),
            in_flight: VecDeque::new(),
            guess,
            overlap,
        }
    }

    /// The search, with the frames it took.
    pub fn search(&self) -> &BracketSearch {
        &self.search
    }

    /// Rungs the search took, ascending.
    pub fn taken(&self) -> impl Iterator<Item = usize> + '_ {
        self.taken.keys().copied()
    }

    /// Replaces the judgement of a frame the search took (re-judged with measured darks).
    pub fn rejudge(&mut self, rung: usize, j: Judgement) {
        if let Some(taken) = self.taken.get_mut(&rung) {
            *taken = j;
            self.search.record(rung, j);
        }
    }

    /// The next step.
    pub fn step(&mut self) -> Next {
        if let Some(&first) = self.in_flight.front() {
            if self.in_flight.len() == 1 && self.overlap && self.completes_with(first) {
                self.in_flight.clear();
                return Next::Last(first);
            }
            return Next::Read(first);
        }
        advance(&mut self.search, &mut self.taken, &mut self.spare);
        let Some(want) = self.search.next_rung() else {
            return Next::Done;
        };
        let mut start = vec![want];
        if self.guess.contains(&want) {
            // The search grows the bracket a rung at a time from `want`: a guessed rung next
            // to it is asked for far more often than one further off (capture bench, 1,000
            // poses: 97 % of the rungs next to it, 0 of 24 two rungs above).
            start = std::mem::take(&mut self.guess)
                .into_iter()
                .filter(|r| r.abs_diff(want) <= 1)
                .filter(|r| !self.taken.contains_key(r) && !self.spare.contains_key(r))
                .collect();
        }
        self.in_flight.extend(start.iter().copied());
        Next::Start(start)
    }

    /// A frame read ([`Next::Read`], or the frame of [`Next::Last`]) and its judgement.
    pub fn record(&mut self, rung: usize, j: Judgement) {
        self.in_flight.retain(|&r| r != rung);
        self.spare.insert(rung, j);
    }

    /// Takes the frames at hand the search asks for; true when it then wants nothing more.
    pub fn settle(&mut self) -> bool {
        advance(&mut self.search, &mut self.taken, &mut self.spare);
        self.search.next_rung().is_none()
    }

    /// Whether the bracket completes with the frames read and `last` (in flight) as its read
    /// neighbours predict it, within the margin: the search, given that and the frames at
    /// hand, wants nothing more.
    fn completes_with(&self, last: usize) -> bool {
        let (mut search, mut taken, mut spare) =
            (self.search.clone(), self.taken.clone(), self.spare.clone());
        advance(&mut search, &mut taken, &mut spare);
        match search.next_rung() {
            None => return true,
            Some(r) if r != last => return false,
            Some(_) => {}
        }
        let read: BTreeMap<usize, Judgement> =
            taken.iter().chain(&spare).map(|(&r, &j)| (r, j)).collect();
        let Some(outcomes) = outcomes(&read, &self.ladder, last) else {
            return false;
        };
        // The search compares a valid frame's headroom with the step above and its floor
        // margin with the step below: the bracket must complete for the predicted values
        // anywhere within the margin, not only for the values themselves.
        let m = PREDICTION_MARGIN;
        let within = [(1.0, 1.0), (m, 1.0), (1.0 / m, 1.0), (1.0, m), (1.0, 1.0 / m)];
        outcomes.into_iter().all(|j| {
            within.iter().all(|&(h, f)| {
                let j = Judgement {
                    headroom: j.headroom.map(|x| x * h),
                    floor_margin: j.floor_margin.map(|x| x * f),
                    ..j
                };
                let (mut s, mut t, mut sp) = (search.clone(), taken.clone(), spare.clone());
                s.record(last, j);
                t.insert(last, j);
                advance(&mut s, &mut t, &mut sp);
                s.next_rung().is_none()
            })
        })
    }
}

/// Feeds the search the frames at hand it asks for, one by one.
fn advance(
    search: &mut BracketSearch,
    taken: &mut BTreeMap<usize, Judgement>,
    spare: &mut BTreeMap<usize, Judgement>,
) {
    while let Some(r) = search.next_rung() {
        let Some(j) = spare.remove(&r) else { break };
        search.record(r, j);
        taken.insert(r, j);
    }
}

/// The judgement `rung` will get, predicted from the nearest read frame below it (through the
/// headroom: saturation) and above it (through the floor margin: the noise floor), each
/// state known only when the step clears [`PREDICTION_MARGIN`]. `None` without neighbours or
/// where a channel could go either way.
fn outcomes(
    read: &BTreeMap<usize, Judgement>,
    ladder: &[u32],
    rung: usize,
) -> Option<Vec<Judgement>> {
    let below = read.range(..rung).next_back();
    let above = read.range(rung + 1..).next();
    if below.is_none() && above.is_none() {
        return None;
    }
    let step = |a: usize, b: usize| f64::from(ladder[a]) / f64::from(ladder[b].max(1));
    let mut per_channel: Vec<Vec<(FrameState, f64, f64)>> = Vec::with_capacity(3);
    for c in 0..3 {
        // Headroom and floor margin of `rung`, scaled from the nearest neighbour.
        let (headroom, floor) = match (below, above) {
            (Some((&b, jb)), _) => {
                (jb.headroom[c] / step(rung, b), jb.floor_margin[c] * step(rung, b))
            }
            (None, Some((&a, ja))) => {
                (ja.headroom[c] * step(a, rung), ja.floor_margin[c] / step(a, rung))
            }
            (None, None) => unreachable!("checked above"),
        };
        let mut bright = true;
        let mut dim = true;
        let mut valid = true;
        if let Some((&b, jb)) = below {
            let k = step(rung, b);
            let s = jb.states[c];
            if s.too_bright() || jb.headroom[c] * PREDICTION_MARGIN < k {
                valid = false;
                dim = false;
            } else if jb.headroom[c] >= PREDICTION_MARGIN * k {
                bright = false;
            }
            if s != FrameState::UnderNoise {
                dim = false;
            }
        }
        if let Some((&a, ja)) = above {
            let k = step(a, rung);
            let s = ja.states[c];
            if s == FrameState::UnderNoise || ja.floor_margin[c] * PREDICTION_MARGIN < k {
                valid = false;
                bright = false;
            } else if ja.floor_margin[c] >= PREDICTION_MARGIN * k {
                dim = false;
            }
            if !s.too_bright() {
                bright = false;
            }
        }
        let mut states = Vec::new();
        if valid {
            states.push((FrameState::Valid, headroom.max(1.0), floor.max(1.0)));
        }
        if bright {
            states.push((FrameState::Saturated, headroom.min(1.0), floor));
        }
        if dim {
            states.push((FrameState::UnderNoise, headroom, floor.min(1.0)));
        }
        // Every state the channel can take within the margin (a channel near a threshold has
        // two); the bracket is left reading out only when it completes in every one of them,
        // since one that turns out to want more must be measured again (a move back), far
        // dearer than a readout.
        if states.is_empty() {
            return None;
        }
        per_channel.push(states);
    }
    let mut all = Vec::new();
    for r in &per_channel[0] {
        for g in &per_channel[1] {
            for b in &per_channel[2] {
                all.push(Judgement {
                    states: [r.0, g.0, b.0],
                    headroom: [r.1, g.1, b.1],
                    floor_margin: [r.2, g.2, b.2],
                });
            }
        }
    }
    Some(all)
}

/// The guessed exposures (µs) worth starting before the first frame is read, on a camera of
/// `readout_s` per frame: a right guess saves at most one readout, a wrong one costs its
/// exposure, so with the previous pose's bracket right about nine times in ten (the forecast
/// on a fine grid) a frame is worth guessing up to nine readouts long.
pub fn worth_guessing(guess: &[u32], readout_s: f64) -> Vec<u32> {
    let most_us = 9.0 * readout_s * 1e6;
    guess.iter().copied().filter(|&t| f64::from(t) <= most_us).collect()
}

/// A camera's frame timing as the controller models it (the plan's forecast): one exposure at
/// a time; with overlapped exposure a frame exposes while the previous one reads out and
/// closes no earlier than that readout ends, without it it starts once the previous one is
/// read out; readout `readout_s` after the shutter closes. Seconds from the bracket's start.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameClock {
    pub readout_s: f64,
    pub overlapped: bool,
    /// The controller's time: when it can act next.
    pub now_s: f64,
    shutter_free_s: f64,
    readout_free_s: f64,
}

impl FrameClock {
    pub fn new(readout_s: f64, overlapped: bool) -> Self {
        FrameClock { readout_s, overlapped, ..Self::default() }
    }

    /// Starts a frame of `t_s` now; returns when its shutter closes and when it is read out.
    pub fn start(&mut self, t_s: f64) -> (f64, f64) {
        let open = if self.overlapped {
            self.now_s.max(self.shutter_free_s).max(self.readout_free_s - t_s)
        } else {
            self.now_s.max(self.readout_free_s)
        };
        self.shutter_free_s = open + t_s;
        self.readout_free_s = open + t_s + self.readout_s;
        (self.shutter_free_s, self.readout_free_s)
    }

    /// The controller waits until `t`.
    pub fn wait_until(&mut self, t: f64) {
        self.now_s = self.now_s.max(t);
    }
}

#[cfg(test)]
mod tests {
    use super::FrameState::{Saturated as S, UnderNoise as U, Valid as V};
    use super::*;

    fn ladder(n: usize) -> Vec<u32> {
        (0..n as u32).map(|j| 10 * 4u32.pow(j)).collect()
    }

    fn j(states: [FrameState; 3], headroom: f64, floor: f64) -> Judgement {
        Judgement { states, headroom: [headroom; 3], floor_margin: [floor; 3] }
    }

    /// Runs a walk against a scene (the judgement at every rung); the rungs started in order,
    /// and whether it ended on a `Last`.
    fn run(scene: &[Judgement], start: usize, guess: &[u32], batch: bool) -> (Vec<usize>, bool) {
        let l = ladder(scene.len());
        let guess = if batch { guess } else { &[] };
        let mut w = Walk::new(l.clone(), BracketSearch::new(l, start, 2, 8), guess, true);
        let mut started = Vec::new();
        loop {
            match w.step() {
                Next::Start(rs) => started.extend(rs),
                Next::Read(r) => w.record(r, scene[r]),
                Next::Last(_) => return (started, true),
                Next::Done => return (started, false),
            }
        }
    }

    #[test]
    fn a_right_guess_starts_the_whole_bracket_at_once_and_leaves_the_last_frame_reading() {
        // Rungs 1..=3 valid; rung 2 has headroom for ×4 (so the search goes up from it) and
        // rung 3 does not.
        let scene = [
            j([U; 3], 1e3, 0.5),
            j([V; 3], 40.0, 3.0),
            j([V; 3], 10.0, 12.0),
            j([V; 3], 2.0, 48.0),
            j([S; 3], 0.5, 192.0),
        ];
        // Without a guess: 2, then 3 (predicted valid from 2: the last one).
        assert_eq!(run(&scene, 2, &[], true), (vec![2, 3], true));
        // Guessing {2, 3}: both started before either is read.
        let l = ladder(5);
        assert_eq!(run(&scene, 2, &[l[2], l[3]], true), (vec![2, 3], true));
        // A guess on a camera that cannot overlap exposures is ignored.
        assert_eq!(run(&scene, 2, &[l[2], l[3]], false), (vec![2, 3], true));
        // A wrong guess costs frames, never the bracket: rung 1 is dropped.
        assert_eq!(run(&scene, 2, &[l[1], l[2]], true), (vec![1, 2, 3], true));
    }

    #[test]
    fn the_last_frame_is_read_first_when_its_outcome_matters_and_cannot_be_predicted() {
        // Rung 2's headroom 4.2 < 1.1 × 4: rung 3 may saturate, and then the search would want
        // rung 1, which is not at hand.
        let scene = [
            j([U; 3], 1e3, 0.5),
            j([V; 3], 16.8, 3.0),
            j([V; 3], 4.2, 12.0),
            j([S; 3], 1.05, 48.0),
        ];
        let mut rungs = run(&scene, 2, &[], true).0;
        rungs.sort();
        assert_eq!(rungs, [1, 2, 3]);
    }

    #[test]
    fn a_last_frame_near_a_threshold_reads_out_under_the_move_when_either_state_completes() {
        // Red at rung 1 has headroom 4.0 for the ×4 step (within the margin: rung 2's red may
        // saturate or not); green and blue have room. Either way the bracket completes with
        // the guessed rung 0 at hand, so rung 2 need not be read before the rig moves on.
        let j3 = |states, headroom: [f64; 3], floor: [f64; 3]| Judgement {
            states,
            headroom,
            floor_margin: floor,
        };
        let l = ladder(4);
        for red_at_2 in [S, V] {
            let scene = [
                j3([V; 3], [64.0, 320.0, 320.0], [3.0; 3]),
                j3([V; 3], [4.0, 20.0, 20.0], [12.0; 3]),
                j3([red_at_2, V, V], [1.0, 5.0, 5.0], [48.0; 3]),
                j3([S; 3], [0.25, 1.2, 1.2], [192.0; 3]),
            ];
            let (started, last) = run(&scene, 1, &[l[0], l[1], l[2]], true);
            assert_eq!((started, last), (vec![0, 1, 2], true), "red at rung 2: {red_at_2:?}");
        }
    }

    #[test]
    fn the_frame_clock_overlaps_exposures_with_readouts() {
        let mut c = FrameClock::new(0.02, true);
        assert_eq!(c.start(0.01), (0.01, 0.03));
        // The next closes no earlier than the readout before it ends.
        assert_eq!(c.start(0.005), (0.03, 0.05));
        let (closed, _) = c.start(0.04);
        assert!((closed - 0.07).abs() < 1e-12);
        let mut c = FrameClock::new(0.02, false);
        c.start(0.01);
        assert_eq!(c.start(0.01), (0.04, 0.06));
    }
}
