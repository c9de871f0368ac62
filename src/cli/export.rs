//! `gonio export [RUN] --format csv|merl|json|rgl|astm --out FILE [--from-fit fit.json]`:
//! writes a run out as CSV (+ `<FILE>.json` metadata), a MERL binary table, one JSON document
//! with everything, an RGL `.bsdf` (Mitsuba 3; spectral: pbrt-v4) or an ASTM E1392 table —
//! from the samples, or (MERL, RGL, ASTM) from a fitted material, with or without the run.
//! An anisotropic run's MERL table needs `--isotropic-average`; its RGL file comes from a fit.
//! Thin: arguments in, `export` does the work.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context};

use gonio::export::rgl::{PhiRange, RglLayout, RglOptions, RglResolution, Values};
use gonio::export::{self, AnisotropicRun, Format, MerlBinning, MerlMethod, Resampling};
use gonio::fit::{fit_run, ModelChoice};
use gonio::store::RunStore;
use gonio_brdf::Material;

#[derive(Debug, clap::Args)]
#[command(after_help = "\
RGL from a run: the grid is the run's fit's (--fit, else an `auto` fit of the run made now); \
each node takes the nearest sample within --rgl-radius degrees (in θi, θo and φd), carried to \
the node by the fit, and the gaps take the fit; the sidecar counts both. RGL from a fit \
(--from-fit) needs no run. Resolution: --rgl-theta-i slices × --rgl-warp² nodes (× \
--rgl-azimuths + 1 φi slices for the full range). --spectral writes `spectra` + `wavelengths` \
(Mitsuba's spectral variants, pbrt-v4) instead of `rgb` (Mitsuba's RGB variants).")]
pub struct Args {
    /// The run file (written by `gonio capture` or the daemon); optional with --from-fit.
    pub run: Option<PathBuf>,
    /// What to write.
    #[arg(long, value_enum)]
    pub format: Format,
    /// The output file.
    #[arg(long)]
    pub out: PathBuf,
    /// MERL, RGL, ASTM: fill the file from this fitted material (`gonio fit`'s fit.json, or
    /// any material file) instead of the measured samples.
    #[arg(long, value_name = "FIT")]
    pub from_fit: Option<PathBuf>,
    /// RGL from a run: the fit whose grid and gap values to use (default: fit the run now).
    #[arg(long, value_name = "FIT")]
    pub fit: Option<PathBuf>,
    /// MERL from samples only: an empty bin within this many bin steps (in each of θh, θd, φd)
    /// of a measured bin takes the nearest measured bins' mean; 0 = only measured bins.
    #[arg(long, default_value_t = 0, value_name = "BINS")]
    pub merl_radius: u32,
    /// MERL from samples only: each bin the value at its centre, estimated from the samples
    /// near it at their measured angles (a local quadratic in ln f, no model fitted); a bin
    /// without enough samples around it stays -1. The sidecar states the rule and counts the
    /// bins. Instead of binning (each bin the mean of the samples in it); not with
    /// --merl-radius.
    #[arg(long)]
    pub merl_resample: bool,
    /// MERL from samples of an anisotropic run (the light at more than one azimuth of the
    /// sample: a turned sample stage, a four-axis plan): bin it anyway, each bin the mean over
    /// φh (the sample's rotation), and say so in the sidecar; without it such a run is refused.
    #[arg(long)]
    pub isotropic_average: bool,
    /// RGL: θi slices.
    #[arg(long, default_value_t = RglResolution::default().theta_i, value_name = "N")]
    pub rgl_theta_i: usize,
    /// RGL: nodes per side of each slice's value grid.
    #[arg(long, default_value_t = RglResolution::default().warp, value_name = "N")]
    pub rgl_warp: usize,
    /// RGL: write `spectra` + `wavelengths` (the RGB values uplifted to spectra, see the
    /// sidecar) instead of `rgb`: the file pbrt-v4 and Mitsuba's spectral variants read.
    #[arg(long)]
    pub spectral: bool,
    /// RGL: cover the full φi range with N incidence azimuths (N + 1 φi slices from −180° to
    /// 180°) instead of one isotropic slice, for anisotropic materials: N + 1 times the size
    /// (pbrt-v4 and Mitsuba read isotropic files too). 0 = isotropic.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub rgl_azimuths: usize,
    /// RGL from a run: how near (degrees, in each of θi, θo, φd) a sample must be to a node.
    #[arg(long, default_value_t = 2.0, value_name = "DEG")]
    pub rgl_radius: f64,
    /// PAB-Opto: three CIE X, Y, Z columns instead of CIE Y alone.
    #[arg(long)]
    pub pab_xyz: bool,
}

