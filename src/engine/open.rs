//! Opening a job's run file: a new run is created under a temporary name and linked into place
//! only once its creation is durable, so a process killed while creating it never leaves a
//! half-made file at `--out` (resume then finds either no run or a complete one); a resumed run
//! is opened with its own plan. Owns no schema (store) and no loop (run).

use std::path::{Path, PathBuf};

use super::{CaptureJob, EngineError};
use crate::plan::Plan;
use crate::rig::Rig;
use crate::store::{RunInfo, RunStore, StoreError};

/// Creates the run file, or opens it to resume (its own plan then wins, with the poses
/// adaptive passes appended).
pub(super) fn open_store(rig: &Rig, job: &CaptureJob) -> Result<(RunStore, Plan), EngineError> {
    if job.resume {
        let store = RunStore::open(&job.out)?;
        let mut plan = Plan::from_json_str(&store.plan_json()?, &job.out.display().to_string())
            .map_err(|e| EngineError::Plan(e.to_string()))?;
        plan.poses = store.plan_poses()?;
        return Ok((store, plan));
    }
    let config_toml = toml::to_string(rig.config()).map_err(|e| EngineError::Io(e.to_string()))?;
    let info = RunInfo {
        material_label: job.label.clone(),
        config_toml,
        plan_json: job.plan.to_json(),
        plan_poses: job.plan.poses.clone(),
    };
    Ok((create_atomically(&job.out, &info)?, job.plan.clone()))
}

/// `RunStore::create` at a temporary name beside `out`, closed (SQLite folds its WAL into the
/// file), hard-linked to `out` (fails if anything is there) and reopened. A kill at any
/// instant leaves at most a stray `.NAME.creating.PID` file, never a partial run at `out`.
fn create_atomically(out: &Path, info: &RunInfo) -> Result<RunStore, EngineError> {
    if out.exists() {
        return Err(StoreError::AlreadyExists { path: out.to_path_buf() }.into());
    }
    let tmp = temp_name(out);
    for p in sqlite_files(&tmp) {
        let _ = std::fs::remove_file(p); // a stale one of a reused PID
    }
    drop(RunStore::create(&tmp, info)?);
    let linked = std::fs::hard_link(&tmp, out);
    for p in sqlite_files(&tmp) {
        let _ = std::fs::remove_file(p);
    }
    match linked {
        Ok(()) => Ok(RunStore::open(out)?),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            Err(StoreError::AlreadyExists { path: out.to_path_buf() }.into())
        }
        Err(source) => {
            Err(StoreError::Io { path: out.to_path_buf(), doing: "creating the run file", source }
                .into())
        }
    }
}

fn temp_name(out: &Path) -> PathBuf {
    let name = out.file_name().map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    out.with_file_name(format!(".{name}.creating.{}", std::process::id()))
}

fn sqlite_files(p: &Path) -> [PathBuf; 3] {
    let side = |s: &str| {
        let mut o = p.as_os_str().to_owned();
        o.push(s);
        PathBuf::from(o)
    };
    [p.to_path_buf(), side("-wal"), side("-shm")]
}
