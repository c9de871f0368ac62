//! The K nearest neighbours of every node under the move cost, exactly: nodes are bucketed on a
//! grid over the (up to) two widest non-periodic axes, and cells are visited in rings of growing
//! Chebyshev radius until the least cost any node of the next ring can have — the profile time
//! of its minimum distance on a grid axis plus the least settle — exceeds the k-th best found.

use super::cost::Instance;

/// Nodes per grid cell aimed at.
const PER_CELL: f64 = 3.0;

/// A grid over one or two axes, nodes listed per cell (compressed rows).
struct Grid {
    axes: Vec<usize>,
    lo: Vec<f64>,
    width: Vec<f64>,
    cells: Vec<usize>,
    start: Vec<usize>,
    items: Vec<usize>,
}

impl Grid {
    fn new(inst: &Instance<'_>, axes: Vec<usize>) -> Grid {
        let n = inst.n();
        let per_axis =
            ((n as f64 / PER_CELL).powf(1.0 / axes.len().max(1) as f64).ceil() as usize).max(1);
        let (mut lo, mut width, mut cells) = (Vec::new(), Vec::new(), Vec::new());
        for &ax in &axes {
            let (l, h) = (0..n).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), i| {
                (l.min(inst.node(i)[ax]), h.max(inst.node(i)[ax]))
            });
            // Cells at least a tick wide, so that nodes two cells apart really differ.
            let w = ((h - l) / per_axis as f64).max(1.0);
            lo.push(l);
            width.push(w);
            cells.push((((h - l) / w).floor() as usize + 1).min(per_axis.max(1)));
        }
        let mut g = Grid { axes, lo, width, cells, start: Vec::new(), items: Vec::new() };
        let total: usize = g.cells.iter().product();
        let mut count = vec![0usize; total + 1];
        let idx: Vec<usize> = (0..n).map(|i| g.flat(&g.cell_of(inst.node(i)))).collect();
        for &c in &idx {
            count[c + 1] += 1;
        }
        for c in 0..total {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        g.items = vec![0; n];
        for (i, &c) in idx.iter().enumerate() {
            g.items[fill[c]] = i;
            fill[c] += 1;
        }
        g.start = count;
        g
    }

    fn cell_of(&self, x: &[f64]) -> Vec<isize> {
        self.axes
            .iter()
            .enumerate()
            .map(|(j, &ax)| {
                (((x[ax] - self.lo[j]) / self.width[j]).floor().max(0.0) as usize)
                    .min(self.cells[j] - 1) as isize
            })
            .collect()
    }

    fn flat(&self, c: &[isize]) -> usize {
        c.iter().zip(&self.cells).fold(0, |acc, (&ci, &m)| acc * m + ci as usize)
    }

    /// The nodes of every in-bounds cell at Chebyshev distance exactly `r` from `c`.
    fn ring(&self, c: &[isize], r: isize, mut visit: impl FnMut(usize)) {
        let offsets: Vec<Vec<isize>> = match c.len() {
            0 if r == 0 => vec![vec![]],
            0 => vec![],
            1 => {
                if r == 0 {
                    vec![vec![0]]
                } else {
                    vec![vec![-r], vec![r]]
                }
            }
            _ => {
                let mut v = Vec::new();
                for di in -r..=r {
                    for dj in -r..=r {
                        if di.abs().max(dj.abs()) == r {
                            v.push(vec![di, dj]);
                        }
                    }
                }
                v
            }
        };
        for off in offsets {
            let cell: Vec<isize> = c.iter().zip(&off).map(|(a, b)| a + b).collect();
            if cell.iter().zip(&self.cells).any(|(&x, &m)| x < 0 || x >= m as isize) {
                continue;
            }
            let f = self.flat(&cell);
            for &v in &self.items[self.start[f]..self.start[f + 1]] {
                visit(v);
            }
        }
    }
}

/// The `k` cheapest other nodes of every node, cheapest first.
pub fn neighbours(inst: &Instance<'_>, k: usize) -> Vec<Vec<usize>> {
    let n = inst.n();
    let spread = |ax: usize| {
        let (l, h) = (0..n).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), i| {
            (l.min(inst.node(i)[ax]), h.max(inst.node(i)[ax]))
        });
        inst.cost.axes[ax].motion.profile_seconds((h - l).max(0.0))
    };
    let mut axes: Vec<usize> =
        (0..inst.dims).filter(|&a| inst.cost.axes[a].period_ticks.is_none()).collect();
    axes.sort_by(|&a, &b| spread(b).total_cmp(&spread(a)));
    axes.truncate(2);
    let grid = Grid::new(inst, axes);
    let max_r = grid.cells.iter().copied().max().unwrap_or(1) as isize;
    let settle = inst.cost.min_settle_s();
    (0..n)
        .map(|u| {
            let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
            let c = grid.cell_of(inst.node(u));
            for r in 0..=max_r {
                let full = best.len() >= k;
                if full && r >= 2 {
                    // A node of ring r is at least r − 1 cells away on some grid axis.
                    let lower = grid
                        .axes
                        .iter()
                        .enumerate()
                        .map(|(j, &ax)| {
                            inst.cost.axes[ax]
                                .motion
                                .profile_seconds((r - 1) as f64 * grid.width[j])
                        })
                        .fold(f64::INFINITY, f64::min)
                        + settle;
                    if lower > best[k - 1].0 {
                        break;
                    }
                }
                grid.ring(&c, r, |v| {
                    if v == u {
                        return;
                    }
                    let bound = if best.len() < k { f64::INFINITY } else { best[k - 1].0 };
                    if let Some(cost) = inst.cost.cost_bounded(inst.node(u), inst.node(v), bound) {
                        if cost < bound {
                            let at = best.partition_point(|&(bc, _)| bc <= cost);
                            best.insert(at, (cost, v));
                            best.truncate(k);
                        }
                    }
                });
            }
            best.into_iter().map(|(_, v)| v).collect()
        })
        .collect()
}
