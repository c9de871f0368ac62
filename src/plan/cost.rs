//! The move-cost model the ordering optimizes: a move costs the slowest axis's trapezoidal
//! profile time plus the longest settle among the axes that move (DESIGN.md §6); azimuth axes
//! that may go either way round measure distance the short way. Joint positions only.

use crate::motion::AxisMotion;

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
    /// Distance on axis `k` of two coordinates already reduced by [`Instance::new`] (periodic
    /// ones into [0, period)).
    fn axis_distance(&self, k: usize, a: f64, b: f64) -> f64 {
        let d = (a - b).abs();
        match self.axes[k].period_ticks {
            Some(p) => d.min(p - d),
            None => d,
        }
    }

    /// Like the cost of a move, but gives up (None) as soon as some axis alone exceeds
    /// `bound`. A move of less than half a tick is no move.
    pub fn cost_bounded(&self, a: &[f64], b: &[f64], bound: f64) -> Option<f64> {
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

    /// The smallest settle time of any axis: every move that changes something pays at least it.
    pub fn min_settle_s(&self) -> f64 {
        self.axes.iter().map(|a| a.settle_s).fold(f64::INFINITY, f64::min).min(1e9)
    }
}

/// Nodes (joint positions in motor ticks, `dims` per node, flat) and the cost model.
pub struct Instance<'a> {
    pub cost: &'a CostModel,
    coords: Vec<f64>,
    pub dims: usize,
}

impl<'a> Instance<'a> {
    /// `coords` holds `dims` coordinates per node; periodic axes are reduced into [0, period).
    pub fn new(cost: &'a CostModel, mut coords: Vec<f64>, dims: usize) -> Self {
        for (i, x) in coords.iter_mut().enumerate() {
            if let Some(p) = cost.axes.get(i % dims.max(1)).and_then(|a| a.period_ticks) {
                *x = x.rem_euclid(p);
                if *x >= p {
                    *x = 0.0;
                }
            }
        }
        Instance { cost, coords, dims }
    }

    /// Number of nodes.
    pub fn n(&self) -> usize {
        self.coords.len().checked_div(self.dims).unwrap_or(0)
    }

    /// Coordinates of node `i`.
    pub fn node(&self, i: usize) -> &[f64] {
        &self.coords[i * self.dims..(i + 1) * self.dims]
    }

    /// Cost (seconds) between nodes `i` and `j`.
    pub fn c(&self, i: usize, j: usize) -> f64 {
        self.cost.cost_bounded(self.node(i), self.node(j), f64::INFINITY).unwrap_or(f64::INFINITY)
    }

    /// Total cost of visiting `path` in order.
    pub fn path_cost(&self, path: &[usize]) -> f64 {
        path.windows(2).map(|w| self.c(w[0], w[1])).sum()
    }
}
