//! The cells study's kept run files: whether the run file at a capture's path is a complete
//! capture of the same plan with the same rig config and label (material, cells, geometry,
//! seed — whatever the file stores, compared as stored, never guessed from the file's name),
//! so that a re-run into the same directory rescores it instead of capturing again. Owns that
//! check and reading the kept run back; capturing is `cell::capture_run`'s, scoring `cells`'.

use std::path::Path;

use crate::config::RigConfig;
use crate::plan::Plan;
use crate::sample::Sample;
use crate::store::{RunStatus, RunStore};

/// What a capture gave the study: its poses, rig time and samples (every cell).
#[derive(Clone, Debug)]
pub struct Captured {
    pub poses: usize,
    pub rig_s: f64,
    pub samples: Vec<Sample>,
}

/// Where a capture's samples came from (`CellsRow::run`).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub enum RunSource {
    /// Captured now, no run file there before.
    #[default]
    Captured,
    /// A kept run file of the same capture, rescored.
    Kept,
    /// Captured now, replacing the run file there, which was not this capture's complete
    /// run: why.
    Replaced(String),
}

impl RunSource {
    /// "new", "kept" or "new: <why the kept run was not used>".
    pub fn text(&self) -> String {
        match self {
            RunSource::Captured => "new".into(),
            RunSource::Kept => "kept".into(),
            RunSource::Replaced(why) => format!("new: {why}"),
        }
    }
}

/// The kept run at `path` when it is a complete capture of `plan` with `config` and `label`
/// (its samples and rig time); otherwise why not (`Err(None)`: no file there).
pub fn kept_run(
    path: &Path,
    config: &RigConfig,
    plan: &Plan,
    label: &str,
) -> Result<Captured, Option<String>> {
    if !path.exists() {
        return Err(None);
    }
    check(path, config, plan, label).map_err(|why| Some(format!("kept run {why}")))
}

fn check(path: &Path, config: &RigConfig, plan: &Plan, label: &str) -> Result<Captured, String> {
    let store = RunStore::open(path).map_err(|e| format!("unreadable ({e})"))?;
    let info = store.info().map_err(|e| format!("unreadable ({e})"))?;
    if info.status != RunStatus::Completed {
        return Err(format!("incomplete (status {})", info.status));
    }
    if info.material_label != label {
        return Err(format!("of another material label ({:?})", info.material_label));
    }
    let differs = config_differences(&info.config_toml, config)?;
    if !differs.is_empty() {
        return Err(format!("of another config ({})", differs.join(", ")));
    }
    let plan_json = store.plan_json().map_err(|e| format!("unreadable ({e})"))?;
    if plan_json != plan.to_json() {
        return Err("of another plan".into());
    }
    let done = store.measured_count().map_err(|e| format!("unreadable ({e})"))? as usize;
    let (poses, rig_s) = finished(&store)?;
    if poses != done {
        return Err(format!("inconsistent ({done} poses stored, {poses} finished)"));
    }
    let samples = store.samples().map_err(|e| format!("unreadable ({e})"))?;
    Ok(Captured { poses, rig_s, samples })
}

/// The poses and rig time the capture's one session finished with (its "finished" event).
fn finished(store: &RunStore) -> Result<(usize, f64), String> {
    let events = store.events().map_err(|e| format!("unreadable ({e})"))?;
    let mut ends = events.iter().filter(|e| e.kind == "finished");
    let end = match (ends.next(), ends.next()) {
        (Some(e), None) => e,
        (None, _) => return Err("without a finished record".into()),
        (Some(_), Some(_)) => return Err("of more than one session (resumed)".into()),
    };
    let done = end.data.get("done").and_then(|v| v.as_u64());
    let rig_s = end.data.get("rig_time_s").and_then(|v| v.as_f64());
    match (end.message.as_str(), done, rig_s) {
        ("completed", Some(done), Some(rig_s)) => Ok((done as usize, rig_s)),
        _ => Err(format!("with a finished record of another kind ({})", end.message)),
    }
}

/// The `[section].key`s in which the stored config text differs from `config` (empty: the
/// same config).
fn config_differences(stored_toml: &str, config: &RigConfig) -> Result<Vec<String>, String> {
    let stored: RigConfig =
        toml::from_str(stored_toml).map_err(|e| format!("with an unreadable config ({e})"))?;
    if stored == *config {
        return Ok(Vec::new());
    }
    let table = |c: &RigConfig| toml::Table::try_from(c).map_err(|e| e.to_string());
    let (old, new) = (table(&stored)?, table(config)?);
    let mut out = Vec::new();
    let keys = old.keys().chain(new.keys().filter(|k| !old.contains_key(*k)));
    for k in keys {
        match (old.get(k), new.get(k)) {
            (Some(toml::Value::Table(a)), Some(toml::Value::Table(b))) => {
                let inner = a.keys().chain(b.keys().filter(|x| !a.contains_key(*x)));
                out.extend(inner.filter(|x| a.get(*x) != b.get(*x)).map(|x| format!("{k}.{x}")));
            }
            (a, b) if a != b => out.push(k.clone()),
            _ => {}
        }
    }
    if out.is_empty() {
        out.push("a value".into());
    }
    Ok(out)
}

/// The capture of `plan` with `config` into `path`: the kept run there when it is this
/// capture's complete run, else captured afresh on the simulator (replacing the file) in `rt`.
pub(super) fn capture_or_keep(
    rt: &tokio::runtime::Runtime,
    config: &RigConfig,
    plan: &Plan,
    path: &Path,
    label: &str,
) -> (Result<Captured, String>, RunSource) {
    let source = match kept_run(path, config, plan, label) {
        Ok(kept) => return (Ok(kept), RunSource::Kept),
        Err(None) => RunSource::Captured,
        Err(Some(why)) => RunSource::Replaced(why),
    };
    let captured = rt
        .block_on(crate::tradeoff::cell::capture_run(config, plan, path, label.to_string()))
        .map(|(summary, samples)| Captured {
            poses: summary.done,
            rig_s: summary.rig_time_s,
            samples,
        });
    (captured, source)
}
