//! How the cells study scores a measured table (MERL bins from the samples, no fit) against the
//! truth: which validation poses count, how a reader fills the table's holes, and the errors
//! and coverage it reports. Building the table is `export::merl_out`'s, the RMS relative error
//! `accuracy`'s; the study's sequence is `cells`'.
//!
//! # The rule
//! - **Validation set** ([`validation_set`]): poses spread evenly and without a lattice over
//!   (θi, θo, φd) — θi, θo in [0°, `max_theta_deg`], φd in [0°, 180°], the additive sequence
//!   of Roberts' R3 (the generalized golden ratio) — kept where the rig can reach them (no plan
//!   can measure the rest). A lattice (`accuracy::validation_poses`, 5°) aliases with the
//!   lattice plans: a grid of step 5° never comes near it, one of 2.5° lands on it.
//! - **Reading the table** as a MERL reader does: trilinear between the filled bin centres of
//!   the pose's 8-bin stencil (`MeasuredTable::lookup_interpolated`). A pose with no filled bin
//!   in its stencil is a hole: the reader gets no data.
//! - **Score**: the RMS relative error of f·cos θi over the whole validation set with every
//!   hole counted as relative error 1 ([`TableScore::error`], the study's headline and what
//!   "reaches 1 %" means: a table reaches it only with ≥ 99.99 % of the set covered and the
//!   covered poses within 1 %); beside it the share of poses covered, the error on those alone,
//!   and the error with holes read from the nearest filled bin (Euclidean in MERL's bin
//!   numbers: √θh-spaced θh, θd, φd periodic over 180°) — shown, not used: on a glossy lobe the
//!   nearest filled bin is often on the peak, and the reading is off by orders of magnitude.

use glam::DVec3;
use gonio_brdf::{Brdf, MeasuredTable};

use crate::accuracy::rms_relative_error;
use crate::export::resample::space::{self, BucketGrid};
use crate::plan::Planner;
use crate::pose::Pose;
use crate::sample::Sample;

/// Roberts' R3 steps: 1/g, 1/g², 1/g³ with g the real root of x⁴ = x + 1.
const R3: [f64; 3] = [0.819_172_513_396_164_4, 0.671_043_606_703_789_2, 0.549_700_477_901_970_1];

/// `count` validation poses `planner`'s rig can reach: point k of the R3 sequence
/// frac(½ + k·R3) scaled to θi, θo ∈ [0°, max_theta_deg], φd ∈ [0°, 180°] (φi = 0), k = 0, 1,
/// … skipping unreachable poses; fewer when the rig reaches too few of the first 20·count.
pub fn validation_set(planner: &Planner, count: usize) -> Vec<Pose> {
    let max = planner.config.max_theta_deg;
    (0..20 * count)
        .map(|k| R3.map(|a| (0.5 + k as f64 * a).fract()))
        .map(|u| Pose::new(u[0] * max, 0.0, u[1] * max, u[2] * 180.0))
        .filter(|p| planner.kinematics.check(p).is_ok())
        .take(count)
        .collect()
}

/// What a table scores on a validation set (see the module's rule).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TableScore {
    /// Validation poses scored.
    pub poses: usize,
    /// Of those, the poses whose 8-bin stencil holds measured data.
    pub covered: usize,
    /// RMS relative error with every hole counted as relative error 1: the table's error.
    pub error: f64,
    /// RMS relative error on the covered poses only (NaN when none is).
    pub covered_error: f64,
    /// RMS relative error with holes read from the nearest filled bin (NaN for an empty table).
    pub filled_error: f64,
}

impl TableScore {
    /// Share of the validation poses whose stencil holds measured data.
    pub fn coverage(&self) -> f64 {
        self.covered as f64 / self.poses.max(1) as f64
    }
}

/// A measured table as a BRDF: trilinear between bin centres where the stencil has data, 0
/// where it has none (a renderer gets nothing there).
struct Interpolated<'a>(&'a MeasuredTable);

impl Brdf for Interpolated<'_> {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        self.0.lookup_interpolated(wi, wo).unwrap_or([0.0; 3])
    }
}

/// A measured table read with its holes filled: [`Interpolated`] where the stencil has data,
/// else the nearest filled bin ([`NearestBins`]).
struct Filled<'a> {
    table: &'a MeasuredTable,
    nearest: &'a NearestBins,
}

impl Brdf for Filled<'_> {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        self.table
            .lookup_interpolated(wi, wo)
            .or_else(|| self.nearest.value(self.table, wi, wo))
            .unwrap_or([0.0; 3])
    }
}

/// Scores `table` against `truth` on `poses` (the module's rule).
pub fn table_score(table: &MeasuredTable, truth: &dyn Brdf, poses: &[Pose]) -> TableScore {
    let covered: Vec<Pose> = poses
        .iter()
        .filter(|p| table.lookup_interpolated(p.wi(), p.wo()).is_some())
        .cloned()
        .collect();
    let nearest = NearestBins::of(table);
    TableScore {
        poses: poses.len(),
        covered: covered.len(),
        error: rms_relative_error(&Interpolated(table), truth, poses),
        covered_error: rms_relative_error(&Interpolated(table), truth, &covered),
        filled_error: rms_relative_error(&Filled { table, nearest: &nearest }, truth, poses),
    }
}

