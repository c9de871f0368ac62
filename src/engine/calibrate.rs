//! The white-reference step of a run: mount (simulator) or ask for (hardware) the white
//! reference, move to the calibration pose, measure it, restore the sample. Owns the choice of
//! calibration pose; the radiometry is `measure::calibrate`.

use crate::measure::{self, BracketPolicy, Calibration, DarkCache};
use crate::pose::Pose;
use crate::rig::{Rig, RigError};

use super::EngineError;

/// Where the white reference is measured: light 30° off the normal, camera on the normal —
/// far from the specular direction, well inside every limit of the default rig.
pub const WHITE_POSE: Pose = Pose { theta_i_deg: 30.0, phi_i_deg: 0.0, theta_o_deg: 0.0, phi_o_deg: 0.0 };

/// Measures the white reference and returns the calibration. On the simulator the white
/// reference is mounted through its API and the sample put back afterwards; on hardware the
/// user is asked (on stderr/stdin) to place it, and to put the sample back.
pub async fn white_reference(
    rig: &mut Rig,
    policy: &BracketPolicy,
    darks: &mut DarkCache,
) -> Result<Calibration, EngineError> {
    let albedo = rig.config().sample.white_reference_albedo;
    swap_white(rig, true)?;
    let settled = rig.move_to(&WHITE_POSE, None).await?;
    let (camera, mut light) = rig.optics();
    let result =
        measure::calibrate(camera, &mut light, policy, darks, settled.actual, [albedo; 3], [0.0; 3]).await;
    swap_white(rig, false)?;
    let (cal, _) = result?;
    Ok(cal)
}

fn swap_white(rig: &mut Rig, white: bool) -> Result<(), EngineError> {
    match rig.sim() {
        Some(sim) => {
            let what = if white { "white-reference".to_string() } else { rig.config().sim.material.clone() };
            sim.mount_resolved(&what).map_err(|e| EngineError::Rig(RigError::Sim(e.to_string())))
        }
        None => {
            let what = if white { "the white reference" } else { "the sample" };
            eprintln!("gonio: place {what} on the stage and press Enter");
            let mut line = String::new();
            std::io::stdin().read_line(&mut line).map_err(|e| EngineError::Io(e.to_string()))?;
            Ok(())
        }
    }
}
