//! The RGL strategy: poses at the nodes of an RGL `.bsdf` grid (Dupuy & Jakob 2018): for each
//! θi slice (at φi = 0), the N × N value grid through the VNDF warp of a fitted material's
//! retro-reflection NDF, so that a `.bsdf` exported from the run needs no resampling. The grid
//! is `gonio_brdf::rgl`'s; reachability and ordering are the planner's (`plan`).

use gonio_brdf::rgl::{Grid, RglResolution};

use super::bounds::{check_pose_count, check_u32};
use super::spec::RglSpec;
use super::PlanError;
use crate::pose::Pose;

/// The grid of a spec (its material's NDF at its resolution).
pub fn grid(spec: &RglSpec) -> Result<Grid, PlanError> {
    check_u32("theta_i", spec.theta_i, 2, 64)?;
    check_u32("warp", spec.warp, 2, 128)?;
    let count = f64::from(spec.theta_i) * f64::from(spec.warp) * f64::from(spec.warp);
    check_pose_count("rgl", "one pose per node", count)?;
    spec.material
        .validate("rgl strategy")
        .map_err(|e| PlanError::BadSpec { field: "material".into(), message: e.to_string() })?;
    let res = RglResolution {
        theta_i: spec.theta_i as usize,
        warp: spec.warp as usize,
        ..RglResolution::default()
    };
    let d = gonio_brdf::rgl::ndf::retro_ndf(&spec.material);
    Grid::new(&d, res)
        .map_err(|e| PlanError::BadSpec { field: "rgl".into(), message: e.to_string() })
}

/// The nodes' poses in strategy order (θi slice outer, then the grid's rows and columns),
/// nodes whose ωo lies below the horizon left out, and repeats (the warp's clamped edges map
/// several nodes to one direction) taken once.
pub fn poses(spec: &RglSpec) -> Result<Vec<Pose>, PlanError> {
    let g = grid(spec)?;
    let mut out: Vec<Pose> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for k in 0..g.res.theta_i {
        for j in 0..g.res.warp {
            for i in 0..g.res.warp {
                let n = g.node(k, i, j);
                if n.wo.z <= 1e-9 {
                    continue;
                }
                let p = Pose::from_dirs(n.wi, n.wo);
                let key =
                    [p.theta_i_deg, p.theta_o_deg, p.phi_o_deg].map(|a| (a * 1e6).round() as i64);
                if seen.insert(key) {
                    out.push(p);
                }
            }
        }
    }
    Ok(out)
}
