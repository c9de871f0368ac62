//! MERL tables out of a run (DESIGN §7): from the measured samples — each binned by its
//! MEASURED angles into MERL's (θh, θd, φd) bins, φd folded by reciprocity, bins averaged, or
//! resampled to the bin centres (`resample`) — or from a fitted material. An anisotropic run (`isotropy`'s rule) is refused unless its
//! isotropic average is asked for, and then the sidecar says what was averaged. The table
//! type, its binning and the file format are `gonio_brdf`'s; this module owns only which
//! samples go where, the "near enough" rule and the account of an isotropic average.

use std::collections::BTreeMap;
use std::path::Path;

use gonio_brdf::coords::to_half_diff;
use gonio_brdf::table::{BINS, PHI_D_BINS, THETA_D_BINS, THETA_H_BINS};
use gonio_brdf::{Material, MeasuredTable};
use serde::Serialize;
use serde_json::json;

use super::isotropy::{self, folded_phi_i_deg, Azimuths};
use super::resample::{merl_resampled, ResampleFill, Resampling};
use super::ExportError;
use super::{format_sidecar, pretty, sidecar_path, write_file, write_table};
use crate::sample::Sample;
use crate::store::RunStore;

/// How far a sample reaches in the table.
///
/// "Near enough" is defined in bin steps: a bin gets data from the samples that fall inside it
/// (their mean, per channel). With `radius` r > 0, a bin with no sample of its own also gets
/// data when some occupied bin lies within r steps in each of the θh, θd and φd bin numbers
/// (Chebyshev distance; φd wraps around at 180° as MERL's folding implies): it takes the mean
/// of the samples of the occupied bins at the smallest such distance. Every other bin is −1.
/// The default, r = 0, puts data only where something was measured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct MerlBinning {
    pub radius: u32,
}

/// What a table from samples holds (written to the MERL file's sidecar JSON).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MerlFill {
    /// Samples binned.
    pub samples_used: usize,
    /// Samples left out: no usable BRDF value (`Sample::has_value`: occluded, saturated, no
    /// value) or no half vector (ωi = −ωo).
    pub samples_excluded: usize,
    /// Bins holding the mean of their own samples.
    pub bins_with_samples: usize,
    /// Empty bins filled from occupied bins within `radius`.
    pub bins_from_neighbours: usize,
    /// Bins whose mean came out negative in some channel (noise around zero) and were stored
    /// as 0 there, since MERL reserves negative values for "no data".
    pub bins_clamped: usize,
    /// Bins holding data in the end (the rest are −1).
    pub filled_bins: usize,
}

/// How a MERL table from samples is made: binned (each bin the mean of the samples in it,
/// read as if at its centre) or resampled (each bin the value at its centre, `resample`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum MerlMethod {
    Binned(MerlBinning),
    Resampled(Resampling),
}

impl From<MerlBinning> for MerlMethod {
    fn from(b: MerlBinning) -> Self {
        MerlMethod::Binned(b)
    }
}

impl From<Resampling> for MerlMethod {
    fn from(r: Resampling) -> Self {
        MerlMethod::Resampled(r)
    }
}

/// The MERL table of `samples` by `method`, its fill and, resampled, the resampling's
/// account. For the resampled table, `MerlFill` counts the samples, the bins holding samples
/// of their own among the filled ones, the clamped and the filled bins (none from neighbours).
pub fn merl_table(
    samples: &[Sample],
    method: impl Into<MerlMethod>,
) -> (MeasuredTable, MerlFill, Option<ResampleFill>) {
    match method.into() {
        MerlMethod::Binned(b) => {
            let (t, f) = merl_from_samples(samples, b);
            (t, f, None)
        }
        MerlMethod::Resampled(r) => {
            let (t, rf) = merl_resampled(samples, r);
            let fill = MerlFill {
                samples_used: rf.samples_used,
                samples_excluded: rf.samples_excluded,
                bins_with_samples: rf.filled_with_own_samples,
                bins_from_neighbours: 0,
                bins_clamped: rf.bins_clamped,
                filled_bins: rf.filled_bins,
            };
            (t, fill, Some(rf))
        }
    }
}

/// Per-bin running sums.
#[derive(Clone, Copy, Default)]
struct Acc {
    sum: [f64; 3],
    n: u32,
}