fn material(path: &PathBuf) -> anyhow::Result<Material> {
    Material::from_path(path)
        .with_context(|| format!("reading the fitted material {}", path.display()))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let from_fit_ok = matches!(
        args.format,
        Format::Merl
            | Format::Rgl
            | Format::Astm
            | Format::MitsubaXml
            | Format::PabOpto
            | Format::BrdfExplorer
    );
    if args.from_fit.is_some() && !from_fit_ok {
        bail!("--from-fit applies to --format merl, rgl, astm, mitsuba-xml, pabopto and brdf-explorer only");
    }
    let fit_only = matches!(args.format, Format::MitsubaXml | Format::BrdfExplorer);
    if fit_only && args.from_fit.is_none() {
        bail!("--format mitsuba-xml and brdf-explorer need --from-fit FIT (they describe a fitted material)");
    }
    if args.merl_radius != 0 && (args.format != Format::Merl || args.from_fit.is_some()) {
        bail!("--merl-radius applies to --format merl from samples only");
    }
    if args.merl_resample && (args.format != Format::Merl || args.from_fit.is_some()) {
        bail!("--merl-resample applies to --format merl from samples only");
    }
    if args.merl_resample && args.merl_radius != 0 {
        bail!(
            "--merl-resample and --merl-radius {} exclude each other: a resampled table fills \
             the bins between samples itself (give one of them)",
            args.merl_radius
        );
    }
    if args.isotropic_average && (args.format != Format::Merl || args.from_fit.is_some()) {
        bail!("--isotropic-average applies to --format merl from samples only");
    }
    if args.fit.is_some() && (args.format != Format::Rgl || args.from_fit.is_some()) {
        bail!("--fit applies to --format rgl from a run (use --from-fit for a file from the fit alone)");
    }
    if !(args.rgl_radius.is_finite() && args.rgl_radius > 0.0 && args.rgl_radius <= 90.0) {
        bail!("--rgl-radius {} must be in (0, 90] degrees", args.rgl_radius);
    }
    if (args.spectral || args.rgl_azimuths != 0) && args.format != Format::Rgl {
        bail!("--spectral and --rgl-azimuths apply to --format rgl only");
    }
    let res =
        RglResolution { theta_i: args.rgl_theta_i, warp: args.rgl_warp, ..Default::default() };
    export::rgl::check_resolution(res).map_err(anyhow::Error::msg)?;
    let phi = match args.rgl_azimuths {
        0 => PhiRange::Isotropic,
        azimuths => PhiRange::Full { azimuths },
    };
    phi.check().map_err(anyhow::Error::msg).context("--rgl-azimuths")?;
    let values = if args.spectral { Values::Spectral } else { Values::Rgb };
    let rgl_opts = RglOptions { res, layout: RglLayout { phi, values } };
    let store = match &args.run {
        Some(run) => Some(RunStore::open(run)?),
        None if args.from_fit.is_some() => None,
        None => bail!("a RUN file is needed (only --from-fit exports go without one)"),
    };
    if let (Some(store), Some(run)) = (&store, &args.run) {
        if let Some(why) = export::incomplete(store)? {
            eprintln!("warning: {}: {why}; the export holds only what was measured", run.display());
        }
    }
    let out = &args.out;
    let side = export::sidecar_path(out);
    match (args.format, &store, &args.from_fit) {
        (Format::Csv, Some(store), _) => {
            let side = export::write_csv(store, out)?;
            let n = store.measured_count()?;
            println!("wrote {} ({n} rows) and {}", out.display(), side.display());
        }
        (Format::Json, Some(store), _) => {
            export::write_json(store, out)?;
            println!("wrote {}", out.display());
        }
        (Format::Merl, store, Some(fit)) => {
            let m = material(fit)?;
            export::write_merl_from_material(&m, store.as_ref(), Some(fit), out)?;
            println!(
                "wrote {} (MERL, every bin from the fitted {} material) and {}",
                out.display(),
                m.model_name(),
                side.display()
            );
        }
        (Format::Merl, Some(store), None) => {
            let anisotropic = if args.isotropic_average {
                AnisotropicRun::IsotropicAverage
            } else {
                AnisotropicRun::Refuse
            };
            let method = if args.merl_resample {
                MerlMethod::Resampled(Resampling::default())
            } else {
                MerlMethod::Binned(MerlBinning { radius: args.merl_radius })
            };
            let written = export::write_merl_from_run(store, out, method, anisotropic)?;
            let fill = written.fill;
            match &written.isotropic_average {
                Some(a) => println!("{}", a.statement()),
                None if args.isotropic_average => println!(
                    "the run is isotropic (the light at one azimuth of the sample): \
                     --isotropic-average had nothing to average, the table is as without it"
                ),
                None => {}
            }
            match &written.resampled {
                Some(r) => println!(
                    "wrote {} (MERL resampled to the bin centres from {} samples: {} bins \
                     filled, {} of them holding a sample of their own; holes near samples: {} \
                     with too few, {} not surrounded; the rest -1) and {}",
                    out.display(),
                    r.samples_used,
                    r.filled_bins,
                    r.filled_with_own_samples,
                    r.holes_too_few,
                    r.holes_not_surrounded,
                    side.display()
                ),
                None => println!(
                    "wrote {} (MERL from {} samples: {} bins measured, {} from neighbours, the \
                     rest -1) and {}",
                    out.display(),
                    fill.samples_used,
                    fill.bins_with_samples,
                    fill.bins_from_neighbours,
                    side.display()
                ),
            }
        }
        (Format::Rgl, store, Some(fit)) => {
            let m = material(fit)?;
            let t0 = Instant::now();
            let r = export::write_rgl_from_material(&m, store.as_ref(), Some(fit), rgl_opts, out)?;
            println!(
                "wrote {} (RGL .bsdf, {}, {} bytes, {} φi × {} θi × {}² nodes from the fitted {} \
                 material, {:.2} s) and {}",
                out.display(),
                if args.spectral { "spectral" } else { "RGB" },
                r.bytes,
                phi.phi_i().len(),
                res.theta_i,
                res.warp,
                m.model_name(),
                t0.elapsed().as_secs_f64(),
                side.display()
            );
        }
        (Format::Rgl, Some(store), None) => {
            // Refused before the fit below is spent on it.
            export::rgl::check_isotropic_run(&export::run_azimuths(store)?)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("{}: the RGL file from the run", out.display()))?;
            let (m, fit_file) = match &args.fit {
                Some(f) => (material(f)?, Some(f.as_path())),
                None => {
                    let o = fit_run(store, ModelChoice::Auto)
                        .map_err(anyhow::Error::msg)
                        .context("fitting the run for the RGL grid and its gaps (or give --fit)")?;
                    eprintln!(
                        "fitted {} to the run for the grid and the gaps",
                        o.material.model_name()
                    );
                    (o.material, None)
                }
            };
            let r =
                export::write_rgl_from_run(store, &m, fit_file, rgl_opts, args.rgl_radius, out)?;
            let f = r.fill.unwrap_or_default();
            println!(
                "wrote {} (RGL .bsdf, {} bytes: {} nodes from samples, {} from the fit, {} below \
                 the horizon) and {}",
                out.display(),
                r.bytes,
                f.nodes_from_samples,
                f.nodes_from_fit,
                f.nodes_below_horizon,
                side.display()
            );
        }
        (Format::Astm, _, Some(fit)) => {
            let m = material(fit)?;
            let n = export::write_astm_from_material(&m, Some(fit), out)?;
            println!(
                "wrote {} (ASTM E1392, {n} rows from the fitted material) and {}",
                out.display(),
                side.display()
            );
        }
        (Format::Astm, Some(store), None) => {
            let n = export::write_astm_from_run(store, out)?;
            println!("wrote {} (ASTM E1392, {n} rows) and {}", out.display(), side.display());
        }
        (Format::MitsubaXml, _, Some(fit)) => {
            let m = material(fit)?;
            let misfit = export::write_mitsuba_xml(&m, out)?;
            println!(
                "wrote {} (Mitsuba 3 XML refitted to the {} material, relative RMS misfit {:.2}%)",
                out.display(),
                m.model_name(),
                100.0 * misfit
            );
        }
        (Format::PabOpto, store, fit) => {
            let m = fit.as_ref().map(material).transpose()?;
            let c = if args.pab_xyz {
                export::pabopto::Colorimetry::Xyz
            } else {
                export::pabopto::Colorimetry::Y
            };
            let files = export::write_pabopto(store.as_ref(), m.as_ref(), c, out)?;
            println!(
                "wrote {} PAB-Opto files (one per incidence) into {}",
                files.len(),
                out.display()
            );
        }
        (Format::BrdfExplorer, _, Some(fit)) => {
            let m = material(fit)?;
            let text = export::brdf_explorer::brdf_text(&m).map_err(anyhow::Error::msg)?;
            std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
            println!(
                "wrote {} (BRDF Explorer analytic .brdf of the {} material)",
                out.display(),
                m.model_name()
            );
        }
        (_, None, _) | (Format::MitsubaXml | Format::BrdfExplorer, _, None) => {
            bail!("this export needs a RUN file")
        }
    }
    Ok(())
}
