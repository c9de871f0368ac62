//! The patch forward model in the fit: per observation, the nodes of the order its pose needs
//! (`gonio_brdf::patch`, chosen with the current material against a tolerance of a tenth of the
//! sample's σ), the geometric factor of the diffuse term, the samples whose patch effect
//! |measured − point value| exceeds their noise, and the run's geometry from its stored config
//! and calibration. The optimizer is `mod`'s; the functional itself is gonio-brdf's.

use std::collections::BTreeMap;

use glam::DVec3;
use gonio_brdf::patch::{Node, Order};
use gonio_brdf::{Brdf, PatchGeometry, PatchWeight};
use serde::{Deserialize, Serialize};

use super::problem::Observations;
use crate::measure::PatchEstimate;

/// An order's error may be this fraction of the sample's σ (adds ≤ 1 % to its variance).
pub const ORDER_TOLERANCE: f64 = 0.1;

/// The patch weight of the controller's estimate (`measure::patch`).
pub fn weight_of(estimate: PatchEstimate) -> PatchWeight {
    match estimate {
        PatchEstimate::Centre => PatchWeight::Centre,
        PatchEstimate::Mean => PatchWeight::Mean,
    }
}

/// The geometry of a run from its stored config (`[sample] size_mm`, the light's and camera's
/// `distance_mm`), the engine's patch estimate and the white pose of its calibration; `None`
/// when the run stores no config (then the fit uses point values). Errors name the run.
pub fn run_geometry(store: &crate::store::RunStore) -> Result<Option<PatchGeometry>, String> {
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", store.path().display());
    let info = store.info().map_err(|e| at(&e))?;
    if info.config_toml.trim().is_empty() {
        return Ok(None);
    }
    let origin = format!("{} (stored config)", store.path().display());
    let config = crate::config::RigConfig::from_toml_str(&info.config_toml, &origin)
        .map_err(|e| e.to_string())?;
    // A run split into cells (`measure::cells`): each sample is the mean over its cell.
    let cells = config.measure.cells.max(1);
    let (edge, weight) = if cells > 1 {
        (config.sample.size_mm / f64::from(cells), PatchWeight::Mean)
    } else {
        (config.sample.size_mm, weight_of(crate::measure::BracketPolicy::default().patch_estimate))
    };
    let geometry =
        PatchGeometry::new(edge, config.light.distance_mm, config.camera.distance_mm, weight)
            .map_err(|e| at(&e))?;
    let calibration = store.calibration::<crate::measure::Calibration>().map_err(|e| at(&e))?;
    Ok(Some(match calibration {
        Some(c) => geometry.with_white(c.white_pose.wi()),
        None => geometry,
    }))
}

/// The forward model's nodes of every observation (compressed rows: observation i owns
/// nodes `offsets[i]..offsets[i + 1]`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PatchNodes {
    pub offsets: Vec<usize>,
    pub wi: Vec<DVec3>,
    pub wo: Vec<DVec3>,
    pub weight: Vec<f64>,
    /// M[1] per observation: the sum of its node weights (the diffuse term's factor).
    pub gamma: Vec<f64>,
    pub orders: Vec<Order>,
}

/// The patch check of one observation at the chosen order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Check {
    /// |M[f] − f(ωi, ωo)| per channel, 1/sr: what a point-value fit would get wrong.
    pub model_error: [f64; 3],
    /// No order met the tolerance (Gauss 12 was taken).
    pub unresolved: bool,
}

impl PatchNodes {
    fn from_orders(
        geometry: &PatchGeometry,
        obs: &Observations,
        order: impl Fn(usize) -> Order,
    ) -> Self {
        let mut nodes: Vec<Node> = Vec::with_capacity(obs.len());
        let mut out = PatchNodes { offsets: vec![0], ..Default::default() };
        for i in 0..obs.len() {
            let o = order(i);
            let start = nodes.len();
            geometry.nodes(obs.wi[i], obs.wo[i], o, &mut nodes);
            out.gamma.push(nodes[start..].iter().map(|n| n.weight).sum());
            out.offsets.push(nodes.len());
            out.orders.push(o);
        }
        out.wi = nodes.iter().map(|n| n.wi).collect();
        out.wo = nodes.iter().map(|n| n.wo).collect();
        out.weight = nodes.iter().map(|n| n.weight).collect();
        out
    }

