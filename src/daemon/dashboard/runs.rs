//! A finished run as the dashboard offers it: a download in every format `export::Format` has
//! (`GET /v1/runs/{id}/download/{format}`) and its PNG charts (`GET /v1/runs/{id}/charts/
//! {chart}.png`), made by `export` and `chart` from the run file. Owns the formats' names,
//! file extensions and media types; the layouts are `export`'s, the drawing `chart`'s.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use axum::extract::{Path as UrlPath, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};

use super::Dash;
use crate::chart::{self, ChartError, SliceView, RUN_CHART_SIZE};
use crate::daemon::api::ApiError;
use crate::daemon::jobs::check_name;
use crate::export::{self, Format, MerlBinning};
use crate::fit;
use crate::store::RunStore;

/// Every format of `export::Format` that is one file, in its declaration order. PAB-Opto is
/// one file per incidence direction, a directory (`gonio export --format pabopto`). [`describe`]
/// matches on the enum without a wildcard, so a format added there fails to compile until it is
/// described (and offered here or said why not).
pub const FORMATS: [Format; 7] = [
    Format::Csv,
    Format::Merl,
    Format::Json,
    Format::Rgl,
    Format::Astm,
    Format::MitsubaXml,
    Format::BrdfExplorer,
];

/// A format's URL name, file extension, media type and one-line description.
pub fn describe(f: Format) -> (&'static str, &'static str, &'static str, &'static str) {
    match f {
        Format::Csv => ("csv", "csv", "text/csv; charset=utf-8", "CSV, one row per pose"),
        Format::Merl => {
            ("merl", "binary", "application/octet-stream", "MERL table of the measured samples")
        }
        Format::Json => ("json", "json", "application/json", "everything in the run, JSON"),
        Format::Rgl => (
            "rgl",
            "bsdf",
            "application/octet-stream",
            "RGL .bsdf for Mitsuba 3 / pbrt-v4 (samples on the grid, gaps from a fit of the run)",
        ),
        Format::Astm => ("astm", "astm", "text/plain; charset=utf-8", "ASTM E1392 table"),
        Format::MitsubaXml => (
            "mitsuba-xml",
            "xml",
            "application/xml",
            "Mitsuba 3 XML of a fit of the run (refitted to Mitsuba's model)",
        ),
        Format::PabOpto => ("pabopto", "", "text/plain; charset=utf-8", "PAB-Opto, a directory"),
        Format::BrdfExplorer => (
            "brdf-explorer",
            "brdf",
            "text/plain; charset=utf-8",
            "BRDF Explorer analytic .brdf of a fit of the run",
        ),
    }
}

/// The charts a run offers (`chart`'s run charts that need no fit).
pub const CHARTS: [&str; 2] = ["slices", "polar"];

/// `FORMATS` and `CHARTS` for the page.
pub fn offered() -> Value {
    let formats: Vec<Value> = FORMATS
        .iter()
        .map(|&f| {
            let (name, ext, media, what) = describe(f);
            json!({"name": name, "ext": ext, "media_type": media, "label": what})
        })
        .collect();
    json!({"formats": formats, "charts": CHARTS})
}

/// A scratch file for one answer, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(ext: &str) -> Self {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let name = format!("gonio-dashboard-{}-{n}.{ext}", std::process::id());
        Scratch(std::env::temp_dir().join(name))
    }

    fn read(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| format!("reading {}: {e}", self.0.display()))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0); // best effort: it is a temporary file
        let _ = std::fs::remove_file(export::sidecar_path(&self.0));
    }
}

/// The run file's bytes in `format`; `Ok(Err(reason))` when these data cannot be had in it
/// (the run's fit is a Lambert material, which Mitsuba's `roughplastic` does not describe;
/// a fit that does not converge; PAB-Opto's directory), `Err` when something broke.
fn export_bytes(run: &Path, format: Format) -> Result<Result<Vec<u8>, String>, String> {
    let store = RunStore::open(run).map_err(|e| e.to_string())?;
    let refused = |e: export::ExportError| match e {
        export::ExportError::Format { reason, .. } => Ok(Err(reason)),
        e => Err(e.to_string()),
    };
    let fitted = || -> Result<Result<gonio_brdf::Material, String>, String> {
        Ok(fit::fit_run(&store, fit::ModelChoice::Auto)
            .map(|o| o.material)
            .map_err(|e| format!("fitting the run: {e}")))
    };
    let (_, ext, _, _) = describe(format);
    let tmp = Scratch::new(ext);
    let written = match format {
        Format::Csv => return export::run_csv(&store).map(Ok).or_else(refused),
        Format::Json => {
            return export::run_json_string(&store).map(|t| Ok(t.into_bytes())).or_else(refused)
        }
        Format::Merl => {
            export::write_merl_from_samples(&store, &tmp.0, MerlBinning::default()).map(|_| ())
        }
        Format::Rgl => {
            let res = export::rgl::RglResolution::default();
            let m = match fitted()? {
                Ok(m) => m,
                Err(why) => return Ok(Err(why)),
            };
            export::write_rgl_from_run(&store, &m, None, res, RGL_RADIUS_DEG, &tmp.0).map(|_| ())
        }
        Format::Astm => export::write_astm_from_run(&store, &tmp.0).map(|_| ()),
        Format::MitsubaXml => match fitted()? {
            Ok(m) => export::write_mitsuba_xml(&m, &tmp.0).map(|_| ()),
            Err(why) => return Ok(Err(why)),
        },
        Format::BrdfExplorer => {
            return Ok(fitted()?
                .and_then(|m| export::brdf_explorer::brdf_text(&m))
                .map(String::into_bytes))
        }
        Format::PabOpto => {
            return Ok(Err("PAB-Opto is one file per incidence direction: use `gonio export \
                           --format pabopto`"
                .into()))
        }
    };
    match written {
        Ok(()) => Ok(Ok(tmp.read()?)),
        Err(e) => refused(e),
    }
}