/// The MERL table of `samples` under `binning` and what went into it.
pub fn merl_from_samples(samples: &[Sample], binning: MerlBinning) -> (MeasuredTable, MerlFill) {
    let mut fill = MerlFill::default();
    let mut own: std::collections::BTreeMap<usize, Acc> = Default::default();
    for s in samples {
        let bin = MeasuredTable::bin_index_of(s.measured.wi(), s.measured.wo());
        match bin {
            Some(idx) if s.has_value() => {
                let a = own.entry(idx).or_default();
                for (c, v) in s.brdf.iter().enumerate() {
                    a.sum[c] += v;
                }
                a.n += 1;
                fill.samples_used += 1;
            }
            _ => fill.samples_excluded += 1,
        }
    }
    fill.bins_with_samples = own.len();
    // Neighbour fill: for each empty bin within `radius`, the occupied bins at the least
    // Chebyshev distance, pooled.
    let mut near: std::collections::HashMap<usize, (u32, Acc)> = Default::default();
    let r = binning.radius as i64;
    if r > 0 {
        for (&idx, a) in &own {
            let (ih, id, ip) = MeasuredTable::bin_coords(idx);
            for dh in -r..=r {
                for dd in -r..=r {
                    for dp in -r..=r {
                        let (h, d) = (ih as i64 + dh, id as i64 + dd);
                        if h < 0 || h >= THETA_H_BINS as i64 || d < 0 || d >= THETA_D_BINS as i64 {
                            continue;
                        }
                        let p = (ip as i64 + dp).rem_euclid(PHI_D_BINS as i64);
                        let n = p as usize + PHI_D_BINS * (d as usize + THETA_D_BINS * h as usize);
                        if own.contains_key(&n) {
                            continue;
                        }
                        let dist = dh.abs().max(dd.abs()).max(dp.abs()) as u32;
                        let e = near.entry(n).or_insert((dist, Acc::default()));
                        if dist < e.0 {
                            *e = (dist, Acc::default());
                        }
                        if dist == e.0 {
                            for c in 0..3 {
                                e.1.sum[c] += a.sum[c];
                            }
                            e.1.n += a.n;
                        }
                    }
                }
            }
        }
    }
    fill.bins_from_neighbours = near.len();
    let mut table = MeasuredTable::empty();
    for (idx, a) in own.iter().map(|(&i, a)| (i, *a)).chain(near.iter().map(|(&i, (_, a))| (i, *a)))
    {
        let mean = a.sum.map(|s| s / f64::from(a.n));
        if mean.iter().any(|&m| m < 0.0) {
            fill.bins_clamped += 1;
        }
        // ok: idx < BINS by construction, and the mean of finite values (the store refuses
        // non-finite ones), clamped at 0, is finite and ≥ 0 — set_bin cannot fail.
        let _ = table.set_bin(idx, mean.map(|m| m.max(0.0)));
    }
    fill.filled_bins = fill.bins_with_samples + fill.bins_from_neighbours;
    debug_assert!(fill.filled_bins <= BINS);
    (table, fill)
}

/// The MERL table of a fitted material: every bin filled straight from the model
/// (`MeasuredTable::filled_from`).
pub fn merl_from_material(material: &Material) -> MeasuredTable {
    MeasuredTable::filled_from(material)
}

/// What a MERL export from samples does with an anisotropic run (`isotropy`'s rule).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AnisotropicRun {
    /// Refuse it with the reason and the ways out (the default, and the daemon's download).
    #[default]
    Refuse,
    /// Bin it anyway, averaging over φh, and say so (`gonio export --isotropic-average`).
    IsotropicAverage,
}

/// Smallest, median and largest of a count over bins, and the mean.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PerBin {
    pub min: usize,
    pub median: usize,
    pub max: usize,
    pub mean: f64,
}

impl PerBin {
    fn of(mut v: Vec<usize>) -> PerBin {
        if v.is_empty() {
            return PerBin::default();
        }
        v.sort_unstable();
        let mean = v.iter().sum::<usize>() as f64 / v.len() as f64;
        PerBin { min: v[0], median: v[v.len() / 2], max: v[v.len() - 1], mean }
    }
}

/// What the isotropic average of a run averaged (the sidecar's
/// `merl_source.isotropic_average`). MERL keeps (θh, θd, φd); the fourth Rusinkiewicz
/// coordinate, φh — the half vector's azimuth on the sample, which turns with the sample — is
/// what a bin's mean runs over.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IsotropicAverage {
    /// What was averaged, in words.
    pub averaged_over: &'static str,
    /// The run's azimuths under the rule (why it is anisotropic).
    pub azimuths: Azimuths,
    /// Bins holding samples of their own.
    pub bins: usize,
    /// Samples per such bin.
    pub samples_per_bin: PerBin,
    /// Sample orientations per bin: distinct folded φi (whole degrees) of its samples' plan
    /// poses (a cell's own azimuth is not a turn of the sample).
    pub orientations_per_bin: PerBin,
    /// Bins whose mean mixes samples of more than one orientation of the sample.
    pub bins_mixing_orientations: usize,
    /// The largest spread of φh (folded by a half turn) within one bin, degrees.
    pub max_phi_h_spread_deg: f64,
}

