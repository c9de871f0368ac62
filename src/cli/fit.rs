//! `gonio fit`: fit a material to a run and write fit.json. Thin: reads the run's samples
//! (`store`), fits (`fit`), writes the document and prints a summary.

use std::path::PathBuf;

use anyhow::Context;

use gonio::export::Data;
use gonio::fit::{fit_run, fit_with, FitOptions, ModelChoice};

#[derive(Debug, clap::Args)]
#[command(after_help = "\
Writes {\"material\": …, \"fit\": …}: the material (readable by --material of gonio eval and \
gonio sim as it is) and the fit's statistics: model, reduced χ², samples used and left out, \
every parameter with its standard error, the starts tried, BIC per model. ks is one grey value; \
kd is per channel. The data are compared with what the rig measured: the patch forward model \
(each pose's patch value, from the run's stored geometry: patch edge, light and camera \
distances), or point values when the run stores no config (said on the output). Samples whose \
patch effect exceeds their noise are counted and listed in fit.json (fit.patch.flagged). When \
χ²_red exceeds 1 + 3·√(2/dof) the model does not describe the data: the errors are inflated by \
√χ²_red and a warning is printed. A conductor (cook-torrance-conductor, classic, or \
cook-torrance-conductor-walter) is fitted as η and k per channel and m, ks held at 1, no diffuse \
term; a brushed metal (cook-torrance-conductor-aniso) with roughness_x, roughness_y and \
tangent_deg in place of m. cook-torrance-walter-fd is the Walter form with the Fresnel-weighted diffuse \
(1 − F)·kd/π. auto takes the simplest of lambert, cook-torrance, cook-torrance-walter, \
cook-torrance-walter-fd, the two conductors, cook-torrance-2 (two lobes sharing n), \
cook-torrance-aniso (the anisotropic Beckmann lobe: roughness_x, roughness_y along the tangent \
and the bitangent, tangent_deg on the sample; needs samples over φi on the sample, e.g. from a \
sample stage) and cook-torrance-conductor-aniso (tried only when no isotropic conductor \
describes the data) — all but the first three \
(lambert, cook-torrance, cook-torrance-walter) tried only when one dielectric lobe does not describe the data — whose BIC is within 2 of the \
lowest. \
Degenerate data (too few samples, all saturated, parameters the samples do not determine) and \
fits that do not converge are errors, not reports.")]
pub struct Args {
    /// The run file (SQLite) to fit, or a table: a MERL .binary, an ASTM E1392 file, a gonio
    /// CSV or an RGL .bsdf (detected from the content).
    #[arg(value_name = "RUN|TABLE")]
    pub run: PathBuf,
    /// lambert, cook-torrance, cook-torrance-walter, cook-torrance-walter-fd,
    /// cook-torrance-conductor, cook-torrance-conductor-walter, cook-torrance-2,
    /// cook-torrance-aniso, cook-torrance-conductor-aniso or auto.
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
    // A run knows its calibration's scale error and its geometry (the patch forward model); a
    // table knows neither: point values, statistical errors only.
    let out = match &data {
        Data::Run(store) => fit_run(store, args.model).map_err(anyhow::Error::msg),
        Data::Table(_) => {
            fit_with(&data.samples()?, args.model, &FitOptions::default()).map_err(Into::into)
        }
    }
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
    println!("  compared with {}", r.forward_model);
    if let Some(p) = &r.patch {
        let orders: Vec<String> = p.orders.iter().map(|(o, n)| format!("{o} {n}")).collect();
        println!("  orders: {}", orders.join(", "));
        if p.n_flagged > 0 {
            let list: Vec<String> =
                p.flagged.iter().take(10).map(|f| f.plan_index.to_string()).collect();
            let more = if p.n_flagged > 10 { ", …" } else { "" };
            println!(
                "  {} samples with a patch effect beyond their noise (plan index {}{more}; all \
                 in fit.patch.flagged)",
                p.n_flagged,
                list.join(", ")
            );
        }
    }
    for (model, bic) in &r.bic {
        println!("  BIC {model:<22} {bic:.1}");
    }
    if let Some(w) = &r.warning {
        eprintln!("warning: {w}");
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
