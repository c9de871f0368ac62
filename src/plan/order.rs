//! Ordering poses to minimize total move time: a move costs the slowest axis's trapezoidal
//! time plus settle (`motion`); the order is an open path from the rig's start position built by
//! nearest neighbour and improved by 2-opt and Or-opt moves restricted to each pose's K nearest
//! neighbours (don't-look queue). Knows joint positions only — poses and kinematics are `mod`'s.

use std::collections::VecDeque;

use crate::motion::AxisMotion;

/// Neighbours kept per node for the improvement moves.
const NEIGHBOURS: usize = 10;
/// Improvements smaller than this (seconds) are not worth a move (floating-point noise).
const EPS: f64 = 1e-9;

/// One axis of the cost model.
#[derive(Clone, Debug)]
pub struct AxisCost {
    pub motion: AxisMotion,
    /// Settle time, seconds, paid when the axis moves.
    pub settle_s: f64,
    /// For an azimuth axis that can go either way round: ticks per 360°; distances are taken
    /// modulo it (the short way).
    pub period_ticks: Option<f64>,
}

/// Move cost between joint positions (motor ticks, one coordinate per axis).
#[derive(Clone, Debug)]
pub struct CostModel {
    pub axes: Vec<AxisCost>,
}

impl CostModel {
    fn axis_distance(&self, k: usize, a: f64, b: f64) -> f64 {
        let d = (a - b).abs();
        match self.axes[k].period_ticks {
            Some(p) => {
                let m = d.rem_euclid(p);
                m.min(p - m)
            }
            None => d,
        }
    }

    /// Seconds of the move a → b: max over axes of the profile time, plus the longest settle
    /// among the axes that move (a move of less than half a tick is no move).
    pub fn cost(&self, a: &[f64], b: &[f64]) -> f64 {
        self.cost_bounded(a, b, f64::INFINITY).unwrap_or(f64::INFINITY)
    }

    /// Like [`CostModel::cost`], but gives up (None) as soon as some axis alone exceeds `bound`.
    fn cost_bounded(&self, a: &[f64], b: &[f64], bound: f64) -> Option<f64> {
        let mut travel = 0.0f64;
        let mut settle = 0.0f64;
        for (k, ax) in self.axes.iter().enumerate() {
            let d = self.axis_distance(k, a[k], b[k]);
            if d >= 0.5 {
                let t = ax.motion.profile_seconds(d);
                if t > bound {
                    return None;
                }
                travel = travel.max(t);
                settle = settle.max(ax.settle_s);
            }
        }
        Some(travel + settle)
    }
}

/// Nodes (joint positions, `dims` per node, flat) and the cost model.
pub struct Instance<'a> {
    pub cost: &'a CostModel,
    pub coords: &'a [f64],
    pub dims: usize,
}

impl Instance<'_> {
    fn n(&self) -> usize {
        self.coords.len().checked_div(self.dims).unwrap_or(0)
    }
    fn node(&self, i: usize) -> &[f64] {
        &self.coords[i * self.dims..(i + 1) * self.dims]
    }
    /// Cost between nodes `i` and `j`.
    pub fn c(&self, i: usize, j: usize) -> f64 {
        self.cost.cost(self.node(i), self.node(j))
    }

    /// Total cost of visiting `path` in order.
    pub fn path_cost(&self, path: &[usize]) -> f64 {
        path.windows(2).map(|w| self.c(w[0], w[1])).sum()
    }

    /// The K nearest neighbours of every node. Exact: nodes are scanned outwards in the order
    /// of one non-periodic axis, whose profile time alone bounds the cost from below.
    fn neighbours(&self, k: usize) -> Vec<Vec<usize>> {
        let n = self.n();
        let sort_axis = (0..self.dims)
            .filter(|&a| self.cost.axes[a].period_ticks.is_none())
            .max_by(|&a, &b| {
                let spread = |ax: usize| {
                    let (lo, hi) =
                        (0..n).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), i| {
                            let v = self.node(i)[ax];
                            (lo.min(v), hi.max(v))
                        });
                    self.cost.axes[ax].motion.profile_seconds((hi - lo).max(0.0))
                };
                spread(a).total_cmp(&spread(b))
            });
        let mut order: Vec<usize> = (0..n).collect();
        if let Some(ax) = sort_axis {
            order.sort_by(|&a, &b| self.node(a)[ax].total_cmp(&self.node(b)[ax]));
        }
        let mut rank = vec![0; n];
        for (r, &i) in order.iter().enumerate() {
            rank[i] = r;
        }
        let mut out = Vec::with_capacity(n);
        for u in 0..n {
            let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
            let bound = |best: &Vec<(f64, usize)>| {
                if best.len() < k {
                    f64::INFINITY
                } else {
                    best[k - 1].0
                }
            };
            let consider = |v: usize, best: &mut Vec<(f64, usize)>| {
                if let Some(c) = self.cost.cost_bounded(self.node(u), self.node(v), bound(best)) {
                    if c < bound(best) {
                        let at = best.partition_point(|&(bc, _)| bc <= c);
                        best.insert(at, (c, v));
                        best.truncate(k);
                    }
                }
            };
            let lower = |v: usize| match sort_axis {
                Some(ax) => self.cost.axes[ax]
                    .motion
                    .profile_seconds((self.node(u)[ax] - self.node(v)[ax]).abs()),
                None => 0.0,
            };
            let r = rank[u];
            for &v in order[r + 1..].iter() {
                if lower(v) > bound(&best) {
                    break;
                }
                consider(v, &mut best);
            }
            for &v in order[..r].iter().rev() {
                if lower(v) > bound(&best) {
                    break;
                }
                consider(v, &mut best);
            }
            out.push(best.into_iter().map(|(_, v)| v).collect());
        }
        out
    }
}