/// How far (degrees in θi, θo, φd) an RGL node takes a sample from, as `gonio export`'s default.
const RGL_RADIUS_DEG: f64 = 2.0;

/// The run's chart `name` as PNG bytes; `Ok(None)` with the reason when it has no data for it.
fn chart_png(run: &Path, name: &str) -> Result<Result<Vec<u8>, String>, String> {
    let samples = RunStore::open(run).and_then(|s| s.samples()).map_err(|e| e.to_string())?;
    let tmp = Scratch::new("png");
    let view = if name == SliceView::Log.name() { SliceView::Log } else { SliceView::Polar };
    let drawn = chart::slices_chart(&samples, None, &tmp.0, RUN_CHART_SIZE, view);
    match drawn {
        Ok(_) => Ok(Ok(tmp.read()?)),
        Err(ChartError::NoData { reason, .. }) => Ok(Err(reason)),
        Err(e) => Err(e.to_string()),
    }
}

/// The run file of `id`, or 404.
fn run_of(d: &Dash, id: &str) -> Result<PathBuf, ApiError> {
    let path = d.app.run_path(id);
    if check_name(id).is_err() || !path.exists() {
        return Err(ApiError::new(StatusCode::NOT_FOUND, format!("no run named {id:?}")));
    }
    Ok(path)
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, String> + Send + 'static,
) -> Result<T, ApiError> {
    let internal = |e: String| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e);
    tokio::task::spawn_blocking(f).await.map_err(|e| internal(e.to_string()))?.map_err(internal)
}

/// `GET /v1/runs/{id}/download/{format}`: the run as a file named `<id>.<ext>`.
pub async fn download(
    State(d): State<Dash>,
    UrlPath((id, format)): UrlPath<(String, String)>,
) -> Result<Response, ApiError> {
    let Some(&f) = FORMATS.iter().find(|&&f| describe(f).0 == format) else {
        let names: Vec<&str> = FORMATS.iter().map(|&f| describe(f).0).collect();
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no export format {format:?}; this build has {}", names.join(", ")),
        ));
    };
    let run = run_of(&d, &id)?;
    let bytes = blocking(move || export_bytes(&run, f))
        .await?
        .map_err(|why| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, why))?;
    let (_, ext, media, _) = describe(f);
    let disposition = HeaderValue::from_str(&format!("attachment; filename=\"{id}.{ext}\""))
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(media)),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        bytes,
    )
        .into_response())
}

/// `GET /v1/runs/{id}/charts/{chart}.png`.
pub async fn chart(
    State(d): State<Dash>,
    UrlPath((id, file)): UrlPath<(String, String)>,
) -> Result<Response, ApiError> {
    let Some(name) = file.strip_suffix(".png").filter(|n| CHARTS.contains(n)) else {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!(
                "no chart {file:?}; charts are {}",
                CHARTS.map(|c| format!("{c}.png")).join(", ")
            ),
        ));
    };
    let run = run_of(&d, &id)?;
    let name = name.to_owned();
    match blocking(move || chart_png(&run, &name)).await? {
        Ok(png) => Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response()),
        Err(reason) => Err(ApiError {
            status: StatusCode::NOT_FOUND,
            body: json!({"error": format!("the run has no {file}: {reason}")}),
        }),
    }
}

/// `GET /v1/dashboard`: what the page offers (formats, charts) and the snapshot cadence.
pub async fn info(State(d): State<Dash>) -> Json<Value> {
    let mut v = offered();
    v["snapshot_every_s"] = json!(super::snapshot::SNAPSHOT_EVERY.as_secs_f64());
    v["session_ttl_s"] = json!(d.access.sessions.ttl().as_secs());
    Json(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_format_has_a_distinct_name_and_the_csv_one_is_csv() {
        let names: Vec<&str> = FORMATS.iter().map(|&f| describe(f).0).collect();
        let mut unique = names.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "{names:?}");
        assert!(names.contains(&"csv") && names.contains(&"merl") && names.contains(&"json"));
        assert_eq!(offered()["formats"].as_array().map(Vec::len), Some(FORMATS.len()));
    }
}
