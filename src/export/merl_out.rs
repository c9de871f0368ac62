//! MERL tables out of a run (DESIGN §7): from the measured samples — each binned by its
//! MEASURED angles into MERL's (θh, θd, φd) bins, φd folded by reciprocity, bins averaged — or
//! from a fitted material. The table type, its binning and the file format are `gonio_brdf`'s;
//! this module owns only which samples go where and the "near enough" rule.

use gonio_brdf::table::{BINS, PHI_D_BINS, THETA_D_BINS, THETA_H_BINS};
use gonio_brdf::{Material, MeasuredTable};
use serde::Serialize;

use crate::sample::{flags, Sample};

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
    /// Samples left out: flagged OCCLUDED (no BRDF value) or with no half vector (ωi = −ωo).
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
            Some(idx) if s.flags & flags::OCCLUDED == 0 => {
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
