//! `gonio eval`: evaluate a material's BRDF (or one lecture term) at the directions of a CSV.
//! Thin: CSV in and out and error context live here; the models, terms and "PRESET|FILE"
//! resolution are `gonio_brdf`'s, degrees → vectors is `pose`'s.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};
use gonio_brdf::{Brdf, Material, Term};

use gonio::pose::Pose;

/// The four direction columns every input row needs (degrees, DESIGN.md §2).
const DIRECTION_COLUMNS: [&str; 4] = ["theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg"];

#[derive(Debug, clap::Args)]
#[command(after_help = "\
Without --in, evaluates the default grid: θi ∈ {0, 15, 30, 45, 60, 75}° at φi = 0°, \
θo ∈ {0, 5, …, 85}°, φo ∈ {0, 90, 180}° (324 rows), written to stdout unless --out is given.

Output: the input rows with brdf_r, brdf_g, brdf_b (1/sr) appended, or with --term the one \
column F, D or G (a conductor's F is F_r, F_g, F_b). D is the lecture's raw Beckmann D \
(D(0) = 1/m²) whatever the normalization. Values use the shortest representation that reads \
back to the same f64. Pairs at or below the horizon give 0.")]
pub struct Args {
    /// Material: a preset name (white-reference, red-plastic, glossy-black, gold, …) or a
    /// TOML/JSON material file (a fit.json works too).
    #[arg(long, value_name = "PRESET|FILE")]
    pub material: String,
    /// CSV with columns theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg (other columns are
    /// copied through).
    #[arg(long = "in", value_name = "DIRS_CSV")]
    pub input: Option<PathBuf>,
    /// Where to write the values (default: stdout).
    #[arg(long, value_name = "VALUES_CSV")]
    pub out: Option<PathBuf>,
    /// Write one lecture term instead of f: F (Fresnel), D (raw Beckmann) or G (geometry).
    #[arg(long, value_name = "F|D|G")]
    pub term: Option<Term>,
    /// Compare the material with a table or run instead (MERL .binary, ASTM E1392, gonio CSV,
    /// RGL .bsdf, run file): one row per entry with the table's and the material's f, and the
    /// relative RMS error per channel on stderr.
    #[arg(long, value_name = "TABLE", conflicts_with_all = ["input", "term"])]
    pub compare: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let material = Material::resolve(&args.material)?;
    if let Some(table) = &args.compare {
        return compare(&material, table, args.out.as_ref());
    }
    let value_columns: Vec<&str> = match args.term {
        Some(t) => material.term_columns(t)?.to_vec(),
        None => vec!["brdf_r", "brdf_g", "brdf_b"],
    };
    let (header, rows) = match &args.input {
        Some(path) => read_rows(path)?,
        None => default_grid(),
    };
    let sink: Box<dyn Write> = match &args.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let mut w = csv::Writer::from_writer(sink);
    w.write_record(header.iter().map(String::as_str).chain(value_columns.iter().copied()))?;
    for (fields, pose) in rows {
        let values: Vec<f64> = match args.term {
            Some(t) => material.term(t, pose.wi(), pose.wo())?.as_slice().to_vec(),
            None => material.eval(pose.wi(), pose.wo()).to_vec(),
        };
        let values = values.iter().map(|v| format!("{v:?}"));
        w.write_record(fields.into_iter().chain(values))?;
    }
    w.flush().context("cannot write the values")?;
    Ok(())
}

/// `--compare`: the table's entries (at most 200,000) beside the material's values.
fn compare(
    material: &Material,
    table: &std::path::Path,
    out: Option<&PathBuf>,
) -> anyhow::Result<()> {
    let data = gonio::export::Data::open(table, Some(200_000))?;
    let samples = data.samples()?;
    let sink: Box<dyn Write> = match out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let mut w = csv::Writer::from_writer(sink);
    let cols = ["table_r", "table_g", "table_b", "brdf_r", "brdf_g", "brdf_b"];
    w.write_record(DIRECTION_COLUMNS.iter().chain(&cols))?;
    let (mut num, mut den) = ([0.0f64; 3], [0.0f64; 3]);
    for s in &samples {
        let p = &s.measured;
        let f = material.eval(p.wi(), p.wo());
        for c in 0..3 {
            num[c] += (f[c] - s.brdf[c]).powi(2);
            den[c] += s.brdf[c].powi(2);
        }
        let angles = [p.theta_i_deg, p.phi_i_deg, p.theta_o_deg, p.phi_o_deg];
        w.write_record(angles.iter().chain(&s.brdf).chain(&f).map(|v| format!("{v:?}")))?;
    }
    w.flush().context("cannot write the comparison")?;
    let rel = [0, 1, 2].map(|c| 100.0 * (num[c] / den[c]).sqrt());
    eprintln!(
        "{} ({}, {} entries): relative RMS difference R {:.3}% G {:.3}% B {:.3}%",
        table.display(),
        data.kind(),
        samples.len(),
        rel[0],
        rel[1],
        rel[2]
    );
    Ok(())
}

/// The input header and, per row, its fields and its pose.
type Rows = (Vec<String>, Vec<(Vec<String>, Pose)>);

fn read_rows(path: &PathBuf) -> anyhow::Result<Rows> {
    let name = path.display();
    let mut rd = csv::Reader::from_path(path).with_context(|| format!("cannot read {name}"))?;
    let header: Vec<String> = rd
        .headers()
        .with_context(|| format!("{name}: bad header"))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let mut cols = [0usize; 4];
    for (slot, want) in cols.iter_mut().zip(DIRECTION_COLUMNS) {
        *slot = match header.iter().position(|h| h == want) {
            Some(i) => i,
            None => bail!("{name}: missing column `{want}` (header is: {})", header.join(",")),
        };
    }
    let mut rows = Vec::new();
    for (i, rec) in rd.records().enumerate() {
        let row = i + 1;
        let rec = rec.with_context(|| format!("{name}: row {row}"))?;
        let line = rec.position().map_or(row as u64 + 1, |p| p.line());
        let mut angles = [0.0; 4];
        for (a, (&c, col)) in angles.iter_mut().zip(cols.iter().zip(DIRECTION_COLUMNS)) {
            let text = rec.get(c).unwrap_or("").trim();
            *a = match text.parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => bail!("{name}: row {row} (line {line}), column {col}: `{text}` is not a finite number of degrees"),
            };
        }
        let pose = Pose::new(angles[0], angles[1], angles[2], angles[3]);
        rows.push((rec.iter().map(str::to_string).collect(), pose));
    }
    Ok((header, rows))
}

