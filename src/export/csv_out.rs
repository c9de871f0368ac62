//! CSV out of a run (DESIGN §7): one header row, one row per measured pose (per cell when the
//! run has cells), no comments, every float at full (round-trip) precision. Metadata goes to the sidecar JSON (`metadata`).

use crate::sample::Sample;

use super::ExportError;

/// The CSV header, exactly (DESIGN §7): nominal angles, measured angles, f (1/sr), its standard
/// error independent between samples (1/sr), flag bits, then (added at the end, so readers by
/// name keep working) the standard error against absolute truth, all of the budget (1/sr;
/// empty where the run predates the budget: unknown, not zero).
pub const CSV_COLUMNS: [&str; 19] = [
    "plan_index",
    "theta_i_deg",
    "phi_i_deg",
    "theta_o_deg",
    "phi_o_deg",
    "theta_i_meas_deg",
    "phi_i_meas_deg",
    "theta_o_meas_deg",
    "phi_o_meas_deg",
    "brdf_r",
    "brdf_g",
    "brdf_b",
    "std_r",
    "std_g",
    "std_b",
    "flags",
    "std_total_r",
    "std_total_g",
    "std_total_b",
];

/// Shortest text that parses back to exactly `x` (`{:?}`: `0.5`, `1e-7`, `2.0`).
fn real(x: f64) -> String {
    format!("{x:?}")
}

/// The column after [`CSV_COLUMNS`] of a run split into cells (`[measure] cells`): the cell
/// index, row · N + column (`measure::cells`); empty on a row that is a whole pose.
pub const CELL_COLUMN: &str = "cell";

/// The CSV of `samples` (in the given order; the store gives them by plan index).
pub fn samples_csv(samples: &[Sample]) -> Result<Vec<u8>, ExportError> {
    write_rows(samples.iter().map(|s| (None, s)), false)
}

/// The CSV of a run's samples with their cells (`RunStore::samples_with_cells`): one row per
/// cell, and the [`CELL_COLUMN`] at the end, when some sample is a cell; exactly
/// [`samples_csv`] when none is.
pub fn rows_csv(rows: &[(Option<u32>, Sample)]) -> Result<Vec<u8>, ExportError> {
    let cells = rows.iter().any(|(c, _)| c.is_some());
    write_rows(rows.iter().map(|(c, s)| (*c, s)), cells)
}

fn write_rows<'a>(
    rows: impl Iterator<Item = (Option<u32>, &'a Sample)>,
    cells: bool,
) -> Result<Vec<u8>, ExportError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if cells {
        w.write_record(CSV_COLUMNS.iter().chain(&[CELL_COLUMN]))?;
    } else {
        w.write_record(CSV_COLUMNS)?;
    }
    for (cell, s) in rows {
        let (n, m) = (&s.nominal, &s.measured);
        let mut row = Vec::with_capacity(CSV_COLUMNS.len());
        row.push(s.plan_index.to_string());
        for a in [n.theta_i_deg, n.phi_i_deg, n.theta_o_deg, n.phi_o_deg] {
            row.push(real(a));
        }
        for a in [m.theta_i_deg, m.phi_i_deg, m.theta_o_deg, m.phi_o_deg] {
            row.push(real(a));
        }
        row.extend(s.brdf.iter().chain(&s.std).map(|&v| real(v)));
        row.push(s.flags.to_string());
        if s.budget.is_known() {
            row.extend(s.std_total().iter().map(|&v| real(v)));
        } else {
            row.extend(std::iter::repeat_n(String::new(), 3));
        }
        if cells {
            row.push(cell.map(|c| c.to_string()).unwrap_or_default());
        }
        w.write_record(&row)?;
    }
    w.into_inner().map_err(|e| ExportError::Csv(e.into_error().into()))
}
