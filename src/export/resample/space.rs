//! MERL's table as a space of continuous bin coordinates — (√(θh°·90), θd°, φd° folded into
//! [0°, 180°) by reciprocity), one unit a bin, φd periodic — and a bucket grid over points in
//! it (nearest point, the k nearest within a radius). Owns the coordinates and the search;
//! what is searched for (filled bins, samples) is the caller's.

use glam::DVec3;
use gonio_brdf::coords::to_half_diff;
use gonio_brdf::table::{PHI_D_BINS, THETA_D_BINS, THETA_H_BINS};
use gonio_brdf::MeasuredTable;

/// Extent of each coordinate, bins (θh, θd, φd).
const EXTENT: [usize; 3] = [THETA_H_BINS, THETA_D_BINS, PHI_D_BINS];

/// The continuous bin coordinates of a direction pair (θh bin √(θh°·90), θd°, φd° folded
/// into [0°, 180°)), each inside its bins; `None` when ωi = −ωo (no half vector).
pub fn coords_of(wi: DVec3, wo: DVec3) -> Option<[f64; 3]> {
    let hd = to_half_diff(wi, wo)?;
    Some([
        (hd.theta_h.max(0.0).to_degrees() * 90.0).sqrt().min(THETA_H_BINS as f64 - 1e-9),
        hd.theta_d.to_degrees().clamp(0.0, THETA_D_BINS as f64 - 1e-9),
        hd.phi_d.rem_euclid(std::f64::consts::PI).to_degrees().min(PHI_D_BINS as f64 - 1e-9),
    ])
}

/// The centre of bin `idx` in bin coordinates: (i + ½, j + ½, k + ½).
pub fn centre(idx: usize) -> [f64; 3] {
    let (h, d, p) = MeasuredTable::bin_coords(idx);
    [h as f64 + 0.5, d as f64 + 0.5, p as f64 + 0.5]
}

/// `a − b` per coordinate, bins, φd the short way round (in [−90, 90)).
pub fn offset(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let p = PHI_D_BINS as f64;
    let dp = (a[2] - b[2] + p / 2.0).rem_euclid(p) - p / 2.0;
    [a[0] - b[0], a[1] - b[1], dp]
}

/// Squared Euclidean distance in bins between two points ([`offset`]).
pub fn distance2(a: [f64; 3], b: [f64; 3]) -> f64 {
    offset(a, b).iter().map(|x| x * x).sum()
}

/// Points of the bin space bucketed in cubes of `edge` bins (θh and θd clipped at the
/// table's edges, φd wrapping), for nearest and k-nearest queries. Point ids are their
/// positions in the list given to [`BucketGrid::new`].
pub struct BucketGrid {
    points: Vec<[f64; 3]>,
    edge: usize,
    dims: [usize; 3],
    /// Point ids of bucket b: `ids[start[b]..start[b + 1]]` (ascending).
    start: Vec<usize>,
    ids: Vec<u32>,
}

impl BucketGrid {
    /// The grid of `points` (bin coordinates, each inside the table) in buckets of `edge`
    /// bins; `edge` must divide 180 (φd wraps at a bucket boundary).
    pub fn new(points: Vec<[f64; 3]>, edge: usize) -> BucketGrid {
        debug_assert!(edge > 0 && PHI_D_BINS % edge == 0);
        let dims = EXTENT.map(|n| n.div_ceil(edge));
        let n = dims.iter().product::<usize>();
        let mut count = vec![0usize; n + 1];
        let homes: Vec<usize> =
            points.iter().map(|&q| Self::index(dims, Self::home(edge, dims, q))).collect();
        for &b in &homes {
            count[b + 1] += 1;
        }
        for b in 0..n {
            count[b + 1] += count[b];
        }
        let start = count.clone();
        let mut fill = count;
        let mut ids = vec![0u32; points.len()];
        for (id, &b) in homes.iter().enumerate() {
            ids[fill[b]] = id as u32;
            fill[b] += 1;
        }
        BucketGrid { points, edge, dims, start, ids }
    }

    /// The points, by id.
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    fn home(edge: usize, dims: [usize; 3], q: [f64; 3]) -> [usize; 3] {
        let mut h = [0; 3];
        for a in 0..3 {
            h[a] = ((q[a].max(0.0) as usize) / edge).min(dims[a] - 1);
        }
        h
    }

    fn index(dims: [usize; 3], c: [usize; 3]) -> usize {
        c[0] + dims[0] * (c[1] + dims[1] * c[2])
    }

