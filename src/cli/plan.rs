//! `gonio plan`: make a sampling plan (`--strategy S [params] --out plan.json`), show one
//! (`--show plan.json`), or run the ordering study (`--study`). Thin: parses arguments and
//! calls `gonio::plan`.

use std::path::PathBuf;

use anyhow::Context;

use gonio::config::RigConfig;
use gonio::plan::{
    study, AdaptiveSpec, GridSpec, ListSpec, Plan, Planner, RglSpec, RusinkiewiczSpec, StrategySpec,
};

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Strategy {
    Grid,
    Rusinkiewicz,
    List,
    Adaptive,
    /// The nodes of an RGL `.bsdf` grid of a fitted material (--fit).
    Rgl,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig config (TOML); the default rig when omitted.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Sampling strategy.
    #[arg(long, value_enum, required_unless_present_any = ["show", "study"])]
    pub strategy: Option<Strategy>,
    /// Where to write the plan (JSON).
    #[arg(long, required_unless_present_any = ["show", "study"])]
    pub out: Option<PathBuf>,
    /// Print the summary of an existing plan file and exit.
    #[arg(long, conflicts_with_all = ["strategy", "out", "study"])]
    pub show: Option<PathBuf>,
    /// Print the ordering study (grid and rusinkiewicz at ~500, 2,000, 10,000 poses).
    #[arg(long, conflicts_with_all = ["strategy", "out"])]
    pub study: bool,

    /// grid / adaptive coarse pass: θi step, degrees [10; adaptive 20].
    #[arg(long)]
    pub theta_i_step_deg: Option<f64>,
    /// grid / adaptive coarse pass: θo step, degrees [10; adaptive 20].
    #[arg(long)]
    pub theta_o_step_deg: Option<f64>,
    /// grid / adaptive coarse pass: φd step, degrees [30; adaptive 45].
    #[arg(long)]
    pub phi_d_step_deg: Option<f64>,
    /// grid / adaptive coarse pass: φi step, degrees — an anisotropic plan (φi over 0°…180°,
    /// φd over 0°…360°), for a rig with a sample rotation stage [none: isotropic].
    #[arg(long)]
    pub phi_i_step_deg: Option<f64>,
    /// grid: only the plane of incidence (φd = 0° and 180°).
    #[arg(long)]
    pub in_plane: bool,
    /// grid: largest θi and θo, degrees [the rig's max_theta_deg].
    #[arg(long)]
    pub theta_max_deg: Option<f64>,
    /// rusinkiewicz: θh bins (√ spacing) [12].
    #[arg(long)]
    pub theta_h_bins: Option<u32>,
    /// rusinkiewicz: θd bins [10].
    #[arg(long)]
    pub theta_d_bins: Option<u32>,
    /// rusinkiewicz: φd bins over 0°…180° [8].
    #[arg(long)]
    pub phi_d_bins: Option<u32>,
    /// rusinkiewicz: φh bins over 0°…180° — an anisotropic plan, for a rig with a sample
    /// rotation stage [none: isotropic].
    #[arg(long)]
    pub phi_h_bins: Option<u32>,
    /// list: CSV with header theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg.
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// list: rotate every pose about the normal to φi = 0 (isotropic materials only).
    #[arg(long)]
    pub isotropic: bool,
    /// adaptive: passes in all, the coarse one included [4].
    #[arg(long)]
    pub passes: Option<u32>,
    /// adaptive: poses in all [500].
    #[arg(long)]
    pub budget: Option<u32>,
    /// rgl: the fitted material whose NDF places the nodes (`gonio fit`'s fit.json).
    #[arg(long, value_name = "FIT")]
    pub fit: Option<PathBuf>,
    /// rgl: θi slices [8] (export the run with the same --rgl-theta-i).
    #[arg(long)]
    pub rgl_theta_i: Option<u32>,
    /// rgl: nodes per side of each slice [16] (export with the same --rgl-warp).
    #[arg(long)]
    pub rgl_warp: Option<u32>,
    /// estimate: mean frames per pose's exposure bracket [3].
    #[arg(long)]
    pub frames_per_pose: Option<f64>,
    /// estimate: mean exposure per frame, milliseconds [20].
    #[arg(long)]
    pub exposure_ms: Option<f64>,
    /// estimate: camera overhead per frame (readout, transfer), milliseconds [0].
    #[arg(long)]
    pub frame_overhead_ms: Option<f64>,
    /// estimate: the stored calibration the capture will use (`gonio calibrate --out`): its
    /// rig constant and measured frame overhead forecast the brackets on any camera, and the
    /// run takes no white-reference step.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
}

