//! Formats out of a run (DESIGN §7): CSV with a sidecar JSON of metadata, the everything-JSON,
//! MERL binary tables filled from the measured samples or from a fitted material, and the
//! renderer and exchange formats (RGL `.bsdf`, ASTM E1392), each a submodule naming the source
//! it follows; and tables in (`table_in`). Owns the layouts and the rules that put samples on a
//! format's grid; the MERL table type and file format are `gonio_brdf`'s, the run itself is
//! `store`'s, fitting is `fit`'s.

pub mod astm;
pub mod brdf_explorer;
mod csv_out;
mod error;
pub mod isotropy;
mod merl_out;
mod metadata;
pub mod mitsuba_xml;
pub mod pabopto;
pub mod resample;
pub mod rgl;
mod table_in;

use std::path::{Path, PathBuf};

pub use csv_out::{samples_csv, CSV_COLUMNS};
pub use error::ExportError;
pub use isotropy::{azimuths, run_azimuths, Azimuths};
pub use merl_out::{
    isotropic_average, merl_from_material, merl_from_samples, merl_table, write_merl_from_run,
    AnisotropicRun, IsotropicAverage, MerlBinning, MerlFill, MerlMethod, MerlWritten, PerBin,
};
pub use metadata::{run_json, run_metadata, RUN_JSON_FORMAT, SIDECAR_FORMAT};
pub use resample::{merl_resampled, ResampleFill, Resampling};
pub use table_in::{detect, read_table, Data, Table, TableFormat, TableInError, TABLE_REL_STD};

use gonio_brdf::Material;
use serde_json::json;

use crate::sample::Sample;
use crate::store::RunStore;

/// The formats `gonio export` writes (`--format`: the doc comments are its help).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// One header row and one row per measured pose, plus a `<FILE>.json` metadata sidecar.
    Csv,
    /// MERL binary BRDF table (90 θh × 90 θd × 180 φd, −1 = no data), plus a sidecar.
    Merl,
    /// Everything in the run: header, config, calibration, plan, samples, events.
    Json,
    /// RGL-EPFL `.bsdf` tensor file (Mitsuba 3 `measured`, RGL's `powitacq`; with --spectral
    /// also pbrt-v4), isotropic RGB unless --spectral / --rgl-azimuths say otherwise, plus a
    /// sidecar.
    Rgl,
    /// ASTM E1392 table (radians, RGB), plus a sidecar.
    Astm,
    /// Mitsuba 3 XML (`roughplastic`/`roughconductor`, Beckmann) refitted to a fit (--from-fit).
    MitsubaXml,
    /// PAB-Opto text (Radiance pabopto2bsdf, Tekari): one file per incidence into --out DIR.
    #[value(name = "pabopto")]
    PabOpto,
    /// Disney BRDF Explorer analytic `.brdf` (GLSL of the lecture's model) of a fit (--from-fit).
    BrdfExplorer,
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
    csv_out::rows_csv(&store.samples_with_cells()?)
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
/// bins get data) and a sidecar `<out>.json` saying so; returns what went in. An anisotropic
/// run is refused ([`write_merl_from_run`] with [`AnisotropicRun::Refuse`]).
pub fn write_merl_from_samples(
    store: &RunStore,
    out: &Path,
    binning: MerlBinning,
) -> Result<MerlFill, ExportError> {
    write_merl_from_run(store, out, binning, AnisotropicRun::Refuse).map(|w| w.fill)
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

/// Sidecar of a renderer/exchange file: the run's metadata when there is a run, else just the
/// version; `format` and `key`: `source` added, the CSV-only fields dropped.
fn format_sidecar(
    store: Option<&RunStore>,
    format: &str,
    key: &str,
    source: serde_json::Value,
) -> Result<serde_json::Value, ExportError> {
    let mut meta = match store {
        Some(s) => run_metadata(s)?,
        None => json!({"gonio_version": env!("CARGO_PKG_VERSION")}),
    };
    meta["format"] = format.into();
    meta[key] = source;
    strip_csv_fields(&mut meta);
    Ok(meta)
}

/// What an RGL export wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RglReport {
    pub bytes: usize,
    pub resolution: rgl::RglResolution,
    pub layout: rgl::RglLayout,
    /// From a run: which nodes came from samples and which from the fit.
    pub fill: Option<rgl::RglFill>,
}

fn rgl_error(out: &Path, reason: String) -> ExportError {
    ExportError::Format { path: out.to_path_buf(), format: "RGL .bsdf", reason }
}

/// The sidecar's account of a file's layout (φi slices, channels, the RGB → spectrum step).
fn rgl_layout_json(layout: rgl::RglLayout) -> serde_json::Value {
    let mut v = json!({"phi": layout.phi, "values": layout.values});
    if layout.values == rgl::Values::Spectral {
        let nm = rgl::spectral::WAVELENGTHS_NM.map(|l| (f64::from(l) * 100.0).round() / 100.0);
        v["wavelengths_nm"] = json!(nm);
        v["uplift"] = "linear: the piecewise-linear spectrum through (λB, B), (λG, G), (λR, R) \
                       at the wavelengths, constant beyond; CIE Y of it = BT.709 luminance"
            .into();
    }
    v
}

