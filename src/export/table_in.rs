//! Tables in: a measured BRDF file — MERL `.binary`, ASTM E1392, a gonio CSV, an RGL `.bsdf`
//! — read as `Sample`s, so `gonio fit`, `gonio chart` and `gonio eval --compare` take published
//! data or a reference table as they take a run. Owns format detection (content first, the
//! extension when the content says nothing) and the conversion to samples; each format's
//! parsing is its module's (`gonio_brdf::merl`, `astm`, `rgl`, the CSV columns `csv_out`'s).

use std::path::{Path, PathBuf};

use gonio_brdf::{Brdf, MeasuredTable};

use super::astm::parse_astm;
use super::csv_out::CSV_COLUMNS;
use super::rgl::{tensor::MAGIC, RglBsdf};
use crate::pose::Pose;
use crate::sample::Sample;
use crate::store::RunStore;

/// The relative standard error a table's values are given (tables carry no uncertainty; the
/// fit weighs samples by their σ, so every value counts alike on a log scale).
pub const TABLE_REL_STD: f64 = 0.01;

/// The formats [`read_table`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum TableFormat {
    Merl,
    Astm,
    GonioCsv,
    Rgl,
}

impl TableFormat {
    pub fn name(self) -> &'static str {
        match self {
            TableFormat::Merl => "MERL binary",
            TableFormat::Astm => "ASTM E1392",
            TableFormat::GonioCsv => "gonio CSV",
            TableFormat::Rgl => "RGL .bsdf",
        }
    }
}

/// A table that could not be read: the file, the format it was read as, and where and what.
#[derive(Debug, thiserror::Error)]
pub enum TableInError {
    #[error("{}: {error}", path.display())]
    Io { path: PathBuf, error: std::io::Error },
    #[error("{} ({}): {what}", path.display(), format.name())]
    Malformed { path: PathBuf, format: TableFormat, what: String },
    #[error(transparent)]
    Run(#[from] crate::store::StoreError),
    #[error(
        "{}: not a table gonio reads (expected a MERL .binary, an ASTM E1392 file, a gonio CSV \
         or an RGL .bsdf)",
        path.display()
    )]
    Unknown { path: PathBuf },
}

/// A table as samples, and what it was.
#[derive(Clone, Debug)]
pub struct Table {
    pub format: TableFormat,
    pub samples: Vec<Sample>,
    /// Entries the file holds with data (before `max_samples` thinning).
    pub entries: usize,
}

/// The 16 bytes a SQLite file (a gonio run) starts with.
const SQLITE_MAGIC: &[u8; 16] = b"SQLite format 3\0";

/// Data to fit, chart or compare: a run, or a table read as samples.
pub enum Data {
    Run(RunStore),
    Table(Table),
}

impl Data {
    /// Opens `path` as a run (a SQLite run file) or else as a table ([`read_table`]).
    pub fn open(path: &Path, max_samples: Option<usize>) -> Result<Self, TableInError> {
        let mut head = [0u8; 16];
        let is_run = std::fs::File::open(path)
            .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head))
            .is_ok()
            && &head == SQLITE_MAGIC;
        if is_run {
            Ok(Data::Run(RunStore::open(path)?))
        } else {
            Ok(Data::Table(read_table(path, max_samples)?))
        }
    }

    /// The samples: the run's measured ones, or the table's.
    pub fn samples(&self) -> Result<Vec<Sample>, TableInError> {
        match self {
            Data::Run(store) => Ok(store.samples()?),
            Data::Table(t) => Ok(t.samples.clone()),
        }
    }

    /// What the data is, for messages: "run" or the table's format.
    pub fn kind(&self) -> &'static str {
        match self {
            Data::Run(_) => "run",
            Data::Table(t) => t.format.name(),
        }
    }
}

/// One table entry: its directions, f and σ (NaN when the table gives none).
type Entry = (Pose, [f64; 3], [f64; 3]);

/// Which format `bytes` (from `path`) are: the content decides (tensor magic, MERL header,
/// a CSV header with gonio's columns, an ASTM VARS line); else the extension (.binary, .bsdf,
/// .astm, .csv), so that a damaged file still gets its own format's error.
pub fn detect(path: &Path, bytes: &[u8]) -> Option<TableFormat> {
    if bytes.starts_with(MAGIC) {
        return Some(TableFormat::Rgl);
    }
    if bytes.len() >= 12 {
        let h: Vec<i32> = bytes[..12]
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if h == gonio_brdf::merl::HEADER {
            return Some(TableFormat::Merl);
        }
    }
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]);
    let first = head.lines().next().unwrap_or("");
    if first.split(',').map(str::trim).take(5).eq(CSV_COLUMNS[..5].iter().copied()) {
        return Some(TableFormat::GonioCsv);
    }
    if head.lines().any(|l| l.trim_start().starts_with("VARS ")) {
        return Some(TableFormat::Astm);
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("binary") | Some("merl") => Some(TableFormat::Merl),
        Some("bsdf") => Some(TableFormat::Rgl),
        Some("astm") => Some(TableFormat::Astm),
        Some("csv") => Some(TableFormat::GonioCsv),
        _ => None,
    }
}

