//! The cells study's kept run files: whether the run file at a capture's path is a complete
//! capture of the same plan with the same rig config, label and material (its parameters as
//! the capture recorded them in the run, so an edited material file under the same path is no
//! match; cells, geometry, seed — whatever the file stores, compared as stored, never guessed
//! from the file's name) and measured by the same revision of the measurement code
//! (`measure::REVISION`), so that a re-run into the same directory rescores it instead of
//! capturing again. Owns that check, the material and revision records and reading the kept
//! run back; capturing is `cell::capture_run`'s, scoring `cells`'.

use std::path::Path;

use gonio_brdf::Material;
use serde_json::{json, Value};

use crate::config::RigConfig;
use crate::plan::Plan;
use crate::sample::Sample;
use crate::store::{RunStatus, RunStore, StoredEvent};

/// The kind of the event that records, in a run the study captured, the material the
/// simulator mounted: `{"spec": sim.material, "material": its parameters}`.
pub const MATERIAL_EVENT: &str = "material";

/// The kind of the event that records, in a run the study captured, the revision of the
/// measurement code that made its samples: `{"revision": measure::REVISION}`.
pub const REVISION_EVENT: &str = "measure_revision";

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
    /// A kept run file of the same capture, rescored, that does not record the measurement
    /// code's revision (captured by gonio before `measure::REVISION`): its samples may be of
    /// older code.
    KeptRevisionUnknown,
    /// Captured now, replacing the run file there, which was not this capture's complete
    /// run: why.
    Replaced(String),
}

impl RunSource {
    /// "new", "kept", "kept (revision not recorded)" or "new: <why the kept run was not
    /// used>".
    pub fn text(&self) -> String {
        match self {
            RunSource::Captured => "new".into(),
            RunSource::Kept => "kept".into(),
            RunSource::KeptRevisionUnknown => "kept (revision not recorded)".into(),
            RunSource::Replaced(why) => format!("new: {why}"),
        }
    }
}

/// The kept run at `path` when it is a complete capture of `plan` with `config`, `label` and
/// `material` (what `config`'s `sim.material` resolves to now; `built_in`: defined by gonio's
/// code, a preset or the study's own glossy file) by this `measure::REVISION`: its samples and
/// rig time, and whether it records its revision ([`RunSource::Kept`]) or not
/// ([`RunSource::KeptRevisionUnknown`]); otherwise why not (`Err(None)`: no file there).
pub fn kept_run(
    path: &Path,
    config: &RigConfig,
    plan: &Plan,
    label: &str,
    material: (&Material, bool),
) -> Result<(Captured, RunSource), Option<String>> {
    if !path.exists() {
        return Err(None);
    }
    check(path, config, plan, label, material).map_err(|why| Some(format!("kept run {why}")))
}

fn check(
    path: &Path,
    config: &RigConfig,
    plan: &Plan,
    label: &str,
    (material, built_in): (&Material, bool),
) -> Result<(Captured, RunSource), String> {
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
    let events = store.events().map_err(|e| format!("unreadable ({e})"))?;
    let differs = material_differences(&events, path, &config.sim.material, material, built_in)?;
    if !differs.is_empty() {
        return Err(format!(
            "of another material than sim.material = {:?} is now ({})",
            config.sim.material,
            differs.join(", ")
        ));
    }
    let plan_json = store.plan_json().map_err(|e| format!("unreadable ({e})"))?;
    if plan_json != plan.to_json() {
        return Err("of another plan".into());
    }
    let source = match recorded_revision(&events)? {
        Some(revision) if revision != crate::measure::REVISION => {
            return Err(format!(
                "measured by another revision of the measurement code (measure::REVISION \
                 {revision} → {})",
                crate::measure::REVISION
            ))
        }
        Some(_) => RunSource::Kept,
        None => RunSource::KeptRevisionUnknown,
    };
    let done = store.measured_count().map_err(|e| format!("unreadable ({e})"))? as usize;
    let (poses, rig_s) = finished(&events)?;
    if poses != done {
        return Err(format!("inconsistent ({done} poses stored, {poses} finished)"));
    }
    let samples = store.samples().map_err(|e| format!("unreadable ({e})"))?;
    Ok((Captured { poses, rig_s, samples }, source))
}

/// The measurement code's revision the run recorded ([`REVISION_EVENT`]; `None`: no record, a
/// run of gonio before `measure::REVISION`).
fn recorded_revision(events: &[StoredEvent]) -> Result<Option<u32>, String> {
    let Some(record) = events.iter().rev().find(|e| e.kind == REVISION_EVENT) else {
        return Ok(None);
    };
    let revision = record.data.get("revision").and_then(Value::as_u64);
    match revision.and_then(|r| u32::try_from(r).ok()) {
        Some(r) => Ok(Some(r)),
        None => Err(format!("with an unreadable {REVISION_EVENT} record ({})", record.data)),
    }
}

