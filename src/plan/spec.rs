//! Strategy specifications as a plan file stores them (serde): which strategy and its
//! parameters, kept so a plan can be regenerated and an adaptive plan's later passes made.
//! Generating poses from them is each strategy's own module.

use serde::{Deserialize, Serialize};

/// A sampling strategy and its parameters (`"kind"` names it in JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StrategySpec {
    /// Regular steps of θi, θo, φd.
    Grid(GridSpec),
    /// Bins of Rusinkiewicz θh (MERL's √ spacing), θd, φd.
    Rusinkiewicz(RusinkiewiczSpec),
    /// Poses from a CSV file.
    List(ListSpec),
    /// A coarse grid, then passes refining where the measured values change fastest.
    Adaptive(AdaptiveSpec),
    /// The nodes of an RGL `.bsdf` grid of a fitted material (`plan::rgl`).
    Rgl(RglSpec),
    /// A hand-written JSON list of poses (`Plan::load` of a bare array): not filtered, not
    /// ordered, no estimate.
    Poses,
}

impl StrategySpec {
    /// True when the strategy samples the azimuth of incidence too (an anisotropic plan): it
    /// needs a rig that turns the sample or the light about the normal.
    pub fn anisotropic(&self) -> bool {
        match self {
            StrategySpec::Grid(g) => g.anisotropic(),
            StrategySpec::Adaptive(a) => a.coarse.anisotropic(),
            StrategySpec::Rusinkiewicz(r) => r.phi_h_bins.is_some(),
            StrategySpec::List(_) | StrategySpec::Rgl(_) | StrategySpec::Poses => false,
        }
    }

    /// The strategy's name as the CLI spells it.
    pub fn name(&self) -> &'static str {
        match self {
            StrategySpec::Grid(_) => "grid",
            StrategySpec::Rusinkiewicz(_) => "rusinkiewicz",
            StrategySpec::List(_) => "list",
            StrategySpec::Adaptive(_) => "adaptive",
            StrategySpec::Rgl(_) => "rgl",
            StrategySpec::Poses => "poses",
        }
    }
}

/// Grid strategy: θi and θo from 0° to `theta_max_deg` (default: the rig's max_theta_deg) in
/// steps, φd = φo − φi from 0° to 180° in steps (isotropic materials are even in φd). With
/// `in_plane`, only φd ∈ {0°, 180°} (the camera swept through the plane of incidence).
/// Poses with θi = 0 or θo = 0 are taken once (φd does not change them for an isotropic
/// material). Loop order (the "strategy order"): θi outer, θo, then φd.
///
/// With `phi_i_step_deg` the grid is anisotropic (`plan::grid`, "Anisotropic grids"): φi
/// also steps, over [0°, 180°), and φd over [0°, 360°); it needs a rig that can turn the
/// sample (or the light) about the normal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    pub theta_i_step_deg: f64,
    pub theta_o_step_deg: f64,
    pub phi_d_step_deg: f64,
    #[serde(default)]
    pub in_plane: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_max_deg: Option<f64>,
    /// φi step, degrees: an anisotropic grid (none: isotropic, φi = 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi_i_step_deg: Option<f64>,
}

impl GridSpec {
    /// True when the grid steps φi (anisotropic materials).
    pub fn anisotropic(&self) -> bool {
        self.phi_i_step_deg.is_some()
    }
}

impl Default for GridSpec {
    /// The default grid: 10° in θi and θo, 30° in φd, full (not in-plane).
    fn default() -> Self {
        GridSpec {
            theta_i_step_deg: 10.0,
            theta_o_step_deg: 10.0,
            phi_d_step_deg: 30.0,
            in_plane: false,
            theta_max_deg: None,
            phi_i_step_deg: None,
        }
    }
}

/// Rusinkiewicz strategy: one pose at the centre of every (θh, θd, φd) bin, θh ∈ [0°, 90°) in
/// `theta_h_bins` bins of MERL's √ spacing (bin k covers 90°·(k/n)² … 90°·((k+1)/n)², dense at
/// the specular peak), θd ∈ [0°, 90°) and φd ∈ [0°, 180°) uniform. With 90/90/180 bins these are
/// MERL's bins. φh is free for an isotropic material; it is chosen so that φi = 0. Loop order:
/// θh outer, θd, φd.
///
/// With `phi_h_bins` the plan is anisotropic: φh ∈ [0°, 180°) in that many uniform bins too
/// (`plan::rusinkiewicz`, "Anisotropic bins"), the loop innermost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RusinkiewiczSpec {
    pub theta_h_bins: u32,
    pub theta_d_bins: u32,
    pub phi_d_bins: u32,
    /// φh bins over [0°, 180°): an anisotropic plan (none: isotropic, φi = 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi_h_bins: Option<u32>,
}

impl Default for RusinkiewiczSpec {
    fn default() -> Self {
        RusinkiewiczSpec { theta_h_bins: 12, theta_d_bins: 10, phi_d_bins: 8, phi_h_bins: None }
    }
}

/// List strategy: the poses of a CSV file with the header
/// `theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg` (any column order; the φ columns may be left
/// out and are then 0). With `isotropic`, every pose is first rotated about the normal to φi = 0
/// (φo' = φo − φi) — right only for isotropic materials, so it must be asked for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ListSpec {
    pub path: String,
    #[serde(default)]
    pub isotropic: bool,
}

/// Adaptive strategy: pass 1 is the `coarse` grid; each later pass adds poses midway between
/// neighbouring measured poses whose values differ most (in log f), until `passes` passes or
/// `budget` poses in all.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveSpec {
    pub coarse: GridSpec,
    pub passes: u32,
    pub budget: u32,
}

impl Default for AdaptiveSpec {
    fn default() -> Self {
        AdaptiveSpec {
            coarse: GridSpec {
                theta_i_step_deg: 20.0,
                theta_o_step_deg: 20.0,
                phi_d_step_deg: 45.0,
                in_plane: false,
                theta_max_deg: None,
                phi_i_step_deg: None,
            },
            passes: 4,
            budget: 500,
        }
    }
}

/// RGL strategy: one pose per node of the RGL grid (`theta_i` slices at φi = 0, `warp` ×
/// `warp` nodes each) of `material`'s retro-reflection NDF — the fit of a coarse pass or of an
/// earlier run — so that `gonio export RUN --format rgl` with the same resolution finds a
/// sample at every reachable node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RglSpec {
    pub material: gonio_brdf::Material,
    pub theta_i: u32,
    pub warp: u32,
}