    /// Point values with the geometric factor at every observation (the multi-start search).
    pub fn point(geometry: &PatchGeometry, obs: &Observations) -> Self {
        Self::from_orders(geometry, obs, |_| Order::Point)
    }

    /// The order each observation's pose needs for `material` (tolerance
    /// [`ORDER_TOLERANCE`]·σ), and each one's patch check.
    pub fn chosen(
        geometry: &PatchGeometry,
        obs: &Observations,
        material: &dyn Brdf,
    ) -> (Self, Vec<Check>) {
        let choices: Vec<_> = (0..obs.len())
            .map(|i| {
                let tol = obs.sigma[i].map(|s| ORDER_TOLERANCE * s);
                geometry.choose(material, obs.wi[i], obs.wo[i], tol)
            })
            .collect();
        let checks = choices
            .iter()
            .map(|c| Check {
                model_error: std::array::from_fn(|k| (c.value[k] - c.point[k]).abs()),
                unresolved: c.unresolved,
            })
            .collect();
        (Self::from_orders(geometry, obs, |i| choices[i].order), checks)
    }

    /// The measured value of an achromatic lobe (its channel 0) at every observation:
    /// Σ_q w_q S(node q), the nodes evaluated in one batch.
    pub fn apply(&self, lobe: &dyn Brdf) -> Vec<f64> {
        let mut v = vec![[0.0; 3]; self.wi.len()];
        lobe.eval_batch(&self.wi, &self.wo, &mut v);
        self.offsets
            .windows(2)
            .map(|r| (r[0]..r[1]).map(|q| self.weight[q] * v[q][0]).sum())
            .collect()
    }
}

/// A sample whose patch effect exceeds its noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlaggedSample {
    pub plan_index: u32,
    /// max over channels of |M[f] − f(ωi, ωo)|/σ for the fitted material.
    pub model_error_sigma: f64,
    /// The order its value was modelled at.
    pub order: String,
}

/// The `patch` table of fit.json: the forward model the fit compared the data with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatchReport {
    pub patch_edge_mm: f64,
    pub light_distance_mm: f64,
    pub camera_distance_mm: f64,
    /// The controller's patch estimate: `centre` or `mean`.
    pub estimate: String,
    /// Each order's error is within this fraction of the sample's σ.
    pub tolerance_sigma: f64,
    /// Observations per order (`point`, `curvature`, `gauss-3`, …).
    pub orders: BTreeMap<String, usize>,
    /// Observations where no order met the tolerance (modelled at Gauss 12).
    pub unresolved: usize,
    /// Re-fits after the multi-start search (orders chosen at the optimum, the model re-fitted
    /// from it, until the orders settle).
    #[serde(default)]
    pub refits: usize,
    /// Samples whose patch effect |M[f] − f| exceeds their σ for the fitted material: their
    /// value is not the BRDF at their angles; the fit models them, a point-value reader
    /// would not.
    pub n_flagged: usize,
    pub flagged: Vec<FlaggedSample>,
}

impl PatchReport {
    pub fn new(geometry: &PatchGeometry, obs: &Observations, checks: &[Check]) -> Self {
        let [edge, light, camera] = geometry.lengths_mm();
        let mut orders = BTreeMap::new();
        let mut flagged = Vec::new();
        let nodes = obs.patch.as_ref();
        for (i, check) in checks.iter().enumerate() {
            let order = nodes.map_or(Order::Point, |n| n.orders[i]).name();
            *orders.entry(order.clone()).or_insert(0) += 1;
            let ratio =
                (0..3).map(|c| check.model_error[c] / obs.sigma[i][c]).fold(0.0f64, f64::max);
            if ratio > 1.0 {
                let plan_index = obs.plan_index[i];
                flagged.push(FlaggedSample { plan_index, model_error_sigma: ratio, order });
            }
        }
        PatchReport {
            patch_edge_mm: edge,
            light_distance_mm: light,
            camera_distance_mm: camera,
            estimate: match geometry.weight() {
                PatchWeight::Centre => "centre".into(),
                PatchWeight::Mean => "mean".into(),
            },
            tolerance_sigma: ORDER_TOLERANCE,
            orders,
            unresolved: checks.iter().filter(|c| c.unresolved).count(),
            refits: 0,
            n_flagged: flagged.len(),
            flagged,
        }
    }
}