impl IsotropicAverage {
    /// One sentence for the terminal.
    pub fn statement(&self) -> String {
        let s = &self.samples_per_bin;
        format!(
            "isotropic average: each of {} bins holds the mean over φh (the half vector's \
             azimuth on the sample, i.e. the sample's rotation) of {}–{} samples (median {}, \
             mean {:.2}); {} bins mix samples of up to {} orientations of the sample \
             (folded φi), φh spread up to {:.1}° in one bin",
            self.bins,
            s.min,
            s.max,
            s.median,
            s.mean,
            self.bins_mixing_orientations,
            self.orientations_per_bin.max,
            self.max_phi_h_spread_deg
        )
    }
}

/// The smallest arc (degrees) of a circle of `period` degrees holding every value.
fn circular_span(values: &mut [f64], period: f64) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let wrap = values[0] + period - values[values.len() - 1];
    let widest_gap = values.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max);
    period - widest_gap
}

/// What binning `samples` as [`merl_from_samples`] does averages over φh: per bin (own
/// samples only, the bins neighbours borrow from are these), its samples, orientations (the
/// folded φi of each sample's pose in `plan`, by plan index) and φh spread.
pub fn isotropic_average(
    samples: &[Sample],
    plan: &[crate::pose::Pose],
    azimuths: Azimuths,
) -> IsotropicAverage {
    let mut bins: BTreeMap<usize, (usize, Vec<i64>, Vec<f64>)> = BTreeMap::new();
    for s in samples.iter().filter(|s| s.has_value()) {
        let (wi, wo) = (s.measured.wi(), s.measured.wo());
        let (Some(idx), Some(hd)) = (MeasuredTable::bin_index_of(wi, wo), to_half_diff(wi, wo))
        else {
            continue;
        };
        let b = bins.entry(idx).or_default();
        b.0 += 1;
        let pose = plan.get(s.plan_index as usize).unwrap_or(&s.nominal);
        b.1.push(folded_phi_i_deg(pose.phi_i_deg).round() as i64);
        b.2.push(hd.phi_h.to_degrees().rem_euclid(180.0));
    }
    let mut orientations = Vec::with_capacity(bins.len());
    let mut spread = 0.0_f64;
    for (_, (_, phis, phi_h)) in bins.iter_mut() {
        phis.sort_unstable();
        phis.dedup();
        orientations.push(phis.len());
        spread = spread.max(circular_span(phi_h, 180.0));
    }
    IsotropicAverage {
        averaged_over: "phi_h: the half vector's azimuth in the sample frame (the sample's \
                        rotation); each bin is the mean of its samples whatever their phi_h, \
                        as MERL's (theta_h, theta_d, phi_d) keeps no phi_h",
        azimuths,
        bins: bins.len(),
        samples_per_bin: PerBin::of(bins.values().map(|b| b.0).collect()),
        bins_mixing_orientations: orientations.iter().filter(|&&n| n > 1).count(),
        orientations_per_bin: PerBin::of(orientations),
        max_phi_h_spread_deg: spread,
    }
}

/// What [`write_merl_from_run`] wrote.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MerlWritten {
    pub fill: MerlFill,
    /// Set when the table was resampled: its account.
    pub resampled: Option<ResampleFill>,
    /// Set when the run is anisotropic and its isotropic average was asked for.
    pub isotropic_average: Option<IsotropicAverage>,
}

/// The resampled table's rule, for its sidecar (`resample`'s module doc at length).
const RESAMPLING_TEXT: &str = "each bin holds the value at its centre, estimated from the \
    usable samples (a value: not occluded, saturated or without one, under-noise estimates \
    included; with a half vector) at their measured angles: the weighted \
    least-squares quadratic (tricube weights, bandwidth 1.1 x the farthest neighbour) in ln f \
    per channel (f where a neighbour is <= 0) through the `neighbours` nearest samples within \
    `radius_bins`, in the directions they spread in (along one where their standard deviation \
    is under `thin_bins`, the value on them, for a centre within `off_bins` of them), distances in MERL's bin coordinates (sqrt(theta_h_deg*90), theta_d_deg, \
    phi_d_deg folded into [0, 180), periodic), no BRDF model; a bin is filled by the quadratic when \
    at least `min_samples` lie within the radius and the estimate's effective sample count \
    1/sum(l_i^2) is at least `min_effective`; else, at the edge of the samples' reach (the \
    nearest sample within `edge_reach_bins`), by the same quadratic with an effective count of \
    at least `edge_min_effective`, else the local linear (at least `min_samples_linear`, \
    effective count at least `linear_min_effective`), else the tricube-weighted mean of the \
    `mean_neighbours` nearest (at least `mean_min_samples`); an estimate outside its \
    neighbours' values widened by `range_sigmas` of their std is refused (quadratic: the next \
    order is tried) or clamped into them (linear), counted in resample_fill; the rest are -1, \
    as are bins whose centre is at or below the horizon; resample_fill counts the bins by the \
    order that filled them; a bin's sigma propagates each sample's independent std through \
    the estimate's weights and, for the linear and the mean, adds their bias in quadrature \
    (the linear's change to the mean of the same neighbours, the mean's weighted RMS spread \
    of its neighbours); relative_sigma summarizes it relative to the estimate (largest \
    channel; of ln f where fitted in ln f) over the bins resolved from zero (the estimate \
    above `resolved_sigmas` of its sigma in every channel), bins_not_resolved counts the rest \
    and not_resolved_sigma gives their absolute sigma (1/sr, to first order where fitted in \
    ln f; largest channel not resolved)";

