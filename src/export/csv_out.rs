//! CSV out of a run (DESIGN §7): one header row, one row per measured pose, no comments, every
//! float at full (round-trip) precision. Metadata goes to the sidecar JSON (`metadata`).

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

/// The CSV of `samples` (in the given order; the store gives them by plan index).
pub fn samples_csv(samples: &[Sample]) -> Result<Vec<u8>, ExportError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(CSV_COLUMNS)?;
    for s in samples {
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
        w.write_record(&row)?;
    }
    w.into_inner().map_err(|e| ExportError::Csv(e.into_error().into()))
}
