//! The JSON documents out of a run: the CSV's sidecar metadata (rig config, material label,
//! calibration and which one it was, plan summary, the run's sample azimuths, units, gonio
//! version) and the everything-export (`--format json`).
//! Owns their layout; the values come from `store`.

use serde_json::{json, Map, Value};

use super::csv_out::{CELL_COLUMN, CSV_COLUMNS};
use super::ExportError;
use crate::measure::budget::COMPONENTS;
use crate::measure::cells::PIXEL_MAP;
use crate::measure::Calibration;
use crate::store::RunStore;

/// The `format` field of the everything-export.
pub const RUN_JSON_FORMAT: &str = "gonio-run/1";
/// The `format` field of the CSV sidecar.
pub const SIDECAR_FORMAT: &str = "gonio-csv-metadata/1";

/// Unit of each CSV column.
fn units() -> Value {
    let mut m = Map::new();
    for c in CSV_COLUMNS {
        let unit = if c.ends_with("_deg") {
            "deg"
        } else if c.starts_with("brdf_") || c.starts_with("std_") {
            "1/sr"
        } else {
            "1"
        };
        m.insert(c.to_string(), Value::from(unit));
    }
    Value::Object(m)
}

/// The rig config as a JSON value: parsed from its TOML when it parses, else `null` (the
/// verbatim text is always beside it).
fn config_value(toml_text: &str) -> Value {
    toml::from_str::<toml::Table>(toml_text)
        .ok()
        .and_then(|t| serde_json::to_value(t).ok())
        .unwrap_or(Value::Null)
}

/// The plan document as JSON (the store only accepts JSON; a damaged one becomes its text).
fn plan_value(plan_json: &str) -> Value {
    serde_json::from_str(plan_json).unwrap_or_else(|_| Value::String(plan_json.to_string()))
}

/// Poses, measured count and passes of the plan, plus the plan document's `strategy`,
/// `params` and `estimate` fields when it has them.
fn plan_summary(store: &RunStore, plan: &Value) -> Result<Value, ExportError> {
    let passes = store.plan_passes()?;
    let mut per_pass: Vec<u32> = Vec::new();
    for p in passes {
        let p = p as usize;
        if per_pass.len() <= p {
            per_pass.resize(p + 1, 0);
        }
        per_pass[p] += 1;
    }
    let mut summary = json!({
        "poses": store.plan_len()?,
        "measured": store.measured_count()?,
        "poses_per_pass": per_pass,
    });
    for key in ["strategy", "params", "estimate", "summary"] {
        if let Some(v) = plan.get(key) {
            summary[key] = v.clone();
        }
    }
    Ok(summary)
}

fn header_fields(store: &RunStore) -> Result<Map<String, Value>, ExportError> {
    let h = store.info()?;
    let mut m = Map::new();
    m.insert("gonio_version".into(), env!("CARGO_PKG_VERSION").into());
    m.insert("run_file".into(), store.path().display().to_string().into());
    m.insert("run_gonio_version".into(), h.gonio_version.into());
    m.insert("created_utc".into(), h.created_utc.into());
    m.insert("status".into(), h.status.as_str().into());
    let incomplete = super::incomplete(store)?;
    m.insert("complete".into(), incomplete.is_none().into());
    m.insert("incomplete".into(), incomplete.map_or(Value::Null, Value::from));
    m.insert("material_label".into(), h.material_label.into());
    // Whether the light came from more than one azimuth of the sample (`isotropy`'s rule):
    // what an isotropic table (MERL, the RGL resampler) refuses.
    m.insert("sample_azimuths".into(), json!(super::isotropy::run_azimuths(store)?));
    m.insert("config".into(), config_value(&h.config_toml));
    m.insert("config_toml".into(), h.config_toml.into());
    // The calibration's relative scale error per channel (`Calibration::scale_std_rel`), the
    // error common to every sample that the samples' `std` leaves out; `null` when the run has
    // no calibration or a stored one of another shape.
    let scale = store.calibration::<Calibration>().ok().flatten().map(|c| c.scale_std_rel());
    m.insert("calibration_scale_std_rel".into(), scale.map_or(Value::Null, |s| json!(s)));
    m.insert("calibration".into(), store.calibration::<Value>()?.unwrap_or(Value::Null));
    // Which calibration: measured in this run, or a stored file (name, fingerprint, time).
    m.insert("calibration_source".into(), store.calibration_source()?.unwrap_or(Value::Null));
    Ok(m)
}

/// The budget's components, each with its model in one line and whether it is correlated
/// across samples (`measure::budget::COMPONENTS`), and what the CSV's two errors hold.
fn budget_description() -> Value {
    json!({
        "components": COMPONENTS,
        "std": "independent part: noise, dark, angle, patch, drift in quadrature",
        "std_total": "all components in quadrature (std, calibration and backlash)",
        "units": "1/sr, per channel",
    })
}