    fn bucket(&self, c: [usize; 3]) -> &[u32] {
        let b = Self::index(self.dims, c);
        &self.ids[self.start[b]..self.start[b + 1]]
    }

    /// The buckets at Chebyshev distance exactly `r` (in buckets, φd the short way round)
    /// from `q`'s bucket, each once, into `out` (cleared first).
    fn ring(&self, q: [f64; 3], r: usize, out: &mut Vec<[usize; 3]>) {
        out.clear();
        let home = Self::home(self.edge, self.dims, q);
        let r = r as i64;
        let span = |a: usize| {
            let h = home[a] as i64;
            (h - r).max(0)..=(h + r).min(self.dims[a] as i64 - 1)
        };
        let np = self.dims[2] as i64;
        let h2 = home[2] as i64;
        // φd buckets within r the short way round, each once, with their distance.
        let phi: Vec<(i64, i64)> = if 2 * r + 1 >= np {
            (0..np).map(|c| (c, (c - h2).rem_euclid(np).min((h2 - c).rem_euclid(np)))).collect()
        } else {
            (h2 - r..=h2 + r).map(|c| (c.rem_euclid(np), (c - h2).abs())).collect()
        };
        for a in span(0) {
            for b in span(1) {
                let dab = (a - home[0] as i64).abs().max((b - home[1] as i64).abs());
                for &(c, dc) in &phi {
                    if dab.max(dc) == r {
                        out.push([a as usize, b as usize, c as usize]);
                    }
                }
            }
        }
    }

    /// Per bucket (by [`BucketGrid::bucket_of`]): whether some point may lie within `half[a]`
    /// bins of a point in it along each coordinate a (a point in a bucket no more than
    /// ⌈half/edge⌉ buckets away in each).
    pub fn near_points(&self, half: [f64; 3]) -> Vec<bool> {
        let reach = half.map(|h| (h / self.edge as f64).ceil() as i64);
        let mut near = vec![false; self.start.len() - 1];
        let d = self.dims.map(|x| x as i64);
        for bucket in 0..near.len() {
            if self.start[bucket] == self.start[bucket + 1] {
                continue;
            }
            let c = [
                (bucket % self.dims[0]) as i64,
                ((bucket / self.dims[0]) % self.dims[1]) as i64,
                (bucket / (self.dims[0] * self.dims[1])) as i64,
            ];
            let phi: Vec<usize> = if 2 * reach[2] + 1 >= d[2] {
                (0..self.dims[2]).collect()
            } else {
                (c[2] - reach[2]..=c[2] + reach[2]).map(|x| x.rem_euclid(d[2]) as usize).collect()
            };
            for a in (c[0] - reach[0]).max(0)..=(c[0] + reach[0]).min(d[0] - 1) {
                for b in (c[1] - reach[1]).max(0)..=(c[1] + reach[1]).min(d[1] - 1) {
                    for &p in &phi {
                        near[Self::index(self.dims, [a as usize, b as usize, p])] = true;
                    }
                }
            }
        }
        near
    }

    /// The bucket of a point, an index into [`BucketGrid::near_points`].
    pub fn bucket_of(&self, q: [f64; 3]) -> usize {
        Self::index(self.dims, Self::home(self.edge, self.dims, q))
    }

    /// The largest ring worth searching.
    fn max_ring(&self) -> usize {
        *self.dims.iter().max().unwrap_or(&1)
    }

    /// The point nearest `q` (ties: the smaller id); `None` for no points.
    pub fn nearest(&self, q: [f64; 3]) -> Option<usize> {
        let mut best: Option<(f64, u32)> = None;
        let mut ring = Vec::new();
        for r in 0..=self.max_ring() {
            // Every point of ring r lies at least (r − 1) buckets away.
            let reach = (r.saturating_sub(1) * self.edge) as f64;
            if best.is_some_and(|(d2, _)| d2 <= reach * reach) {
                break;
            }
            self.ring(q, r, &mut ring);
            for &c in &ring {
                for &id in self.bucket(c) {
                    let d2 = distance2(q, self.points[id as usize]);
                    if best.is_none_or(|(b, i)| d2 < b || (d2 == b && id < i)) {
                        best = Some((d2, id));
                    }
                }
            }
        }
        best.map(|(_, id)| id as usize)
    }