/// Reads a table file as samples (measured = nominal = the table's directions, σ =
/// [`TABLE_REL_STD`] of each value, with a floor of 1e-6 × the table's largest value so a zero
/// still has a σ). With `max_samples`, every k-th entry is kept so that at most that many remain
/// (a MERL table has ~1.4 million).
pub fn read_table(path: &Path, max_samples: Option<usize>) -> Result<Table, TableInError> {
    let bytes =
        std::fs::read(path).map_err(|error| TableInError::Io { path: path.into(), error })?;
    let format = detect(path, &bytes).ok_or_else(|| TableInError::Unknown { path: path.into() })?;
    let bad = |what: String| TableInError::Malformed { path: path.into(), format, what };
    let entries: Vec<Entry> = match format {
        TableFormat::Merl => {
            let t = MeasuredTable::from_merl_bytes(&bytes, &path.display().to_string())
                .map_err(|e| bad(e.to_string()))?;
            merl_entries(&t)
        }
        TableFormat::Rgl => {
            let b = RglBsdf::from_bytes(&bytes).map_err(|e| bad(e.to_string()))?;
            b.node_pairs()
                .into_iter()
                .map(|(wi, wo)| (Pose::from_dirs(wi, wo), b.eval(wi, wo), [f64::NAN; 3]))
                .collect()
        }
        TableFormat::Astm => {
            let text = std::str::from_utf8(&bytes)
                .map_err(|e| bad(format!("byte {}: not UTF-8 text", e.valid_up_to())))?;
            parse_astm(text)
                .map_err(|e| bad(e.to_string()))?
                .into_iter()
                .map(|r| (r.pose, r.brdf, [f64::NAN; 3]))
                .collect()
        }
        TableFormat::GonioCsv => csv_entries(&bytes).map_err(bad)?,
    };
    let n = entries.len();
    let keep = max_samples.filter(|&m| m > 0 && m < n).map_or(1, |m| n.div_ceil(m));
    let max_f = entries.iter().flat_map(|e| e.1).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let floor = 1e-6 * max_f.max(f64::MIN_POSITIVE);
    let samples = entries
        .into_iter()
        .step_by(keep)
        .enumerate()
        .map(|(k, (pose, brdf, std))| Sample {
            plan_index: k as u32,
            nominal: pose,
            measured: pose,
            brdf,
            std: [0, 1, 2].map(|c| {
                if std[c].is_finite() && std[c] > 0.0 {
                    std[c]
                } else {
                    (TABLE_REL_STD * brdf[c].abs()).max(floor)
                }
            }),
            flags: 0,
            rig_time_s: 0.0,
            // A table carries no uncertainty budget: unknown, not zero.
            budget: Default::default(),
        })
        .collect();
    Ok(Table { format, samples, entries: n })
}

/// Every MERL bin with data at its centre (φh = 0), as `MeasuredTable::filled_from` placed it.
fn merl_entries(t: &MeasuredTable) -> Vec<Entry> {
    use gonio_brdf::coords::{from_half_diff, HalfDiff};
    (0..gonio_brdf::table::BINS)
        .filter_map(|idx| {
            let f = t.get_bin(idx)?;
            let (theta_h, theta_d, phi_d) = MeasuredTable::bin_center(idx);
            let (wi, wo) = from_half_diff(HalfDiff { theta_h, phi_h: 0.0, theta_d, phi_d });
            (wi.z > gonio_brdf::HORIZON_COS && wo.z > gonio_brdf::HORIZON_COS)
                .then(|| (Pose::from_dirs(wi, wo), f, [f64::NAN; 3]))
        })
        .collect()
}

/// A gonio CSV (`export::samples_csv`): the measured angles and brdf/std columns by name.
fn csv_entries(bytes: &[u8]) -> Result<Vec<Entry>, String> {
    let mut rd = csv::Reader::from_reader(bytes);
    let header: Vec<String> =
        rd.headers().map_err(|e| format!("line 1: {e}"))?.iter().map(|h| h.trim().into()).collect();
    // The measured angles, f, its independent error and the flags: the CSV's own column names.
    let want = &super::CSV_COLUMNS[5..16];
    let mut cols = [0usize; 11];
    for (slot, name) in cols.iter_mut().zip(want.iter().copied()) {
        *slot = header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("line 1: missing column `{name}`"))?;
    }
    let mut out = Vec::new();
    for rec in rd.records() {
        let rec = rec.map_err(|e| e.to_string())?;
        let line = rec.position().map_or(0, |p| p.line());
        let mut v = [0f64; 11];
        for (k, slot) in v.iter_mut().enumerate() {
            let text = rec.get(cols[k]).unwrap_or("").trim();
            *slot = text.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                format!("line {line}: {} = `{text}` is not a finite number", want[k])
            })?;
        }
        // Rows without a detected value (`sample::is_detection`: occluded, saturated, no
        // value, or under the noise floor) are left out: the table's samples go on without
        // flags, and a fit or comparison would take a near-zero estimate for a detection.
        if !crate::sample::is_detection(v[10] as u32, [v[4], v[5], v[6]], [v[7], v[8], v[9]]) {
            continue;
        }
        out.push((Pose::new(v[0], v[1], v[2], v[3]), [v[4], v[5], v[6]], [v[7], v[8], v[9]]));
    }
    Ok(out)
}