/// Writes the `.bsdf` of a fitted `material` (every node from the model) to `out`, and a
/// sidecar `<out>.json` naming the material, the grid, the layout and, when given, the run.
pub fn write_rgl_from_material(
    material: &Material,
    store: Option<&RunStore>,
    fit_file: Option<&Path>,
    opts: impl Into<rgl::RglOptions>,
    out: &Path,
) -> Result<RglReport, ExportError> {
    let rgl::RglOptions { res, layout } = opts.into();
    let description =
        format!("gonio {}: fitted {} material", env!("CARGO_PKG_VERSION"), material.model_name());
    let tensor = rgl::tensor_of_brdf(material, rgl::RglOptions { res, layout }, &description)
        .map_err(|r| rgl_error(out, r))?;
    let bytes = tensor.to_bytes();
    write_file(out, &bytes)?;
    let meta = format_sidecar(
        store,
        "gonio-rgl-metadata/1",
        "rgl_source",
        json!({
            "from": "fit",
            "fit_file": fit_file.map(|p| p.display().to_string()),
            "material": material,
            "resolution": res,
            "layout": rgl_layout_json(layout),
            "values": "f·cosθo·4σ(ωi)/D(m) at each node of the warped grid (jacobian = 1); \
                       D is the material's retro-reflection NDF (Dupuy & Jakob 2018, §4); the \
                       warp density is the VNDF mixed with a uniform one (1/3 : 2/3)",
        }),
    )?;
    write_file(&sidecar_path(out), pretty(&meta).as_bytes())?;
    Ok(RglReport { bytes: bytes.len(), resolution: res, layout, fill: None })
}

/// Writes the `.bsdf` of a run: the grid of its `fit`, each node from the nearest measured
/// sample within `radius_deg` (carried to the node by the fit), the gaps from the fit, all
/// counted in the sidecar. An anisotropic run is refused (`rgl::check_isotropic_run`).
pub fn write_rgl_from_run(
    store: &RunStore,
    fit: &Material,
    fit_file: Option<&Path>,
    opts: impl Into<rgl::RglOptions>,
    radius_deg: f64,
    out: &Path,
) -> Result<RglReport, ExportError> {
    let rgl::RglOptions { res, layout } = opts.into();
    let samples = store.samples()?;
    if samples.is_empty() {
        return Err(ExportError::Empty {
            path: store.path().to_path_buf(),
            reason: "the run has no measured samples to put in an RGL file".into(),
        });
    }
    rgl::check_isotropic_run(&run_azimuths(store)?).map_err(|r| rgl_error(out, r))?;
    let grid = rgl::grid_with(fit, res, layout.phi).map_err(|r| rgl_error(out, r))?;
    let mut resampler = rgl::Resampler::new(&samples, fit, radius_deg);
    let description = format!(
        "gonio {}: measured run {}",
        env!("CARGO_PKG_VERSION"),
        store.info()?.material_label
    );
    let tensor = rgl::tensor_with(&grid, layout.values, &description, |n| resampler.value(n));
    let mut fill = resampler.fill;
    fill.nodes = layout.phi.distinct() * res.theta_i * res.warp * res.warp;
    fill.nodes_below_horizon = fill.nodes - fill.nodes_from_samples - fill.nodes_from_fit;
    let bytes = tensor.to_bytes();
    write_file(out, &bytes)?;
    let meta = format_sidecar(
        Some(store),
        "gonio-rgl-metadata/1",
        "rgl_source",
        json!({
            "from": "samples",
            "fit_file": fit_file.map(|p| p.display().to_string()),
            "fit_material": fit,
            "resolution": res,
            "layout": rgl_layout_json(layout),
            "resampling": "each node takes the nearest sample (measured angles) within \
                           radius_deg in each of theta_i, theta_o, phi_d, times \
                           f_fit(node)/f_fit(sample); nodes with none take the fit",
            "fill": fill,
        }),
    )?;
    write_file(&sidecar_path(out), pretty(&meta).as_bytes())?;
    Ok(RglReport { bytes: bytes.len(), resolution: res, layout, fill: Some(fill) })
}

