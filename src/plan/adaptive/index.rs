//! A bucket grid over the refinement space (`metric`: θi, θo, φd) for the two questions
//! refinement asks: a point's nearest neighbours at least a given distance away, and whether a
//! new point comes within a distance of any point. Exact: the answers are an all-pairs scan's,
//! ties included. The metric is `metric`'s; which points to propose, `adaptive`'s.
//!
//! A query of radius r visits the cells of a box that holds every point within r: |Δθi| ≤ r
//! and |Δθo| ≤ r (the metric is at least either), and |Δφd| ≤ r / w where w is the least φd
//! weight any such point can have (`metric::azimuth_weight_bound`; near the normal, where it
//! is about 0, the whole φd range). φi is not indexed. Points whose coordinates are not finite
//! (never from a rig) sit in a list every query reads, so they are answered as before.

use super::metric::{azimuth_weight_bound, distance, Point};

/// Points per cell aimed at.
const PER_CELL: f64 = 4.0;
/// The φd weight cells are shaped for (sin 45°); any weight answers exactly, this one only
/// sets how many cells φd gets.
const TYPICAL_WEIGHT: f64 = 0.7;
/// Smallest cell side, degrees in the metric (the refinement's spacing).
const MIN_SIDE: f64 = 1.0;
/// Most cells per axis.
const MAX_CELLS: usize = 1 << 12;
/// Radius margin for rounding: a query of radius r reads the box of r · (1 + this) + this.
const MARGIN: f64 = 1e-9;

/// The points and their buckets.
pub struct Index {
    anisotropic: bool,
    lo: [f64; 3],
    width: [f64; 3],
    cells: [usize; 3],
    buckets: Vec<Vec<u32>>,
    points: Vec<Point>,
    odd: Vec<u32>,
}

/// The cells a query reads: inclusive ranges on θi and θo, a list on φd (it may wrap), and
/// whether that is every cell.
struct Region {
    theta: [(usize, usize); 2],
    phi: Vec<usize>,
    all: bool,
}

impl Index {
    /// An index shaped for `points` (about [`PER_CELL`] per cell) holding them, as indices
    /// 0, 1, ….
    pub fn new(points: &[Point], anisotropic: bool) -> Index {
        let finite: Vec<&Point> = points.iter().filter(|p| is_finite(p)).collect();
        let (mut lo, mut hi) = ([0.0; 3], [0.0; 3]);
        if !finite.is_empty() {
            for k in 0..3 {
                lo[k] = finite.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
                hi[k] = finite.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
            }
        }
        if anisotropic {
            (lo[2], hi[2]) = (0.0, 360.0);
        }
        let extent: [f64; 3] = std::array::from_fn(|k| hi[k] - lo[k]);
        let shaped = [extent[0], extent[1], extent[2] * TYPICAL_WEIGHT];
        let target = (finite.len() as f64 / PER_CELL).max(1.0);
        let volume: f64 = shaped.iter().map(|e| e.max(MIN_SIDE)).product();
        let side = (volume / target).cbrt().max(MIN_SIDE);
        let cells: [usize; 3] =
            std::array::from_fn(|k| ((shaped[k] / side).ceil() as usize).clamp(1, MAX_CELLS));
        let width =
            std::array::from_fn(
                |k| {
                    if extent[k] > 0.0 {
                        extent[k] / cells[k] as f64
                    } else {
                        1.0
                    }
                },
            );
        let mut index = Index {
            anisotropic,
            lo,
            width,
            cells,
            buckets: vec![Vec::new(); cells.iter().product()],
            points: Vec::with_capacity(points.len()),
            odd: Vec::new(),
        };
        for p in points {
            index.insert(*p);
        }
        index
    }

    /// Adds `p` as the next index.
    pub fn insert(&mut self, p: Point) {
        let id = self.points.len() as u32;
        self.points.push(p);
        if is_finite(&p) {
            let c = [self.cell(0, p[0]), self.cell(1, p[1]), self.phi_cell(p[2])];
            let f = self.flat(c);
            self.buckets[f].push(id);
        } else {
            self.odd.push(id);
        }
    }

    /// The point at index `i`.
    pub fn point(&self, i: usize) -> &Point {
        &self.points[i]
    }