/// The poses and rig time the capture's one session finished with (its "finished" event).
fn finished(events: &[StoredEvent]) -> Result<(usize, f64), String> {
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
    let value = |c: &RigConfig| serde_json::to_value(c).map_err(|e| e.to_string());
    let mut found = Vec::new();
    differences("", &value(&stored)?, &value(config)?, &mut found);
    let mut out: Vec<String> = found.into_iter().map(|d| d.key).collect();
    if out.is_empty() {
        out.push("a value".into());
    }
    Ok(out)
}

/// The parameters in which the material the run recorded ([`MATERIAL_EVENT`]) differs from
/// `material`, each as `key old → new` (empty: the same material). A run of an earlier gonio
/// records none: its material is taken as the same when it is `built_in` (a preset or the
/// study's glossy, defined by gonio's code) or a file last written before the run file was, as
/// the label check then did.
fn material_differences(
    events: &[StoredEvent],
    path: &Path,
    spec: &str,
    material: &Material,
    built_in: bool,
) -> Result<Vec<String>, String> {
    let Some(record) = events.iter().rev().find(|e| e.kind == MATERIAL_EVENT) else {
        if built_in {
            return Ok(Vec::new());
        }
        return match written_after(spec, path) {
            Some(false) => Ok(Vec::new()),
            Some(true) => Err(format!(
                "without a record of its material's parameters, its material file {spec:?} \
                 written since"
            )),
            None => Err("without a record of its material's parameters".into()),
        };
    };
    let now = serde_json::to_value(material).map_err(|e| e.to_string())?;
    let stored = &record.data["material"];
    let mut found = Vec::new();
    differences("", stored, &now, &mut found);
    let text = |v: &Option<Value>| v.as_ref().map_or("(none)".to_string(), Value::to_string);
    Ok(found.iter().map(|d| format!("{} {} → {}", d.key, text(&d.old), text(&d.new))).collect())
}

/// Whether the material file `spec` was written after the run file `run` (`None` when a time
/// cannot be read).
fn written_after(spec: &str, run: &Path) -> Option<bool> {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    Some(modified(Path::new(spec))? > modified(run)?)
}

/// One key whose value differs between two JSON trees (`None`: absent on that side).
struct Difference {
    key: String,
    old: Option<Value>,
    new: Option<Value>,
}

/// Every key (dotted from `prefix`) whose value differs between `old` and `new`, descending
/// into objects (an array or any other value differs as a whole).
fn differences(prefix: &str, old: &Value, new: &Value, out: &mut Vec<Difference>) {
    let key = |k: &str| if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            for k in a.keys().chain(b.keys().filter(|k| !a.contains_key(*k))) {
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => differences(&key(k), x, y, out),
                    (x, y) => {
                        out.push(Difference { key: key(k), old: x.cloned(), new: y.cloned() })
                    }
                }
            }
        }
        (a, b) if a != b => out.push(Difference {
            key: prefix.to_string(),
            old: Some(a.clone()),
            new: Some(b.clone()),
        }),
        _ => {}
    }
}

/// Records in the run at `path` the material its capture mounted ([`MATERIAL_EVENT`]) and the
/// measurement code's revision ([`REVISION_EVENT`]), in one transaction.
fn record_capture(path: &Path, config: &RigConfig, material: &Material) -> Result<(), String> {
    let mut store = RunStore::open(path).map_err(|e| e.to_string())?;
    store.lock_for_writing().map_err(|e| e.to_string())?;
    let params = serde_json::to_value(material).map_err(|e| e.to_string())?;
    let data = json!({"spec": config.sim.material, "material": params});
    let revision = crate::measure::REVISION;
    store
        .atomically(|s| {
            s.log_event(MATERIAL_EVENT, &config.sim.material, &data)?;
            let message = format!("measure::REVISION {revision}");
            s.log_event(REVISION_EVENT, &message, &json!({ "revision": revision }))
        })
        .map_err(|e| e.to_string())
}

/// The capture of `plan` with `config` into `path`: the kept run there when it is this
/// capture's complete run, else captured afresh on the simulator (replacing the file) in `rt`,
/// with the material it mounted and the measurement code's revision recorded in the run.
pub(super) fn capture_or_keep(
    rt: &tokio::runtime::Runtime,
    config: &RigConfig,
    plan: &Plan,
    path: &Path,
    (label, built_in): (&str, bool),
) -> (Result<Captured, String>, RunSource) {
    let material = match Material::resolve(&config.sim.material) {
        Ok(m) => m,
        Err(e) => return (Err(format!("sim.material: {e}")), RunSource::Captured),
    };
    let source = match kept_run(path, config, plan, label, (&material, built_in)) {
        Ok((kept, source)) => return (Ok(kept), source),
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
    if captured.is_ok() {
        if let Err(e) = record_capture(path, config, &material) {
            // The run stays usable for this study; a re-run captures it afresh, saying why, or
            // (a built-in material) keeps it as of an unrecorded revision.
            tracing::warn!("could not record the material and revision in {}: {e}", path.display());
        }
    }
    (captured, source)
}