/// How to get an anisotropic run out whole, for the refusal.
const MERL_WAYS_OUT: &str = "to bin it anyway, averaged over φh (the sample's rotation), give \
    `gonio export --format merl --isotropic-average`; to keep the orientation, export CSV or \
    JSON (φi in the sample frame) or fit it (`gonio fit RUN --model cook-torrance-aniso`) and \
    write the fit's full-φi RGL file (`gonio export --format rgl --from-fit FIT --rgl-azimuths \
    N`)";

/// Writes the MERL table of the run's measured samples to `out` by `method` (see
/// [`MerlBinning`] and `resample` for which bins get data) and a sidecar `<out>.json` saying
/// how the table was made and counting its bins. An anisotropic run (`isotropy`'s rule)
/// is refused (`ExportError::Format`, naming the reason and the ways out) unless `anisotropic`
/// asks for its isotropic average, which the sidecar then accounts for.
pub fn write_merl_from_run(
    store: &RunStore,
    out: &Path,
    method: impl Into<MerlMethod>,
    anisotropic: AnisotropicRun,
) -> Result<MerlWritten, ExportError> {
    let method = method.into();
    if let MerlMethod::Resampled(r) = method {
        r.check().map_err(|reason| ExportError::Format {
            path: out.to_path_buf(),
            format: "MERL",
            reason: format!("resampling: {reason}"),
        })?;
    }
    let samples = store.samples()?;
    if samples.is_empty() {
        return Err(ExportError::Empty {
            path: store.path().to_path_buf(),
            reason: "the run has no measured samples to put in a MERL table".into(),
        });
    }
    let plan = store.plan_poses()?;
    let azimuths = isotropy::azimuths(&store.pose_samples()?, &plan);
    let average = match (azimuths.refusal("a MERL table", MERL_WAYS_OUT), anisotropic) {
        (None, _) => None,
        (Some(reason), AnisotropicRun::Refuse) => {
            return Err(ExportError::Format { path: out.to_path_buf(), format: "MERL", reason })
        }
        (Some(_), AnisotropicRun::IsotropicAverage) => {
            Some(isotropic_average(&samples, &plan, azimuths))
        }
    };
    let (table, fill, resampled) = merl_table(&samples, method);
    write_table(&table, out)?;
    let mut source = match method {
        MerlMethod::Binned(binning) => json!({
            "from": "samples",
            "method": "binned",
            "binning": "each sample with a value (not occluded, saturated or without one; \
                        under-noise estimates included) by its measured angles; phi_d folded \
                        into [0, 180) by reciprocity; bins averaged per channel",
            "neighbour_radius_bins": binning.radius,
            "fill": fill,
        }),
        MerlMethod::Resampled(r) => json!({
            "from": "samples",
            "method": "resampled",
            "resampling": RESAMPLING_TEXT,
            "parameters": r,
            "min_samples": super::resample::MIN_SAMPLES,
            "thin_bins": super::resample::THIN_BINS,
            "off_bins": super::resample::OFF_BINS,
            "edge_reach_bins": super::resample::EDGE_REACH_BINS,
            "edge_min_effective": super::resample::EDGE_MIN_EFFECTIVE,
            "min_samples_linear": super::resample::MIN_SAMPLES_LINEAR,
            "linear_min_effective": super::resample::LINEAR_MIN_EFFECTIVE,
            "mean_neighbours": super::resample::MEAN_NEIGHBOURS,
            "mean_min_samples": super::resample::MEAN_MIN_SAMPLES,
            "range_sigmas": super::resample::RANGE_SIGMAS,
            "resolved_sigmas": super::resample::RESOLVED_SIGMAS,
            "fill": fill,
            "resample_fill": resampled,
        }),
    };
    if let Some(a) = &average {
        source["isotropic_average"] = json!(a);
        source["isotropic_average"]["statement"] = a.statement().into();
    }
    let meta = format_sidecar(Some(store), "gonio-merl-metadata/1", "merl_source", source)?;
    write_file(&sidecar_path(out), pretty(&meta).as_bytes())?;
    Ok(MerlWritten { fill, resampled, isotropic_average: average })
}