    /// The up to `k` points nearest `q` within `radius` under the distance whose offsets are
    /// scaled per coordinate by `scale` (each in (0, 1]: a coordinate that counts less), as
    /// (squared scaled distance, id) into `out` (cleared first), nearest first.
    pub fn k_nearest_scaled(
        &self,
        q: [f64; 3],
        k: usize,
        radius: f64,
        scale: [f64; 3],
        out: &mut Vec<(f64, u32)>,
    ) {
        out.clear();
        if k == 0 {
            return;
        }
        let r2 = radius * radius;
        let span = |a: usize| {
            let half = radius / scale[a];
            let lo = ((q[a] - half).floor().max(-1e9) as i64).div_euclid(self.edge as i64);
            let hi = ((q[a] + half).floor().min(1e9) as i64).div_euclid(self.edge as i64);
            (lo, hi)
        };
        let (u, v, w) = (span(0), span(1), span(2));
        let np = self.dims[2] as i64;
        let phi: Vec<usize> = if w.1 - w.0 + 1 >= np {
            (0..self.dims[2]).collect()
        } else {
            (w.0..=w.1).map(|c| c.rem_euclid(np) as usize).collect()
        };
        for a in u.0.max(0)..=u.1.min(self.dims[0] as i64 - 1) {
            for b in v.0.max(0)..=v.1.min(self.dims[1] as i64 - 1) {
                for &c in &phi {
                    for &id in self.bucket([a as usize, b as usize, c]) {
                        let o = offset(self.points[id as usize], q);
                        let d2: f64 = (0..3).map(|i| (o[i] * scale[i]).powi(2)).sum();
                        if d2 <= r2 {
                            out.push((d2, id));
                        }
                    }
                }
            }
        }
        if out.len() > k {
            out.select_nth_unstable_by(k - 1, by_distance);
            out.truncate(k);
        }
        out.sort_unstable_by(by_distance);
    }
}

/// Nearer first, ties by id.
fn by_distance(a: &(f64, u32), b: &(f64, u32)) -> std::cmp::Ordering {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng(mut state: u64) -> impl FnMut() -> f64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The k nearest within a radius against a full scan, over random points and queries,
    /// φd wrapping included.
    #[test]
    fn the_k_nearest_are_those_a_full_scan_finds() {
        let mut u = rng(0x9e37_79b9_7f4a_7c15);
        let mut point = || [u() * 89.9, u() * 89.9, u() * 179.9];
        let points: Vec<[f64; 3]> = (0..3000).map(|_| point()).collect();
        let grid = BucketGrid::new(points.clone(), 4);
        let mut out = Vec::new();
        let scaled = |q: [f64; 3], p: [f64; 3], s: [f64; 3]| -> f64 {
            let o = offset(p, q);
            (0..3).map(|i| (o[i] * s[i]).powi(2)).sum()
        };
        for (k, radius, s) in [
            (1, 100.0, [1.0; 3]),
            (10, 6.0, [1.0; 3]),
            (40, 9.0, [1.0, 1.0, 0.1]),
            (5, 0.5, [1.0; 3]),
            (30, 5.0, [1.0, 0.5, 0.03]),
        ] {
            for _ in 0..100 {
                let q = point();
                grid.k_nearest_scaled(q, k, radius, s, &mut out);
                let mut scan: Vec<(f64, u32)> = points
                    .iter()
                    .enumerate()
                    .map(|(i, &p)| (scaled(q, p, s), i as u32))
                    .filter(|x| x.0 <= radius * radius)
                    .collect();
                scan.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                scan.truncate(k);
                assert_eq!(out, scan, "k {k} radius {radius} query {q:?}");
                assert_eq!(grid.nearest(q), Some(scan_nearest(&points, q)));
            }
        }
        assert_eq!(BucketGrid::new(Vec::new(), 6).nearest([1.0; 3]), None);
    }

    fn scan_nearest(points: &[[f64; 3]], q: [f64; 3]) -> usize {
        (0..points.len())
            .min_by(|&a, &b| {
                distance2(q, points[a]).total_cmp(&distance2(q, points[b])).then(a.cmp(&b))
            })
            .unwrap()
    }

    #[test]
    fn phi_d_offsets_go_the_short_way_round() {
        assert_eq!(offset([0.0, 0.0, 179.5], [0.0, 0.0, 0.5]), [0.0, 0.0, -1.0]);
        assert_eq!(offset([0.0, 0.0, 0.5], [0.0, 0.0, 179.5]), [0.0, 0.0, 1.0]);
        assert_eq!(distance2([1.0, 2.0, 10.0], [0.0, 0.0, 12.0]), 9.0);
    }
}