/// A good visiting order of nodes 1…n−1 starting from node 0 (the rig's start position):
/// returned as the full path, `path[0] == 0`.
pub fn optimize(inst: &Instance<'_>) -> Vec<usize> {
    let n = inst.n();
    if n <= 2 {
        return (0..n).collect();
    }
    let neigh = inst.neighbours(NEIGHBOURS.min(n - 1));
    let mut path = nearest_neighbour(inst, &neigh);
    improve(inst, &neigh, &mut path);
    path
}

/// Greedy path from node 0: always the cheapest unvisited node next (its neighbour list first,
/// then a scan of all unvisited nodes).
fn nearest_neighbour(inst: &Instance<'_>, neigh: &[Vec<usize>]) -> Vec<usize> {
    let n = inst.n();
    let mut unvisited: Vec<usize> = (1..n).collect();
    let mut slot: Vec<usize> = (0..n).map(|i| i.wrapping_sub(1)).collect();
    let mut visited = vec![false; n];
    visited[0] = true;
    let mut path = Vec::with_capacity(n);
    path.push(0);
    let mut cur = 0;
    while !unvisited.is_empty() {
        let near = neigh[cur]
            .iter()
            .copied()
            .filter(|&v| !visited[v])
            .min_by(|&a, &b| inst.c(cur, a).total_cmp(&inst.c(cur, b)));
        let next = match near {
            Some(v) => v,
            None => {
                let mut best = (f64::INFINITY, unvisited[0]);
                for &v in &unvisited {
                    if let Some(c) = inst.cost.cost_bounded(inst.node(cur), inst.node(v), best.0) {
                        if c < best.0 {
                            best = (c, v);
                        }
                    }
                }
                best.1
            }
        };
        let s = slot[next];
        let last = unvisited.len() - 1;
        unvisited.swap(s, last);
        slot[unvisited[s]] = s;
        unvisited.pop();
        visited[next] = true;
        path.push(next);
        cur = next;
    }
    path
}

/// 2-opt and Or-opt (segments of 1–3) over neighbour lists until no move improves the path.
fn improve(inst: &Instance<'_>, neigh: &[Vec<usize>], path: &mut [usize]) {
    let n = path.len();
    let mut pos = vec![0; n];
    for (i, &v) in path.iter().enumerate() {
        pos[v] = i;
    }
    let mut queue: VecDeque<usize> = path.iter().copied().collect();
    let mut queued = vec![true; n];
    let mut moves = 0usize;
    let max_moves = 50 * n;
    while let Some(a) = queue.pop_front() {
        queued[a] = false;
        if moves >= max_moves {
            break;
        }
        let touched = try_two_opt(inst, &neigh[a], a, path, &mut pos)
            .or_else(|| try_or_opt(inst, neigh, a, path, &mut pos));
        if let Some(nodes) = touched {
            moves += 1;
            for v in nodes.into_iter().flatten() {
                if !queued[v] {
                    queued[v] = true;
                    queue.push_back(v);
                }
            }
        }
    }
}

/// Cost between the nodes at path positions i and j; a position past the end costs nothing.
fn cp(inst: &Instance<'_>, path: &[usize], i: usize, j: usize) -> f64 {
    if i >= path.len() || j >= path.len() {
        0.0
    } else {
        inst.c(path[i], path[j])
    }
}

