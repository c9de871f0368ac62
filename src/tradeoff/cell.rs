//! One cell of the study: capture a plan on the in-process simulator (inside the study's paused
//! runtime), fit the run, and measure the fit against the truth. Every failure — capture, store,
//! fit — becomes the row's `fit_status`, never an error of the study. Its run files are
//! scratch: written to survive a kill, not a power cut (`capture_run`). Choosing the plan is
//! `budget`'s; writing rows out is `report`'s.

use std::path::{Path, PathBuf};
use std::time::Instant;

use gonio_brdf::Material;

use super::truth::{param_errors, ParamErrors};
use super::{CellStatus, StudyRow};
use crate::accuracy::{rms_relative_error, sample_error};
use crate::config::RigConfig;
use crate::engine::{capture, CaptureJob, JobControl, Outcome, Summary};
use crate::fit::{fit, ModelChoice};
use crate::plan::Plan;
use crate::pose::Pose;
use crate::rig::Rig;
use crate::sample::Sample;
use crate::store::RunStore;

/// What one cell measures.
pub struct Cell<'a> {
    /// The rig (port `sim`) with `sim.material` and `sim.seed` already set for this cell.
    pub config: RigConfig,
    pub plan: &'a Plan,
    pub truth: &'a Material,
    pub model: ModelChoice,
    pub validation: &'a [Pose],
    /// Run file to write (replaced if it exists).
    pub run_path: PathBuf,
    /// The row with its identifying fields (strategy, budget, roughness, repeat) filled in.
    pub row: StudyRow,
}

/// Removes a run file and its SQLite companions left by an earlier study in the same place.
fn remove_run(path: &Path) -> Result<(), String> {
    crate::store::remove_run_files(path).map_err(|e| e.to_string())
}

/// Captures `plan` on the in-process simulator `config` describes into `run_path` (replacing
/// an earlier run there) and reads the samples back; every failure is a message. A scratch
/// run: its commits survive a kill, not a power cut (`Durability::ProcessCrash`, no fsync per
/// pose); a study killed mid-capture leaves the run `running`, which a re-run recaptures
/// (`cells::kept` keeps completed runs only).
pub(super) async fn capture_run(
    config: &RigConfig,
    plan: &Plan,
    run_path: &Path,
    label: String,
) -> Result<(Summary, Vec<Sample>), String> {
    remove_run(run_path)?;
    let mut rig = Rig::open(config).await.map_err(|e| format!("opening the rig: {e}"))?;
    let job = CaptureJob {
        plan: plan.clone(),
        out: run_path.to_path_buf(),
        label,
        resume: false,
        durability: crate::store::Durability::ProcessCrash,
    };
    let (tx, _) = tokio::sync::broadcast::channel(16);
    let summary =
        capture(&mut rig, &job, &JobControl::new(), &tx).await.map_err(|e| e.to_string())?;
    drop(rig);
    let samples = RunStore::open(run_path)
        .and_then(|s| s.samples())
        .map_err(|e| format!("reading the run: {e}"))?;
    Ok((summary, samples))
}

/// Captures, fits and measures one cell; the row comes back whatever happens.
pub async fn measure(cell: Cell<'_>) -> StudyRow {
    let t0 = Instant::now();
    let mut row = cell.row;
    let label = cell.config.sim.material.clone();
    let outcome = capture_run(&cell.config, cell.plan, &cell.run_path, label).await;
    let (summary, samples) = match outcome {
        Ok(x) => x,
        Err(e) => {
            row.status = CellStatus::CaptureFailed;
            row.fit_status = format!("capture failed: {e}");
            row.wall_s = t0.elapsed().as_secs_f64();
            return row;
        }
    };
    row.poses = summary.done;
    row.rig_s = summary.rig_time_s;
    let se = sample_error(&samples, cell.truth).rms_relative;
    row.sample_rms_error = se.is_finite().then_some(se);
    if summary.outcome != Outcome::Completed {
        row.status = CellStatus::CaptureIncomplete;
        row.fit_status =
            format!("capture {}: {}/{} poses", summary.outcome, summary.done, summary.total);
    } else {
        match fit(&samples, cell.model) {
            Ok(o) => {
                let e = rms_relative_error(&o.material, cell.truth, cell.validation);
                row.rms_error = e.is_finite().then_some(e);
                row.params = param_errors(&o.material, cell.truth);
                row.fit_model = o.report.model.clone();
                (row.status, row.fit_status) = if e.is_finite() {
                    (CellStatus::Ok, "ok".into())
                } else {
                    let why = "fit gave a material with no finite error on the validation set";
                    (CellStatus::NoError, why.into())
                };
            }
            Err(e) => {
                row.params = ParamErrors::default();
                row.status = CellStatus::FitFailed;
                row.fit_status = format!("fit failed: {e}");
            }
        }
    }
    row.wall_s = t0.elapsed().as_secs_f64();
    row
}
