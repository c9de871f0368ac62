//! Ordering poses to minimize total move time (cost model: `cost`): an open path from the rig's
//! start built by nearest neighbour, improved by 2-opt and Or-opt over each node's K nearest
//! neighbours (`neighbours`) with the gain criterion and a don't-look queue. Joint positions
//! only — poses and kinematics are `mod`'s.

use std::collections::VecDeque;

use super::cost::Instance;
use super::neighbours::neighbours;

/// Neighbours kept per node for the improvement moves.
const NEIGHBOURS: usize = 10;
/// Improvements smaller than this (seconds) are not worth a move (floating-point noise).
const EPS: f64 = 1e-9;

/// A good visiting order of nodes 1…n−1 starting from node 0 (the rig's start position):
/// returned as the full path, `path[0] == 0`.
pub fn optimize(inst: &Instance<'_>) -> Vec<usize> {
    let n = inst.n();
    if n <= 2 {
        return (0..n).collect();
    }
    let t0 = std::time::Instant::now();
    let neigh = neighbours(inst, NEIGHBOURS.min(n - 1));
    let t1 = std::time::Instant::now();
    let (mut path, scans) = nearest_neighbour(inst, &neigh);
    let t2 = std::time::Instant::now();
    let moves = improve(inst, &neigh, &mut path);
    tracing::debug!(
        nodes = n,
        neighbours_s = (t1 - t0).as_secs_f64(),
        nearest_neighbour_s = (t2 - t1).as_secs_f64(),
        full_scans = scans,
        improve_s = t2.elapsed().as_secs_f64(),
        moves,
        "ordered"
    );
    path
}

/// Greedy path from node 0: always the cheapest unvisited node next (its neighbour list first,
/// then a scan of all unvisited nodes).
/// Also returns how many steps needed a scan of all unvisited nodes.
fn nearest_neighbour(inst: &Instance<'_>, neigh: &[Vec<usize>]) -> (Vec<usize>, usize) {
    let n = inst.n();
    let mut unvisited: Vec<usize> = (1..n).collect();
    let mut slot: Vec<usize> = (0..n).map(|i| i.wrapping_sub(1)).collect();
    let mut visited = vec![false; n];
    visited[0] = true;
    let mut path = Vec::with_capacity(n);
    path.push(0);
    let mut cur = 0;
    let mut scans = 0;
    while !unvisited.is_empty() {
        let near = neigh[cur]
            .iter()
            .copied()
            .filter(|&v| !visited[v])
            .min_by(|&a, &b| inst.c(cur, a).total_cmp(&inst.c(cur, b)));
        let next = match near {
            Some(v) => v,
            None => {
                scans += 1;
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
    (path, scans)
}

/// 2-opt and Or-opt (segments of 1–3) over neighbour lists until no move improves the path.
/// Returns the number of moves made.
fn improve(inst: &Instance<'_>, neigh: &[Vec<usize>], path: &mut [usize]) -> usize {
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
    moves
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
    let pa = pos[a];
    let succ = if pa + 1 < n { inst.c(a, path[pa + 1]) } else { 0.0 };
    let pred = if pa >= 1 { inst.c(path[pa - 1], a) } else { 0.0 };
    for &c in neigh {
        let ac = inst.c(a, c);
        // Gain criterion: the new edge (a, c) must be cheaper than the edge at a it replaces
        // (neighbours come cheapest first, so no later one can be).
        if ac >= succ.max(pred) {
            break;
        }
        let pc = pos[c];
        let (lo, hi) = (pa.min(pc), pa.max(pc));
        // Successor form (replaces (a, succ a)): new edges (p[lo], p[hi]), (p[lo+1], p[hi+1]).
        // Predecessor form (replaces (pred a, a)): i = lo−1, j = hi−1, new edges
        // (p[lo−1], p[hi−1]) and (p[lo], p[hi]).
        let forms = [
            ((ac < succ).then_some(lo), hi),
            (if ac < pred { lo.checked_sub(1) } else { None }, hi.wrapping_sub(1)),
        ];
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
            // Gain criterion: the new edge at q must cost less than removing the segment gains.
            let near = |end_node: usize| {
                neigh[end_node].iter().copied().take_while(move |&q| inst.c(end_node, q) < removal)
            };
            for q in near(first).chain(near(last)) {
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

/// A lower bound on the cost of any path from node 0 through all nodes: every other node is
/// entered by some edge, which costs at least its cheapest edge (costs are symmetric).
pub fn entry_bound(inst: &Instance<'_>) -> f64 {
    let n = inst.n();
    if n < 2 {
        return 0.0;
    }
    let near = neighbours(inst, 1);
    (1..n).map(|v| near[v].first().map_or(0.0, |&u| inst.c(u, v))).sum()
}