/// Writes an ASTM E1392 table of the run's detected values (`Sample::is_detection`: a value,
/// not under the noise floor — the format has no σ to say a value is 0 ± σ; measured angles) to
/// `out`.
pub fn write_astm_from_run(store: &RunStore, out: &Path) -> Result<usize, ExportError> {
    let rows: Vec<astm::AstmRow> = store
        .samples()?
        .into_iter()
        .filter(Sample::is_detection)
        .map(|s| astm::AstmRow { pose: s.measured, brdf: s.brdf })
        .collect();
    let label = store.info()?.material_label;
    let text = astm::astm_text(&rows, &format!("gonio {} run", env!("CARGO_PKG_VERSION")), &label);
    write_file(out, text.as_bytes())?;
    let meta = format_sidecar(
        Some(store),
        "gonio-astm-metadata/1",
        "astm_source",
        json!({"from": "samples", "rows": rows.len(), "angles": "measured", "left_out": "samples without a value (occluded, saturated, none) or under the noise floor"}),
    )?;
    write_file(&sidecar_path(out), pretty(&meta).as_bytes())?;
    Ok(rows.len())
}

/// Writes an ASTM E1392 table of a fitted `material` on [`astm::model_directions`].
pub fn write_astm_from_material(
    material: &Material,
    fit_file: Option<&Path>,
    out: &Path,
) -> Result<usize, ExportError> {
    use gonio_brdf::Brdf;
    let rows: Vec<astm::AstmRow> = astm::model_directions()
        .into_iter()
        .map(|(wi, wo)| astm::AstmRow {
            pose: crate::pose::Pose::from_dirs(wi, wo),
            brdf: material.eval(wi, wo),
        })
        .collect();
    let text = astm::astm_text(
        &rows,
        &format!("gonio {} fit", env!("CARGO_PKG_VERSION")),
        material.model_name(),
    );
    write_file(out, text.as_bytes())?;
    let meta = format_sidecar(
        None,
        "gonio-astm-metadata/1",
        "astm_source",
        json!({"from": "fit", "fit_file": fit_file.map(|p| p.display().to_string()), "material": material, "rows": rows.len()}),
    )?;
    write_file(&sidecar_path(out), pretty(&meta).as_bytes())?;
    Ok(rows.len())
}

/// Writes the Mitsuba 3 XML of a fitted `material` (refitted to Mitsuba's `roughplastic` or
/// `roughconductor`, see `mitsuba_xml`) to `out`; returns the refit's relative RMS misfit.
pub fn write_mitsuba_xml(material: &Material, out: &Path) -> Result<f64, ExportError> {
    let (model, misfit) = mitsuba_xml::refit(material).ok_or_else(|| ExportError::Format {
        path: out.to_path_buf(),
        format: "Mitsuba XML",
        reason: match material {
            Material::Sum(_) => "a sum of lobes is not one Mitsuba roughplastic: fit one lobe \
                                 (`gonio fit --model cook-torrance`) for this export"
                .into(),
            Material::CookTorranceAniso(_) | Material::ConductorAniso(_) => {
                "an anisotropic material is not refitted to Mitsuba's isotropic \
                 roughplastic/roughconductor"
                    .into()
            }
            _ => "a lambert material is Mitsuba's `diffuse` with reflectance = kd; only \
                  microfacet materials are refitted"
                .into(),
        },
    })?;
    write_file(out, mitsuba_xml::xml_text(material, &model, misfit).as_bytes())?;
    Ok(misfit)
}

/// Writes PAB-Opto files (one per incidence direction, `pabopto::file_name`) into the directory
/// `out` (created if missing): the run's detected values (`Sample::is_detection`, as ASTM's;
/// incidence: the nominal light
/// direction; rows: the measured camera angles), or with `material` its values on
/// `astm::model_directions`. Returns the files written.
pub fn write_pabopto(
    store: Option<&RunStore>,
    material: Option<&Material>,
    colorimetry: pabopto::Colorimetry,
    out: &Path,
) -> Result<Vec<PathBuf>, ExportError> {
    use gonio_brdf::Brdf;
    let (entries, name): (Vec<(crate::pose::Pose, [f64; 3])>, String) = match (material, store) {
        (Some(m), _) => (
            astm::model_directions()
                .into_iter()
                .map(|(wi, wo)| (crate::pose::Pose::from_dirs(wi, wo), m.eval(wi, wo)))
                .collect(),
            format!("gonio fit: {}", m.model_name()),
        ),
        (None, Some(store)) => {
            let e = store
                .samples()?
                .into_iter()
                .filter(Sample::is_detection)
                .map(|s| {
                    let p = crate::pose::Pose::new(
                        s.nominal.theta_i_deg,
                        s.nominal.phi_i_deg,
                        s.measured.theta_o_deg,
                        s.measured.phi_o_deg,
                    );
                    (p, s.brdf)
                })
                .collect();
            (e, store.info()?.material_label)
        }
        (None, None) => {
            return Err(ExportError::Empty {
                path: out.to_path_buf(),
                reason: "PAB-Opto needs a run or a fitted material".into(),
            })
        }
    };
    std::fs::create_dir_all(out).map_err(|e| ExportError::io(out, "creating the directory", e))?;
    let mut written = Vec::new();
    for f in pabopto::files_of(entries, &name, colorimetry) {
        let path = out.join(pabopto::file_name(&f));
        write_file(&path, f.text().as_bytes())?;
        written.push(path);
    }
    Ok(written)
}
