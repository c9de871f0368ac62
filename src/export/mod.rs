//! Formats out of a run (DESIGN §7): CSV with a sidecar JSON of metadata, the everything-JSON,
//! and MERL binary tables filled from the measured samples or from a fitted material. Owns the
//! layouts and the binning rule for samples; the MERL table type and file format are
//! `gonio_brdf`'s, the run itself is `store`'s, fitting is `fit`'s.

mod csv_out;
mod error;
mod merl_out;
mod metadata;

use std::path::{Path, PathBuf};

pub use csv_out::{samples_csv, CSV_COLUMNS};
pub use error::ExportError;
pub use merl_out::{merl_from_material, merl_from_samples, MerlBinning, MerlFill};
pub use metadata::{run_json, run_metadata, RUN_JSON_FORMAT, SIDECAR_FORMAT};

use gonio_brdf::Material;
use serde_json::json;

use crate::store::RunStore;

/// The formats `gonio export` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Csv,
    Merl,
    Json,
}

/// Why the run is incomplete — fewer poses measured than planned, or a status other than
/// `completed` — or `None` for a complete run. Every export's metadata carries it
/// (`complete`, `incomplete`); `gonio export` also says it on stderr.
pub fn incomplete(store: &RunStore) -> Result<Option<String>, ExportError> {
    let (measured, planned) = (store.measured_count()?, store.plan_len()?);
    let status = store.status()?;
    if measured >= planned && status == crate::store::RunStatus::Completed {
        return Ok(None);
    }
    Ok(Some(format!(
        "the run is incomplete: {measured} of {planned} plan poses measured, status {}",
        status.as_str()
    )))
}

/// `<file>.json` beside an output file: `run.csv` → `run.csv.json`.
pub fn sidecar_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_os_string();
    s.push(".json");
    PathBuf::from(s)
}

/// The run's CSV (every measured pose, by plan index) as bytes — what
/// `GET /v1/runs/{id}/export?format=csv` serves.
pub fn run_csv(store: &RunStore) -> Result<Vec<u8>, ExportError> {
    samples_csv(&store.samples()?)
}

/// The everything-JSON as pretty-printed text — what `…/export?format=json` serves.
pub fn run_json_string(store: &RunStore) -> Result<String, ExportError> {
    Ok(pretty(&run_json(store)?))
}

/// Writes the CSV to `out` and its metadata to `sidecar_path(out)`; returns the sidecar's path.
pub fn write_csv(store: &RunStore, out: &Path) -> Result<PathBuf, ExportError> {
    let csv = run_csv(store)?;
    write_file(out, &csv)?;
    let side = sidecar_path(out);
    write_file(&side, pretty(&run_metadata(store)?).as_bytes())?;
    Ok(side)
}

/// Writes the everything-JSON to `out`.
pub fn write_json(store: &RunStore, out: &Path) -> Result<(), ExportError> {
    write_file(out, run_json_string(store)?.as_bytes())
}

pub(crate) fn pretty(v: &serde_json::Value) -> String {
    let mut s = serde_json::to_string_pretty(v).unwrap_or_default(); // ok: a Value always serializes
    s.push('\n');
    s
}

pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    std::fs::write(path, bytes).map_err(|e| ExportError::io(path, "writing", e))
}

/// Writes the MERL table of the run's measured samples to `out` (see [`MerlBinning`] for which
/// bins get data) and a sidecar `<out>.json` saying so; returns what went in.
pub fn write_merl_from_samples(
    store: &RunStore,
    out: &Path,
    binning: MerlBinning,
) -> Result<MerlFill, ExportError> {
    let samples = store.samples()?;
    if samples.is_empty() {
        return Err(ExportError::Empty {
            path: store.path().to_path_buf(),
            reason: "the run has no measured samples to put in a MERL table".into(),
        });
    }
    let (table, fill) = merl_from_samples(&samples, binning);
    write_table(&table, out)?;
    let mut meta = run_metadata(store)?;
    meta["format"] = "gonio-merl-metadata/1".into();
    meta["merl_source"] = json!({
        "from": "samples",
        "binning": "each sample by its measured angles; phi_d folded into [0, 180) by reciprocity; \
                    bins averaged per channel",
        "neighbour_radius_bins": binning.radius,
        "fill": fill,
    });
    strip_csv_fields(&mut meta);
    write_file(&sidecar_path(out), pretty(&meta).as_bytes())?;
    Ok(fill)
}

/// Writes the MERL table of a fitted `material` (every bin from the model) to `out` and a
/// sidecar `<out>.json` naming the material and, when given, the run it was fitted to.
pub fn write_merl_from_material(
    material: &Material,
    store: Option<&RunStore>,
    fit_file: Option<&Path>,
    out: &Path,
) -> Result<(), ExportError> {
    let table = merl_from_material(material);
    write_table(&table, out)?;
    let mut meta = match store {
        Some(s) => run_metadata(s)?,
        None => json!({"gonio_version": env!("CARGO_PKG_VERSION")}),
    };
    meta["format"] = "gonio-merl-metadata/1".into();
    meta["merl_source"] = json!({
        "from": "fit",
        "fit_file": fit_file.map(|p| p.display().to_string()),
        "material": material,
        "filled_bins": table.filled_bins(),
        "binning": "every bin holds the model at the bin centre; bins with a direction at or \
                    below the horizon hold -1",
    });
    strip_csv_fields(&mut meta);
    write_file(&sidecar_path(out), pretty(&meta).as_bytes())?;
    Ok(())
}

fn strip_csv_fields(meta: &mut serde_json::Value) {
    if let Some(m) = meta.as_object_mut() {
        m.remove("columns");
        m.remove("units");
        m.remove("conventions");
    }
}

fn write_table(table: &gonio_brdf::MeasuredTable, out: &Path) -> Result<(), ExportError> {
    table
        .write_merl_path(out)
        .map_err(|e| ExportError::Merl { path: out.to_path_buf(), reason: e.to_string() })
}