/// The documented default grid (see the command's help).
fn default_grid() -> Rows {
    let header = DIRECTION_COLUMNS.iter().map(|s| s.to_string()).collect();
    let mut rows = Vec::new();
    for ti in (0..=75).step_by(15) {
        for to in (0..=85).step_by(5) {
            for po in [0, 90, 180] {
                let pose = Pose::new(ti as f64, 0.0, to as f64, po as f64);
                let fields = [ti, 0, to, po].iter().map(|v| v.to_string()).collect();
                rows.push((fields, pose));
            }
        }
    }
    (header, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_on(input: &str, term: Option<Term>) -> anyhow::Result<String> {
        let dir = tempfile::tempdir()?;
        let (inp, out) = (dir.path().join("dirs.csv"), dir.path().join("values.csv"));
        std::fs::write(&inp, input)?;
        let args = Args {
            material: "red-plastic".into(),
            input: Some(inp),
            out: Some(out.clone()),
            term,
            compare: None,
        };
        run(args)?;
        Ok(std::fs::read_to_string(out)?)
    }

    #[test]
    fn values_are_appended_at_full_precision() {
        let text = run_on("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,id\n30,0,30,180,x\n", None)
            .unwrap();
        let mut rd = csv::Reader::from_reader(text.as_bytes());
        assert_eq!(
            rd.headers().unwrap().iter().collect::<Vec<_>>(),
            [
                "theta_i_deg",
                "phi_i_deg",
                "theta_o_deg",
                "phi_o_deg",
                "id",
                "brdf_r",
                "brdf_g",
                "brdf_b"
            ]
        );
        let rec = rd.records().next().unwrap().unwrap();
        let m = Material::preset("red-plastic").unwrap();
        let p = Pose::new(30.0, 0.0, 30.0, 180.0);
        let want = m.eval(p.wi(), p.wo());
        for ch in 0..3 {
            assert_eq!(rec[5 + ch].parse::<f64>().unwrap(), want[ch], "round-trips exactly");
        }
        assert_eq!(&rec[4], "x");
    }

    #[test]
    fn term_column() {
        let text = run_on("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n0,0,0,0\n", Some(Term::D))
            .unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,D"));
        let d: f64 = lines.next().unwrap().rsplit(',').next().unwrap().parse().unwrap();
        assert!((d - 25.0).abs() < 1e-12, "red-plastic m = 0.2: D(0) = 1/m² = {d}");
    }

    #[test]
    fn bad_csv_names_row_and_column() {
        let e = run_on("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n1,2,3,4\n1,2,x,4\n", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 2") && e.contains("line 3") && e.contains("theta_o_deg"), "{e}");
        let e = run_on("theta_i_deg,phi_i_deg,theta_o_deg\n1,2,3\n", None).unwrap_err().to_string();
        assert!(e.contains("missing column `phi_o_deg`"), "{e}");
        let e = run_on("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n1,2,inf,4\n", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 1") && e.contains("theta_o_deg"), "{e}");
    }

    #[test]
    fn a_sum_of_lobes_evaluates_and_its_terms_where_the_lobes_agree() {
        let dir = tempfile::tempdir().unwrap();
        let (inp, out) = (dir.path().join("dirs.csv"), dir.path().join("values.csv"));
        std::fs::write(&inp, "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg\n30,0,30,180\n").unwrap();
        let args = |term| Args {
            material: "two-lobe-plastic".into(),
            input: Some(inp.clone()),
            out: Some(out.clone()),
            term,
            compare: None,
        };
        run(args(None)).unwrap();
        let text = std::fs::read_to_string(&out).unwrap();
        let row: Vec<f64> =
            text.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
        let Material::Sum(sum) = Material::preset("two-lobe-plastic").unwrap() else { panic!() };
        let p = Pose::new(30.0, 0.0, 30.0, 180.0);
        let parts: Vec<[f64; 3]> = sum.lobes.iter().map(|l| l.eval(p.wi(), p.wo())).collect();
        for c in 0..3 {
            assert_eq!(row[4 + c], parts[0][c] + parts[1][c]);
        }
        run(args(Some(Term::G))).unwrap();
        assert!(std::fs::read_to_string(&out)
            .unwrap()
            .starts_with("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,G\n"));
        let e = run(args(Some(Term::D))).unwrap_err().to_string();
        assert!(e.contains("lobes[0]") && e.contains("lobes[1]"), "{e}");
    }

    #[test]
    fn default_grid_is_the_documented_one() {
        let (header, rows) = default_grid();
        assert_eq!(header, DIRECTION_COLUMNS);
        assert_eq!(rows.len(), 6 * 18 * 3);
        assert_eq!(rows.last().unwrap().0, ["75", "0", "85", "180"]);
    }
}
