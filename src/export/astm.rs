//! ASTM E1392 BRDF tables as the Cornell Light Measurement Laboratory publishes them and
//! libbsdf's `AstmReader::read` reads them: keyword lines (`SOURCE …`, `SAMPLE_NAME …`),
//! `NUM_POINTS n`, `VARS theta_i,phi_i,theta_s,phi_s,R,G,B`, then n comma-separated rows,
//! angles in radians, f in 1/sr. Owns the writer and the reader (values at full round-trip
//! precision, so reading back is exact); which directions a table holds is the caller's.

use glam::DVec3;

use crate::pose::Pose;

/// The VARS line's names, in order.
pub const VARS: [&str; 7] = ["theta_i", "phi_i", "theta_s", "phi_s", "R", "G", "B"];

/// One row: ωi, ωo (as a pose: the angles written are its radians) and f.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AstmRow {
    pub pose: Pose,
    pub brdf: [f64; 3],
}

/// A malformed ASTM file: the 1-based line and what was expected there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}: {what}")]
pub struct AstmError {
    pub line: usize,
    pub what: String,
}

/// Shortest text that parses back to exactly `x`.
fn real(x: f64) -> String {
    format!("{x:?}")
}

/// The file's text: `source` and `sample` go to the keyword lines (quotes and line breaks
/// removed), then NUM_POINTS, VARS and one row per entry.
pub fn astm_text(rows: &[AstmRow], source: &str, sample: &str) -> String {
    let clean = |s: &str| s.replace(['"', '\n', '\r'], " ");
    let mut out = String::new();
    out.push_str(&format!("SOURCE \"{}\"\n", clean(source)));
    out.push_str(&format!("SAMPLE_NAME \"{}\"\n", clean(sample)));
    out.push_str("FORMAT \"ASTM E1392; angles in radians; BRDF in 1/sr, linear RGB\"\n");
    out.push_str(&format!("NUM_POINTS {}\n", rows.len()));
    out.push_str(&format!("VARS {}\n", VARS.join(",")));
    for r in rows {
        let p = &r.pose;
        let a = [p.theta_i_deg, p.phi_i_deg, p.theta_o_deg, p.phi_o_deg].map(f64::to_radians);
        let fields: Vec<String> = a.iter().chain(&r.brdf).map(|&v| real(v)).collect();
        out.push_str(&fields.join(","));
        out.push('\n');
    }
    out
}