    /// The `k` nearest points to point `i` (by distance, then index) at a distance of at least
    /// `min_d`, exactly as sorting all others would give them. `radius` is where the search
    /// starts (doubling until it holds `k`); it is left at the k-th distance found, a good
    /// start for the next nearby point.
    pub fn nearest(&self, i: usize, k: usize, min_d: f64, radius: &mut f64) -> Vec<usize> {
        let q = self.points[i];
        let mut r = radius.max(min_d);
        let mut found: Vec<(f64, usize)> = Vec::new();
        loop {
            let region = self.region(&q, r);
            found.clear();
            self.each(&region, |j| {
                if j != i {
                    let d = distance(&q, &self.points[j], self.anisotropic);
                    if d >= min_d && (region.all || d <= r) {
                        found.push((d, j));
                    }
                }
            });
            if region.all || found.len() >= k {
                break;
            }
            r *= 2.0;
        }
        found.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        found.truncate(k);
        if let Some(&(d, _)) = found.last() {
            *radius = d;
        }
        found.into_iter().map(|(_, j)| j).collect()
    }

    /// True when some point `t` has `distance(t, q) < r`.
    pub fn any_within(&self, q: &Point, r: f64) -> bool {
        let region = self.region(q, r);
        let mut hit = false;
        self.each(&region, |j| {
            hit = hit || distance(&self.points[j], q, self.anisotropic) < r;
        });
        hit
    }

    /// The cells that hold every point within `r` of `q` (all of them when `q` is not finite).
    fn region(&self, q: &Point, r: f64) -> Region {
        let last = self.cells.map(|c| c - 1);
        let r = r * (1.0 + MARGIN) + MARGIN;
        if !is_finite(q) || !r.is_finite() {
            return Region {
                theta: [(0, last[0]), (0, last[1])],
                phi: (0..self.cells[2]).collect(),
                all: true,
            };
        }
        let theta = [0, 1].map(|k| (self.cell(k, q[k] - r), self.cell(k, q[k] + r)));
        let w = azimuth_weight_bound(q, r);
        let h = if w > 1e-6 { r / w * (1.0 + MARGIN) } else { f64::INFINITY };
        let all_phi: Vec<usize> = (0..self.cells[2]).collect();
        let phi = if !h.is_finite() {
            all_phi
        } else if !self.anisotropic {
            (self.cell(2, q[2] - h)..=self.cell(2, q[2] + h)).collect()
        } else {
            // Periodic: one cell more each side for the rounding of a wrapped difference.
            let n = self.cells[2] as i64;
            if 2.0 * h / self.width[2] + 4.0 >= n as f64 {
                all_phi
            } else {
                let a = ((q[2] - h) / self.width[2]).floor() as i64 - 1;
                let b = ((q[2] + h) / self.width[2]).floor() as i64 + 1;
                (a..=b).map(|c| c.rem_euclid(n) as usize).collect()
            }
        };
        let all = theta[0] == (0, last[0])
            && theta[1] == (0, last[1])
            && phi.len() == self.cells[2]
            && (phi.first(), phi.last()) == (Some(&0), Some(&last[2]));
        Region { theta, phi, all }
    }

    /// Calls `f` with every point of the cells of `region` and every point off the grid.
    fn each(&self, region: &Region, mut f: impl FnMut(usize)) {
        for a in region.theta[0].0..=region.theta[0].1 {
            for b in region.theta[1].0..=region.theta[1].1 {
                for &c in &region.phi {
                    for &j in &self.buckets[self.flat([a, b, c])] {
                        f(j as usize);
                    }
                }
            }
        }
        for &j in &self.odd {
            f(j as usize);
        }
    }

    /// The cell of `x` on non-periodic axis `k` (clamped to the grid: monotone in `x`).
    fn cell(&self, k: usize, x: f64) -> usize {
        let c = ((x - self.lo[k]) / self.width[k]).floor();
        if c >= 0.0 {
            (c as usize).min(self.cells[k] - 1)
        } else {
            0
        }
    }

    /// The φd cell of `x`: wrapped when anisotropic, clamped when not.
    fn phi_cell(&self, x: f64) -> usize {
        if self.anisotropic {
            ((x / self.width[2]).floor() as i64).rem_euclid(self.cells[2] as i64) as usize
        } else {
            self.cell(2, x)
        }
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        (c[0] * self.cells[1] + c[1]) * self.cells[2] + c[2]
    }
}

fn is_finite(p: &Point) -> bool {
    p.iter().all(|x| x.is_finite())
}