fn grid_spec(a: &Args, base: GridSpec) -> GridSpec {
    GridSpec {
        theta_i_step_deg: a.theta_i_step_deg.unwrap_or(base.theta_i_step_deg),
        theta_o_step_deg: a.theta_o_step_deg.unwrap_or(base.theta_o_step_deg),
        phi_d_step_deg: a.phi_d_step_deg.unwrap_or(base.phi_d_step_deg),
        in_plane: a.in_plane || base.in_plane,
        theta_max_deg: a.theta_max_deg.or(base.theta_max_deg),
        phi_i_step_deg: a.phi_i_step_deg.or(base.phi_i_step_deg),
    }
}

fn spec(a: &Args, strategy: Strategy) -> anyhow::Result<StrategySpec> {
    Ok(match strategy {
        Strategy::Grid => StrategySpec::Grid(grid_spec(a, GridSpec::default())),
        Strategy::Rusinkiewicz => {
            let d = RusinkiewiczSpec::default();
            StrategySpec::Rusinkiewicz(RusinkiewiczSpec {
                theta_h_bins: a.theta_h_bins.unwrap_or(d.theta_h_bins),
                theta_d_bins: a.theta_d_bins.unwrap_or(d.theta_d_bins),
                phi_d_bins: a.phi_d_bins.unwrap_or(d.phi_d_bins),
                phi_h_bins: a.phi_h_bins,
            })
        }
        Strategy::List => {
            let path = a.poses.as_ref().context("--strategy list needs --poses FILE.csv")?;
            StrategySpec::List(ListSpec {
                path: path.display().to_string(),
                isotropic: a.isotropic,
            })
        }
        Strategy::Rgl => {
            let fit =
                a.fit.as_ref().context("--strategy rgl needs --fit FIT (a fitted material)")?;
            let material = gonio_brdf::Material::from_path(fit)
                .with_context(|| format!("reading the fitted material {}", fit.display()))?;
            StrategySpec::Rgl(RglSpec {
                material,
                theta_i: a.rgl_theta_i.unwrap_or(8),
                warp: a.rgl_warp.unwrap_or(16),
            })
        }
        Strategy::Adaptive => {
            let d = AdaptiveSpec::default();
            StrategySpec::Adaptive(AdaptiveSpec {
                coarse: grid_spec(a, d.coarse),
                passes: a.passes.unwrap_or(d.passes),
                budget: a.budget.unwrap_or(d.budget),
            })
        }
    })
}

/// A stored calibration file: the `measure::Calibration` as JSON, either bare or as the
/// `calibration` member of a wrapper object (a versioned file).
fn read_calibration(path: &std::path::Path) -> anyhow::Result<gonio::measure::Calibration> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the calibration {}", path.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let inner = value.get("calibration").cloned().unwrap_or(value);
    gonio::measure::Calibration::from_stored(&inner)
        .with_context(|| format!("{} is not a gonio calibration", path.display()))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(path) = &args.show {
        let plan = Plan::load(path)?;
        println!("{}", plan.summary());
        return Ok(());
    }
    let config = RigConfig::load_or_default(args.config.as_deref())?;
    let mut planner = Planner::new(&config);
    if let Some(f) = args.frames_per_pose {
        planner.exposure.frames_per_pose = f;
    }
    if let Some(ms) = args.exposure_ms {
        planner.exposure.mean_exposure_s = ms / 1000.0;
    }
    if let Some(ms) = args.frame_overhead_ms {
        planner.exposure.frame_overhead_s = ms / 1000.0;
    }
    if args.frames_per_pose.is_some()
        || args.exposure_ms.is_some()
        || args.frame_overhead_ms.is_some()
    {
        planner.assume_exposures("as given on the command line");
    }
    if args.study {
        let rows = study::run(&planner, &study::study_specs())?;
        print!("{}", study::StudyTable(&rows));
        return Ok(());
    }
    let strategy = args.strategy.context("--strategy is required")?;
    let out = args.out.as_ref().context("--out is required")?;
    let mut plan = planner.plan(&spec(&args, strategy)?)?;
    if let Some(path) = &args.calibration {
        let cal = read_calibration(path)?;
        let home = planner.kinematics.home_ticks();
        plan.estimate = Some(planner.estimate_with(&plan.poses, &home, Some(&cal))?);
    }
    plan.save(out)?;
    println!("{}", plan.summary());
    println!("wrote {}", out.display());
    Ok(())
}
