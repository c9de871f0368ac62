//! `gonio demo`: the whole pipeline on the built-in simulated rig, in-process — calibrate, plan,
//! capture with a progress bar, then CSV, MERL, fit and charts into one directory, and the
//! headline figures. Thin: every step is a library call; this file only sequences and reports.

use std::path::{Path, PathBuf};

use anyhow::Context;

use gonio::accuracy;
use gonio::config::RigConfig;
use gonio::engine::{CaptureJob, Outcome};
use gonio::fit::{self, ModelChoice};
use gonio::plan::{GridSpec, Planner, StrategySpec};
use gonio::store::RunStore;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory for everything the demo writes.
    #[arg(long, default_value = "gonio-demo")]
    pub out: PathBuf,
    /// Material preset (or file) the simulator mounts.
    #[arg(long, default_value = "red-plastic")]
    pub material: String,
    /// Replace an existing run in --out.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let dir = &args.out;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let run_path = dir.join("run.gonio");
    if run_path.exists() {
        if !args.force {
            anyhow::bail!(
                "{} exists; pass --force to replace it or --out another directory",
                run_path.display()
            );
        }
        gonio::store::remove_run_files(&run_path)?;
    }
    let mut config = RigConfig::default_rig();
    config.sim.material = args.material.clone();
    let truth = gonio_brdf::Material::resolve(&args.material)
        .map_err(|e| anyhow::anyhow!("--material: {e}"))?;

    // Plan: a full isotropic grid, 10° in θ, 30° in φd — a few hundred poses.
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 10.0,
        theta_o_step_deg: 10.0,
        phi_d_step_deg: 30.0,
        in_plane: false,
        theta_max_deg: Some(80.0),
        phi_i_step_deg: None,
    });
    let plan = Planner::new(&config).plan(&spec)?;
    let plan_path = dir.join("plan.json");
    plan.save(&plan_path)?;
    println!(
        "plan: {} poses ({} rejected), estimated rig time {}",
        plan.poses.len(),
        plan.rejected.len(),
        plan.estimate.as_ref().map_or("?".into(), |e| super::capture::hms(e.total_s))
    );

    let job = CaptureJob {
        plan,
        out: run_path.clone(),
        label: args.material.clone(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let summary = super::capture::run_job(&config, &job, &Default::default(), false)?;
    if summary.outcome != Outcome::Completed {
        anyhow::bail!(
            "capture {}: {}/{} poses; resume with `gonio capture --resume --plan {} --out {}`",
            summary.outcome,
            summary.done,
            summary.total,
            plan_path.display(),
            run_path.display()
        );
    }
    let store = RunStore::open(&run_path)?;
    let samples = store.samples()?;
    let mut wrote: Vec<PathBuf> = vec![plan_path, run_path.clone()];

    let csv = dir.join("run.csv");
    wrote.push(csv.clone());
    wrote.push(gonio::export::write_csv(&store, &csv)?);
    let merl = dir.join("measured.binary");
    let fill = gonio::export::write_merl_from_samples(&store, &merl, Default::default())?;
    wrote.push(merl);

    let fitted = fit::fit_run(&store, ModelChoice::Auto);
    let fit_error = match &fitted {
        Ok(outcome) => {
            let p = dir.join("fit.json");
            std::fs::write(&p, outcome.to_json())
                .with_context(|| format!("writing {}", p.display()))?;
            wrote.push(p.clone());
            let fitted_merl = dir.join("fitted.binary");
            gonio::export::write_merl_from_material(
                &outcome.material,
                Some(&store),
                Some(&p),
                &fitted_merl,
            )?;
            wrote.push(fitted_merl);
            let poses = accuracy::validation_poses(80.0, 5.0);
            Some(accuracy::rms_relative_error(&outcome.material, &truth, &poses))
        }
        Err(e) => {
            eprintln!("gonio: fit: {e}");
            None
        }
    };
    let fit_brdf = fitted.as_ref().ok().map(|o| &o.material as &dyn gonio_brdf::Brdf);
    let charts = gonio::chart::run_charts(&samples, &store.sentinels()?, fit_brdf, dir)?;
    wrote.extend(charts.written.iter().cloned());

    let err = accuracy::sample_error(&samples, &truth);
    println!();
    println!("wrote:");
    for p in &wrote {
        println!("  {}", p.display());
    }
    println!();
    println!("material:        {}", args.material);
    println!("poses measured:  {}", summary.done);
    println!(
        "rig time:        {} ({:.0} s)",
        super::capture::hms(summary.rig_time_s),
        summary.rig_time_s
    );
    println!(
        "wall time:       {:.2} s ({:.0}× faster than the rig)",
        summary.wall_time_s,
        summary.rig_time_s / summary.wall_time_s.max(1e-9)
    );
    println!(
        "samples vs truth: RMS relative error {:.3} %, {:.1} % within 3σ",
        100.0 * err.rms_relative,
        100.0 * err.within_3_sigma
    );
    println!("MERL bins filled: {}", fill_summary(&fill));
    if let (Some(e), Ok(o)) = (fit_error, &fitted) {
        println!(
            "fit:             {} — RMS relative error of f·cos θi on a 5° validation set {:.3} %",
            o.report.model,
            100.0 * e
        );
    }
    show_dir(dir);
    Ok(())
}

fn fill_summary(fill: &gonio::export::MerlFill) -> String {
    format!(
        "{} from {} samples, {} more from neighbours (the rest −1: no data)",
        fill.bins_with_samples, fill.samples_used, fill.bins_from_neighbours
    )
}

fn show_dir(dir: &Path) {
    println!("open {}/slices.png for the in-plane slices", dir.display());
}