/// Edge of a bucket of the nearest-bin search, in bins.
const BUCKET: usize = 6;

/// The filled bins of a table, bucketed for nearest-bin queries in MERL's continuous bin
/// coordinates (`export::resample::space`).
pub struct NearestBins {
    grid: BucketGrid,
    /// Bin index of each grid point, ascending.
    bins: Vec<usize>,
}

impl NearestBins {
    /// The filled bins of `table`.
    pub fn of(table: &MeasuredTable) -> NearestBins {
        let bins: Vec<usize> =
            (0..gonio_brdf::table::BINS).filter(|&i| table.get_bin(i).is_some()).collect();
        let grid = BucketGrid::new(bins.iter().map(|&i| space::centre(i)).collect(), BUCKET);
        NearestBins { grid, bins }
    }

    /// The filled bin nearest a direction pair: its index, `None` for an empty table or
    /// ωi = −ωo. Distance: Euclidean between the pair's continuous bin coordinates (θh bin
    /// √(θh°·90), θd°, φd° folded into [0°, 180°)) and the bin's centre, φd the short way round
    /// (ties: the smaller index).
    pub fn nearest(&self, wi: DVec3, wo: DVec3) -> Option<usize> {
        let q = space::coords_of(wi, wo)?;
        self.grid.nearest(q).map(|id| self.bins[id])
    }

    /// f of the filled bin nearest the pair.
    fn value(&self, table: &MeasuredTable, wi: DVec3, wo: DVec3) -> Option<[f64; 3]> {
        table.get_bin(self.nearest(wi, wo)?)
    }
}