/// Parses an ASTM file's text. The header must give NUM_POINTS (a count) and a VARS line whose
/// first seven names are [`VARS`]; then exactly that many rows of seven finite numbers.
pub fn parse_astm(text: &str) -> Result<Vec<AstmRow>, AstmError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let mut num_points: Option<usize> = None;
    let mut vars_line = None;
    for (n, line) in lines.by_ref() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let (key, rest) = t.split_once(char::is_whitespace).unwrap_or((t, ""));
        match key {
            "NUM_POINTS" => {
                let v = rest.trim();
                num_points = Some(v.parse().map_err(|_| AstmError {
                    line: n,
                    what: format!("NUM_POINTS `{v}` is not a count of rows"),
                })?);
            }
            "VARS" => {
                let names: Vec<&str> = rest.split(',').map(str::trim).collect();
                if names.len() < VARS.len() || names[..VARS.len()] != VARS {
                    return Err(AstmError {
                        line: n,
                        what: format!(
                            "VARS `{}`: expected `{}` (angles in radians, RGB)",
                            rest.trim(),
                            VARS.join(",")
                        ),
                    });
                }
                vars_line = Some((n, names.len()));
                break;
            }
            k if k.chars().next().is_some_and(|c| c.is_ascii_digit() || c == '-' || c == '.') => {
                return Err(AstmError {
                    line: n,
                    what: "a data row before the VARS line: expected a header with NUM_POINTS \
                           and VARS first"
                        .into(),
                });
            }
            _ => {} // other keyword lines (SOURCE, SAMPLE_NAME, …) carry no data
        }
    }
    let Some((vars_at, ncols)) = vars_line else {
        return Err(AstmError {
            line: text.lines().count().max(1),
            what: "no VARS line: not an ASTM E1392 file (expected NUM_POINTS and VARS \
                   theta_i,phi_i,theta_s,phi_s,R,G,B)"
                .into(),
        });
    };
    let Some(expected) = num_points else {
        return Err(AstmError { line: vars_at, what: "VARS before any NUM_POINTS line".into() });
    };
    let mut rows = Vec::with_capacity(expected.min(1 << 20));
    let mut last = vars_at;
    for (n, line) in lines {
        last = n;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != ncols {
            return Err(AstmError {
                line: n,
                what: format!("{} fields; VARS names {ncols}", fields.len()),
            });
        }
        let mut v = [0f64; 7];
        for (k, slot) in v.iter_mut().enumerate() {
            *slot = match fields[k].parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                _ => {
                    return Err(AstmError {
                        line: n,
                        what: format!("{} = `{}` is not a finite number", VARS[k], fields[k]),
                    })
                }
            };
        }
        let pose =
            Pose::new(v[0].to_degrees(), v[1].to_degrees(), v[2].to_degrees(), v[3].to_degrees());
        rows.push(AstmRow { pose, brdf: [v[4], v[5], v[6]] });
    }
    if rows.len() != expected {
        return Err(AstmError {
            line: last,
            what: format!("{} rows; NUM_POINTS says {expected}", rows.len()),
        });
    }
    Ok(rows)
}

/// The directions of an ASTM table of a model: θi ∈ {0, 10, …, 80}° at φi = 0, θo ∈
/// {0, 2.5, …, 87.5}°, φo ∈ {0, 10, …, 350}° (9 × 36 × 36 = 11,664 rows).
pub fn model_directions() -> Vec<(DVec3, DVec3)> {
    let mut out = Vec::new();
    for ti in (0..=80).step_by(10) {
        for to in 0..36 {
            for po in (0..360).step_by(10) {
                let p = Pose::new(ti as f64, 0.0, to as f64 * 2.5, po as f64);
                out.push((p.wi(), p.wo()));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let rows = vec![
            AstmRow {
                pose: Pose::new(30.0, 0.0, 45.0, 180.0),
                brdf: [1.0 / 3.0, 0.1 + 0.2, 1e-300],
            },
            AstmRow { pose: Pose::new(0.0, 0.0, 0.0, 0.0), brdf: [0.0, 5.0, 7.25] },
        ];
        let back = parse_astm(&astm_text(&rows, "t", "s")).unwrap();
        for (a, b) in rows.iter().zip(&back) {
            assert_eq!(a.brdf, b.brdf);
            assert!((a.pose.theta_o_deg - b.pose.theta_o_deg).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_headers_name_the_line() {
        let e = parse_astm("NUM_POINTS x\nVARS theta_i,phi_i,theta_s,phi_s,R,G,B\n").unwrap_err();
        assert_eq!(e.line, 1, "{e}");
        let e = parse_astm("NUM_POINTS 1\nVARS theta_i,phi_i,R,G,B\n").unwrap_err();
        assert!(e.line == 2 && e.what.contains("expected"), "{e}");
        let e = parse_astm("NUM_POINTS 2\nVARS theta_i,phi_i,theta_s,phi_s,R,G,B\n0,0,0,0,1,1,1\n")
            .unwrap_err();
        assert!(e.what.contains("NUM_POINTS says 2"), "{e}");
        let e = parse_astm("NUM_POINTS 1\nVARS theta_i,phi_i,theta_s,phi_s,R,G,B\n0,0,0,0,1,x,1\n")
            .unwrap_err();
        assert!(e.line == 3 && e.what.contains("G"), "{e}");
    }
}