fn reindex(path: &[usize], pos: &mut [usize], range: std::ops::Range<usize>) {
    for i in range {
        pos[path[i]] = i;
    }
}

/// The best improving 2-opt move that makes `a` adjacent to one of its neighbours; applied.
/// Returns the nodes whose edges changed.
fn try_two_opt(
    inst: &Instance<'_>,
    neigh: &[usize],
    a: usize,
    path: &mut [usize],
    pos: &mut [usize],
) -> Option<[Option<usize>; 4]> {
    let n = path.len();
    let mut best: Option<(f64, usize, usize)> = None;
    for &c in neigh {
        let (pa, pc) = (pos[a], pos[c]);
        let (lo, hi) = (pa.min(pc), pa.max(pc));
        // Successor form: new edges (p[lo], p[hi]) and (p[lo+1], p[hi+1]).
        // Predecessor form: i = lo−1, j = hi−1, new edges (p[lo−1], p[hi−1]) and (p[lo], p[hi]).
        let forms = [(Some(lo), hi), (lo.checked_sub(1), hi.wrapping_sub(1))];
        for (i, j) in forms {
            let Some(i) = i else { continue };
            if j <= i + 1 || j >= n {
                continue;
            }
            let delta = cp(inst, path, i, j) + cp(inst, path, i + 1, j + 1)
                - cp(inst, path, i, i + 1)
                - cp(inst, path, j, j + 1);
            if delta < -EPS && best.is_none_or(|(d, _, _)| delta < d) {
                best = Some((delta, i, j));
            }
        }
    }
    let (_, i, j) = best?;
    let touched = [Some(path[i]), Some(path[i + 1]), Some(path[j]), path.get(j + 1).copied()];
    path[i + 1..=j].reverse();
    reindex(path, pos, i + 1..j + 1);
    Some(touched)
}

/// The best improving Or-opt move of a segment of 1–3 nodes starting or ending at `a`, to a
/// place next to a neighbour of its end nodes (either orientation); applied.
fn try_or_opt(
    inst: &Instance<'_>,
    neigh: &[Vec<usize>],
    a: usize,
    path: &mut [usize],
    pos: &mut [usize],
) -> Option<[Option<usize>; 4]> {
    let n = path.len();
    // (delta, segment start, length, insert after position x, reversed)
    let mut best: Option<(f64, usize, usize, usize, bool)> = None;
    for len in 1..=3usize {
        for start in [pos[a], (pos[a] + 1).saturating_sub(len)] {
            if start == 0 || start + len > n {
                continue;
            }
            let end = start + len - 1;
            let removal = cp(inst, path, start - 1, start) + cp(inst, path, end, end + 1)
                - cp(inst, path, start - 1, end + 1);
            if removal <= EPS {
                continue;
            }
            let (first, last) = (path[start], path[end]);
            for &q in neigh[first].iter().chain(&neigh[last]) {
                let pq = pos[q];
                for x in [pq, pq.wrapping_sub(1)] {
                    // Insert between positions x and x+1; neither may be in the segment and the
                    // place must differ from where the segment is.
                    if x >= n || (x >= start.saturating_sub(1) && x <= end) {
                        continue;
                    }
                    let y = x + 1;
                    let base = cp(inst, path, x, y);
                    let y_node = path.get(y).copied();
                    let at = |s: usize, t: usize| {
                        inst.c(path[x], s) + y_node.map_or(0.0, |yn| inst.c(t, yn)) - base
                    };
                    for (reversed, ins) in [(false, at(first, last)), (true, at(last, first))] {
                        let delta = ins - removal;
                        if delta < -EPS && best.is_none_or(|b| delta < b.0) {
                            best = Some((delta, start, len, x, reversed));
                        }
                    }
                }
            }
        }
    }
    let (_, start, len, x, reversed) = best?;
    let end = start + len - 1;
    let touched = [
        Some(path[start - 1]),
        path.get(end + 1).copied(),
        Some(path[x]),
        path.get(x + 1).copied(),
    ];
    let range = if x < start {
        path[x + 1..=end].rotate_right(len);
        if reversed {
            path[x + 1..x + 1 + len].reverse();
        }
        x + 1..end + 1
    } else {
        path[start..=x].rotate_left(len);
        if reversed {
            path[x + 1 - len..=x].reverse();
        }
        start..x + 1
    };
    reindex(path, pos, range);
    Some(touched)
}