/// Median relative error |f − truth|/truth of the unflagged samples (per channel, pooled) at
/// their measured angles; NaN without any.
pub fn median_relative_error(samples: &[Sample], truth: &dyn Brdf) -> f64 {
    let mut e: Vec<f64> = Vec::new();
    for s in samples.iter().filter(|s| s.flags == 0) {
        let t = truth.eval(s.measured.wi(), s.measured.wo());
        for (v, t) in s.brdf.iter().zip(t) {
            if t > 0.0 {
                e.push(((v - t) / t).abs());
            }
        }
    }
    if e.is_empty() {
        return f64::NAN;
    }
    e.sort_by(f64::total_cmp);
    e[e.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_brdf::coords::{from_half_diff, to_half_diff, HalfDiff};
    use gonio_brdf::table::BINS;

    /// Squared distance, in bins, from continuous bin coordinates `q` to bin `idx`'s centre.
    fn distance2(q: [f64; 3], idx: usize) -> f64 {
        space::distance2(q, space::centre(idx))
    }

    fn pair(theta_h_deg: f64, theta_d_deg: f64, phi_d_deg: f64) -> (DVec3, DVec3) {
        from_half_diff(HalfDiff {
            theta_h: theta_h_deg.to_radians(),
            phi_h: 0.0,
            theta_d: theta_d_deg.to_radians(),
            phi_d: phi_d_deg.to_radians(),
        })
    }

    /// The validation set: as many poses as asked, all reachable, all distinct, spread over
    /// the whole range of each coordinate (each tenth of θi, θo and φd holds 5–15 % of them).
    #[test]
    fn the_validation_set_spreads_reachable_poses_over_the_whole_range() {
        let planner = Planner::new(&crate::config::RigConfig::default_rig());
        let set = validation_set(&planner, 2000);
        assert_eq!(set.len(), 2000);
        assert!(set.iter().all(|p| planner.kinematics.check(p).is_ok()));
        let mut keys: Vec<_> = set
            .iter()
            .map(|p| [p.theta_i_deg, p.theta_o_deg, p.phi_o_deg].map(f64::to_bits))
            .collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), set.len());
        let max = planner.config.max_theta_deg;
        for (name, range, of) in [
            ("θi", max, (|p: &Pose| p.theta_i_deg) as fn(&Pose) -> f64),
            ("θo", max, |p: &Pose| p.theta_o_deg),
            ("φd", 180.0, |p: &Pose| p.phi_o_deg),
        ] {
            let mut tenths = [0usize; 10];
            for p in &set {
                tenths[((of(p) / range * 10.0) as usize).min(9)] += 1;
            }
            assert!(tenths.iter().all(|&n| (100..=300).contains(&n)), "{name}: {tenths:?}");
        }
    }

    /// The nearest-bin search against a scan of every filled bin, on sparse random tables.
    #[test]
    fn the_nearest_filled_bin_is_the_one_a_full_scan_finds() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for filled in [1usize, 7, 300] {
            let mut table = MeasuredTable::empty();
            let bins: Vec<usize> = (0..filled).map(|_| (next() % BINS as u64) as usize).collect();
            for &b in &bins {
                table.set_bin(b, [1.0; 3]).unwrap();
            }
            let nb = NearestBins::of(&table);
            for _ in 0..200 {
                let mut u = |n: u64| (next() % (n * 1000)) as f64 / 1000.0;
                let (th, td, pd) = (u(89) * u(89) / 89.0, u(89), u(359));
                let (wi, wo) = pair(th, td, pd);
                let hd = to_half_diff(wi, wo).unwrap();
                let q = [
                    (hd.theta_h.to_degrees() * 90.0).sqrt().min(89.999_999),
                    hd.theta_d.to_degrees().min(89.999_999),
                    hd.phi_d.rem_euclid(std::f64::consts::PI).to_degrees().min(179.999_999),
                ];
                let scan = bins
                    .iter()
                    .map(|&b| (distance2(q, b), b))
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                    .unwrap();
                let got = nb.nearest(wi, wo).unwrap();
                assert_eq!(distance2(q, got), scan.0, "{filled} bins, query {q:?}");
            }
        }
        assert_eq!(NearestBins::of(&MeasuredTable::empty()).nearest(DVec3::Z, DVec3::Z), None);
    }

    /// φd wraps: a bin at φd 179.5° is 1 bin from a pair at φd 0.5°, nearer than one 3 bins
    /// away on the same side.
    #[test]
    fn the_nearest_bin_wraps_round_in_phi_d() {
        let mut table = MeasuredTable::empty();
        let far = MeasuredTable::bin_index(0.3, 0.5, 3.5f64.to_radians());
        let wrap = MeasuredTable::bin_index(0.3, 0.5, 179.5f64.to_radians());
        table.set_bin(far, [1.0; 3]).unwrap();
        table.set_bin(wrap, [2.0; 3]).unwrap();
        let (wi, wo) = pair(0.3f64.to_degrees(), 0.5f64.to_degrees(), 0.5);
        assert_eq!(NearestBins::of(&table).nearest(wi, wo), Some(wrap));
    }

    /// Scores of a table holding the truth in some bins: where the stencil is filled the read
    /// is the interpolated truth; a hole reads the nearest filled bin (found here by a full
    /// scan); a hole counted as 1 is 1 in each channel.
    #[test]
    fn a_table_scores_its_covered_poses_and_fills_its_holes() {
        let truth = gonio_brdf::Material::preset("red-plastic").unwrap();
        let full = MeasuredTable::filled_from(&truth);
        let poses: Vec<Pose> = [(30.0, 40.0, 150.0), (50.0, 20.0, 90.0)]
            .map(|(a, b, c)| Pose::new(a, 0.0, b, c))
            .into();
        // Only the bins around the first pose's bin hold data.
        let mut table = MeasuredTable::empty();
        let hd = to_half_diff(poses[0].wi(), poses[0].wo()).unwrap();
        let (h, d, p) =
            MeasuredTable::bin_coords(MeasuredTable::bin_index(hd.theta_h, hd.theta_d, hd.phi_d));
        let mut filled = Vec::new();
        for (dh, dd, dp) in (0..27).map(|k| (k % 3, (k / 3) % 3, k / 9)) {
            let idx = (p + dp + 179) % 180 + 180 * (d + dd - 1 + 90 * (h + dh - 1));
            table.set_bin(idx, full.get_bin(idx).unwrap()).unwrap();
            filled.push(idx);
        }
        let s = table_score(&table, &truth, &poses);
        assert_eq!((s.poses, s.covered), (2, 1));
        assert!((s.coverage() - 0.5).abs() < 1e-15);
        // The covered pose reads the truth interpolated between bin centres.
        assert!(s.covered_error > 0.0 && s.covered_error < 0.05, "{s:?}");
        // The hole counts 1 in each channel: √((3e² + 3) / 6), e the covered pose's error.
        let want = ((s.covered_error.powi(2) + 1.0) / 2.0).sqrt();
        assert!((s.error - want).abs() < 1e-12, "{s:?}");
        // Filled, the hole reads the filled bin nearest it in bin numbers.
        let (wi, wo) = (poses[1].wi(), poses[1].wo());
        let hd = to_half_diff(wi, wo).unwrap();
        let q = [
            (hd.theta_h.to_degrees() * 90.0).sqrt(),
            hd.theta_d.to_degrees(),
            hd.phi_d.rem_euclid(std::f64::consts::PI).to_degrees(),
        ];
        let near =
            *filled.iter().min_by(|a, b| distance2(q, **a).total_cmp(&distance2(q, **b))).unwrap();
        let (f, t) = (full.get_bin(near).unwrap(), truth.eval(wi, wo));
        let hole: f64 = (0..3).map(|c| ((f[c] - t[c]) / t[c]).powi(2)).sum();
        let want = ((3.0 * s.covered_error.powi(2) + hole) / 6.0).sqrt();
        assert!((s.filled_error - want).abs() < 1e-12 * want, "{s:?} want {want}");
    }
}
