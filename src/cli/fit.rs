//! `gonio fit`: fit a material to a run and write fit.json. Thin: reads the run's samples
//! (`store`), fits (`fit`), writes the document and prints a summary.

use std::path::PathBuf;

use anyhow::Context;

use gonio::export::Data;
use gonio::fit::{fit_calibrated, run_scale_std_rel, ModelChoice};

#[derive(Debug, clap::Args)]
#[command(after_help = "\
Writes {\"material\": …, \"fit\": …}: the material (readable by --material of gonio eval and \
gonio sim as it is) and the fit's statistics: model, reduced χ², samples used and left out, \
every parameter with its standard error, the starts tried, BIC per model. ks is one grey value; \
kd is per channel. auto takes the simplest of lambert, cook-torrance, cook-torrance-walter whose \
BIC is within 2 of the lowest. Degenerate data (too few samples, all saturated, parameters the \
samples do not determine) and fits that do not converge are errors, not reports.")]
pub struct Args {
    /// The run file (SQLite) to fit, or a table: a MERL .binary, an ASTM E1392 file, a gonio
    /// CSV or an RGL .bsdf (detected from the content).
    #[arg(value_name = "RUN|TABLE")]
    pub run: PathBuf,
    /// lambert, cook-torrance, cook-torrance-walter or auto.
    #[arg(long, default_value = "auto", value_name = "MODEL")]
    pub model: ModelChoice,
    /// Where to write the fit document.
    #[arg(long, default_value = "fit.json", value_name = "FIT_JSON")]
    pub out: PathBuf,
    /// Tables only: fit at most this many of the table's entries (every k-th is kept).
    #[arg(long, default_value_t = 20_000, value_name = "N")]
    pub max_samples: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let data = Data::open(&args.run, Some(args.max_samples))?;
    let samples = data.samples()?;
    let scale = match &data {
        Data::Run(store) => run_scale_std_rel(store).map_err(anyhow::Error::msg)?,
        Data::Table(_) => None,
    };
    let out = fit_calibrated(&samples, args.model, scale)
        .with_context(|| format!("fitting {}", args.run.display()))?;
    std::fs::write(&args.out, out.to_json())
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let r = &out.report;
    println!(
        "{}: {} ({} samples, {} left out), reduced χ² = {:.3}",
        args.out.display(),
        r.model,
        r.n_samples,
        r.excluded.total(),
        r.chi2_reduced
    );
    for (name, p) in &r.params {
        match p.std {
            Some(s) => println!("  {name:<10} {:.6} ± {:.2e}", p.value, s),
            None => println!("  {name:<10} {:.6} (at a bound)", p.value),
        }
    }
    for (model, bic) in &r.bic {
        println!("  BIC {model:<22} {bic:.1}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio::fit::synthetic::{noisy_samples, rig_poses};
    use gonio::store::{RunInfo, RunStore};
    use gonio_brdf::Material;

    #[test]
    fn fits_a_run_file_into_a_material_file() {
        let dir = tempfile::tempdir().unwrap();
        let (run_path, out) = (dir.path().join("run.gonio"), dir.path().join("fit.json"));
        let info = RunInfo {
            material_label: "red-plastic".into(),
            config_toml: String::new(),
            plan_json: "{}".into(),
            plan_poses: vec![],
        };
        let store = RunStore::create(&run_path, &info).unwrap();
        let truth = Material::preset("red-plastic").unwrap();
        for s in noisy_samples(&truth, &rig_poses(300, 1), 0.02, 1e-3, 2) {
            store.commit_sample(&s).unwrap();
        }
        drop(store);
        let args = |run, out| Args { run, model: ModelChoice::Auto, out, max_samples: 20_000 };
        run(args(run_path.clone(), out.clone())).unwrap();
        let m = Material::from_path(&out).unwrap();
        assert_eq!(m.model_name(), "cook-torrance");
        let e = run(args(dir.path().join("missing.gonio"), out)).unwrap_err();
        assert!(format!("{e:#}").contains("missing.gonio"), "{e:#}");
    }
}