/// Sidecar metadata of a CSV export: everything but the samples and events.
pub fn run_metadata(store: &RunStore) -> Result<Value, ExportError> {
    let mut m = Map::new();
    m.insert("format".into(), SIDECAR_FORMAT.into());
    m.extend(header_fields(store)?);
    let plan = plan_value(&store.plan_json()?);
    m.insert("plan_summary".into(), plan_summary(store, &plan)?);
    m.insert("columns".into(), json!(CSV_COLUMNS));
    m.insert("units".into(), units());
    m.insert(
        "conventions".into(),
        json!({
            "frame": "z = sample normal, x = azimuth 0, both the sample's own: phi_i_deg and \
                      phi_o_deg are azimuths on the sample, a sample stage's rotation taken out; \
                      theta from z, phi from x",
            "nominal": "theta_*_deg, phi_*_deg: commanded pose",
            "measured": "*_meas_deg: encoder-read pose after settling; brdf belongs to these",
            "brdf": "f per RGB channel, linear, 1/sr; std is its standard error independent \
                     between samples (noise, dark, angle, patch, drift of the budget); std_total \
                     all of the budget, the calibration's common scale error included (empty: \
                     the run predates the budget)",
            "calibration_scale_std_rel": "relative standard error of the white calibration per \
                     channel: one factor common to every value of the run, not in std; a single \
                     value against absolute truth has sqrt(std^2 + (eps*brdf)^2)",
            "flags": "bits: 1 few frames, 2 saturated, 4 under noise floor, 8 occluded, \
                      16 position warning, 32 clipped, 64 nonlinear, 128 patch model (the patch \
                      is not a quartic surface within its noise: the patch part is not bounded), \
                      256 angle unbounded (the value's slope lies where the patch does not \
                      look: the angle part is not bounded), 512 no value (the calibration \
                      refused it: brdf and std are 0 and mean nothing; files before this bit \
                      flag such a row 4 with brdf and std exactly 0); no value either: 8, and \
                      2 (a lower bound)",
        }),
    );
    m.insert("uncertainty_budget".into(), budget_description());
    if store.has_cells()? {
        m.insert(
            "columns".into(),
            json!(CSV_COLUMNS.iter().chain(&[CELL_COLUMN]).collect::<Vec<_>>()),
        );
        m["units"][CELL_COLUMN] = "1".into();
        m.insert("cells".into(), cells_description(store, &m["config"])?);
    }
    Ok(Value::Object(m))
}

/// What the samples of a run split into cells are (`[measure] cells`, `measure::cells`): cells
/// per side, the pixel → patch map their angles come from, how values and errors are formed,
/// and how many samples the poses gave.
fn cells_description(store: &RunStore, config: &Value) -> Result<Value, ExportError> {
    let per_side = config.pointer("/measure/cells").and_then(Value::as_u64).unwrap_or(1);
    Ok(json!({
        "per_side": per_side,
        "cell": "row * per_side + column; columns along the sample's x, rows along its y",
        "pixel_map": PIXEL_MAP,
        "value": "the mean of the cell's merged pixel rates over K cos(theta_i') (d_l/r')^2 at \
                  its centre's patch point; std from the region's pixel noise scaled to the \
                  cell's signal; the patch part is the cell mean's bias against its centre \
                  value from the cells' second differences",
        "map_check": store
            .calibration::<Calibration>()
            .ok()
            .flatten()
            .and_then(|c| c.pixel_map)
            .map_or_else(|| json!("not checked: the run's calibration has no map check"), |m| json!(m)),
        "poses": store.measured_count()?,
        "samples": store.samples()?.len(),
    }))
}

/// Everything in the run as one JSON document: header, config, calibration, plan (document and
/// poses with their pass), samples, events.
pub fn run_json(store: &RunStore) -> Result<Value, ExportError> {
    let mut m = Map::new();
    m.insert("format".into(), RUN_JSON_FORMAT.into());
    m.extend(header_fields(store)?);
    let plan = plan_value(&store.plan_json()?);
    m.insert("plan_summary".into(), plan_summary(store, &plan)?);
    m.insert("plan".into(), plan);
    let poses: Vec<Value> = store
        .plan_poses()?
        .into_iter()
        .zip(store.plan_passes()?)
        .enumerate()
        .map(|(k, (p, pass))| json!({"plan_index": k, "pass": pass, "pose": p}))
        .collect();
    m.insert("plan_poses".into(), Value::Array(poses));
    m.insert("units".into(), units());
    let samples: Vec<Value> = store
        .samples_with_cells()?
        .into_iter()
        .map(|(cell, s)| {
            let mut v = json!(s);
            if let (Some(c), Some(o)) = (cell, v.as_object_mut()) {
                o.insert(CELL_COLUMN.into(), c.into());
            }
            v
        })
        .collect();
    m.insert("samples".into(), Value::Array(samples));
    m.insert("events".into(), json!(store.events()?));
    Ok(Value::Object(m))
}
