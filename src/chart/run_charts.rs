//! `run_charts`: every chart of one run into a directory (what `gonio chart` and the demo call),
//! skipping, with the reason, a chart the run has no data for. Owns the file names only.

use std::path::{Path, PathBuf};

use gonio_brdf::Brdf;

use super::{drift_chart, residuals_chart, slices_chart, ChartError, SliceView};
use crate::sample::Sample;
use crate::store::Sentinel;

/// Size of the run charts, pixels.
pub const RUN_CHART_SIZE: (u32, u32) = (1000, 700);

/// What `run_charts` wrote and what it skipped (chart name, reason).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunCharts {
    pub written: Vec<PathBuf>,
    pub skipped: Vec<(String, String)>,
}

/// Writes `slices.png`, `polar.png`, given a fit `residuals.png`, and given sentinels
/// (`RunStore::sentinels`) `drift.png` into `dir` (created if missing). A chart without data is
/// skipped with its reason; other errors stop.
pub fn run_charts(
    samples: &[Sample],
    sentinels: &[Sentinel],
    fit: Option<&dyn Brdf>,
    dir: &Path,
) -> Result<RunCharts, ChartError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| ChartError::Io { path: dir.to_path_buf(), source })?;
    let mut out = RunCharts::default();
    let mut note = |name: &str, path: PathBuf, r: Result<super::AxesMap, ChartError>| match r {
        Ok(_) => {
            out.written.push(path);
            Ok(())
        }
        Err(ChartError::NoData { reason, .. }) => {
            out.skipped.push((name.to_string(), reason));
            Ok(())
        }
        Err(e) => Err(e),
    };
    for view in [SliceView::Log, SliceView::Polar] {
        let p = dir.join(format!("{}.png", view.name()));
        note(view.name(), p.clone(), slices_chart(samples, fit, &p, RUN_CHART_SIZE, view))?;
    }
    let p = dir.join("residuals.png");
    let residuals = match fit {
        Some(m) => residuals_chart(samples, m, &p, RUN_CHART_SIZE),
        None => Err(ChartError::NoData {
            path: p.clone(),
            reason: "no fit given (--fit fit.json)".into(),
        }),
    };
    note("residuals", p, residuals)?;
    let p = dir.join("drift.png");
    note("drift", p.clone(), drift_chart(sentinels, &p, RUN_CHART_SIZE))?;
    Ok(out)
}
