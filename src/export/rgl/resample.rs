//! A run's samples onto an RGL grid: each node takes the nearest measured sample within a
//! radius in (θi, θo, φd), carried from the sample's angles to the node's by the run's fit
//! (value × f_fit(node)/f_fit(sample)); nodes with no sample that near take the fit itself.
//! Owns the matching rule and its counts; the grid is `grid`'s, the fit `fit`'s.

use std::collections::HashMap;

use gonio_brdf::coords::to_isotropic;
use gonio_brdf::Brdf;
use serde::Serialize;

use crate::sample::Sample;
use gonio_brdf::rgl::Node;

/// What went into a `.bsdf` made from a run (its sidecar's `rgl_source.fill`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RglFill {
    /// Nodes of the value grid whose values were computed (distinct φi slices × θi slices ×
    /// N × N; the full φi range's last slice repeats the first).
    pub nodes: usize,
    /// Nodes whose ωo lies below the horizon (they store 0).
    pub nodes_below_horizon: usize,
    /// Nodes from a measured sample within the radius.
    pub nodes_from_samples: usize,
    /// Nodes filled from the fit (no sample within the radius): the gaps.
    pub nodes_from_fit: usize,
    /// Samples offered / left out (no detected value, `Sample::is_detection`: occluded,
    /// saturated, no value, under the noise floor — the fit fills their nodes; not finite).
    pub samples_offered: usize,
    pub samples_excluded: usize,
    /// The matching radius, degrees in each of θi, θo, φd.
    pub radius_deg: f64,
}

/// Index of usable samples by their (θi, θo, φd) cell of `radius` degrees.
struct Index<'a> {
    cells: HashMap<(i64, i64, i64), Vec<usize>>,
    keys: Vec<[f64; 3]>,
    samples: Vec<&'a Sample>,
    radius: f64,
}

fn key(wi: glam::DVec3, wo: glam::DVec3) -> [f64; 3] {
    let (ti, to, pd) = to_isotropic(wi, wo);
    [ti.to_degrees(), to.to_degrees(), pd.to_degrees()]
}

impl<'a> Index<'a> {
    fn new(samples: &'a [Sample], radius: f64, fill: &mut RglFill) -> Self {
        let mut ix = Index { cells: HashMap::new(), keys: vec![], samples: vec![], radius };
        for s in samples {
            let bad = !s.is_detection()
                || !s.brdf.iter().all(|v| v.is_finite())
                || !s.measured.is_finite();
            if bad {
                fill.samples_excluded += 1;
                continue;
            }
            let k = key(s.measured.wi(), s.measured.wo());
            let (cell, at) = (ix.cell(k), ix.samples.len());
            ix.cells.entry(cell).or_default().push(at);
            ix.keys.push(k);
            ix.samples.push(s);
        }
        ix
    }

    fn cell(&self, k: [f64; 3]) -> (i64, i64, i64) {
        let c = |v: f64| (v / self.radius).floor() as i64;
        (c(k[0]), c(k[1]), c(k[2]))
    }

    /// The nearest sample within the radius in each coordinate (φd is folded into [0, 180]).
    fn nearest(&self, k: [f64; 3]) -> Option<&'a Sample> {
        let (a, b, c) = self.cell(k);
        let mut best: Option<(f64, usize)> = None;
        for da in -1..=1 {
            for db in -1..=1 {
                for dc in -1..=1 {
                    for &i in self.cells.get(&(a + da, b + db, c + dc)).into_iter().flatten() {
                        let q = self.keys[i];
                        let d = [k[0] - q[0], k[1] - q[1], k[2] - q[2]];
                        if d.iter().any(|x| x.abs() > self.radius) {
                            continue;
                        }
                        let d2 = d.iter().map(|x| x * x).sum::<f64>();
                        if best.is_none_or(|(b, _)| d2 < b) {
                            best = Some((d2, i));
                        }
                    }
                }
            }
        }
        best.map(|(_, i)| self.samples[i])
    }
}

/// Node values from a run's samples and its fit (see the module doc), counting as it goes.
pub struct Resampler<'a> {
    index: Index<'a>,
    fit: &'a dyn Brdf,
    /// The counts so far (`nodes_below_horizon` is the caller's to set).
    pub fill: RglFill,
}

impl<'a> Resampler<'a> {
    pub fn new(samples: &'a [Sample], fit: &'a dyn Brdf, radius_deg: f64) -> Self {
        let mut fill = RglFill { samples_offered: samples.len(), radius_deg, ..Default::default() };
        let index = Index::new(samples, radius_deg.max(1e-6), &mut fill);
        Self { index, fit, fill }
    }

    /// f at a node above the horizon.
    pub fn value(&mut self, n: &Node) -> [f64; 3] {
        let model = self.fit.eval(n.wi, n.wo);
        match self.index.nearest(key(n.wi, n.wo)) {
            Some(s) => {
                self.fill.nodes_from_samples += 1;
                let at_sample = self.fit.eval(s.measured.wi(), s.measured.wo());
                [0, 1, 2].map(|ch| {
                    if at_sample[ch] > 0.0 {
                        s.brdf[ch] * model[ch] / at_sample[ch]
                    } else {
                        s.brdf[ch]
                    }
                })
            }
            None => {
                self.fill.nodes_from_fit += 1;
                model
            }
        }
    }
}
