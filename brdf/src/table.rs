//! `MeasuredTable`: a tabulated isotropic BRDF on MERL's grid (90 θh × 90 θd × 180 φd bins,
//! DESIGN.md §7) — binning rules, bin centres, filling from a model, nearest and interpolating
//! lookups. The binary file format (header, byte order, scales) is `merl`'s.

use glam::DVec3;
use std::f64::consts::{FRAC_PI_2, PI};

use crate::coords::{from_half_diff, to_half_diff, HalfDiff};
use crate::microfacet::HORIZON_COS;
use crate::models::Brdf;

/// Number of θh bins (non-linear: bin = ⌊√(θh_deg · 90)⌋).
pub const THETA_H_BINS: usize = 90;
/// Number of θd bins (1° each).
pub const THETA_D_BINS: usize = 90;
/// Number of φd bins (1° each over [0°, 180°)).
pub const PHI_D_BINS: usize = 180;
/// Bins per channel: 1,458,000.
pub const BINS: usize = THETA_H_BINS * THETA_D_BINS * PHI_D_BINS;
/// MERL's per-channel scale: f = stored value × SCALE (R, G, B).
pub const SCALE: [f64; 3] = [1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0];
/// The stored value of a bin without data (in every channel).
pub const NO_DATA: f64 = -1.0;

/// What can go wrong with a table or its file.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("MERL file {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("MERL file {origin}: bad header {found:?}; expected [90, 90, 180] (θh, θd, φd bins)")]
    BadHeader { origin: String, found: [i32; 3] },
    #[error("MERL file {origin}: {found} bytes; a MERL table is exactly {expected} bytes")]
    WrongSize { origin: String, expected: u64, found: u64 },
    #[error("bin {index}: value {value} in channel {channel} is not finite and ≥ 0")]
    InvalidValue { index: usize, channel: usize, value: f64 },
    #[error("bin index {index} is out of range (a table has {BINS} bins)")]
    IndexOutOfRange { index: usize },
}

/// An isotropic BRDF table on MERL's grid. Values are kept as MERL stores them (f / SCALE per
/// channel, −1 for no data), so reading and writing a file is exact.
#[derive(Clone, PartialEq)]
pub struct MeasuredTable {
    /// All R, then all G, then all B; bin index φd + 180·θd + 180·90·θh.
    pub(crate) raw: Vec<f64>,
}

impl std::fmt::Debug for MeasuredTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MeasuredTable {{ {} of {} bins filled }}", self.filled_bins(), BINS)
    }
}

impl MeasuredTable {
    /// A table with no data in any bin.
    pub fn empty() -> Self {
        Self { raw: vec![NO_DATA; 3 * BINS] }
    }

    /// The table of a model: every bin holds f at the bin's centre ([`Self::bin_center`], with
    /// φh = 0); bins whose centre puts ωi or ωo at or below the horizon hold no data (as in
    /// MERL's measured files).
    pub fn filled_from(brdf: &dyn Brdf) -> Self {
        let mut t = Self::empty();
        for idx in 0..BINS {
            let (theta_h, theta_d, phi_d) = Self::bin_center(idx);
            let (wi, wo) = from_half_diff(HalfDiff { theta_h, phi_h: 0.0, theta_d, phi_d });
            if wi.z > HORIZON_COS && wo.z > HORIZON_COS {
                let f = brdf.eval(wi, wo);
                for (ch, v) in f.iter().enumerate() {
                    t.raw[ch * BINS + idx] = v / SCALE[ch];
                }
            }
        }
        t
    }

    /// MERL's bin of half/difference angles (radians): θh bin ⌊√(θh_deg·90)⌋, θd bin ⌊θd_deg⌋,
    /// φd bin ⌊φd_deg⌋ after folding φd into [0°, 180°) by reciprocity; each clamped to its
    /// range. Index = φd + 180·θd + 180·90·θh.
    pub fn bin_index(theta_h: f64, theta_d: f64, phi_d: f64) -> usize {
        let ih = if theta_h <= 0.0 {
            0
        } else {
            (((theta_h / FRAC_PI_2 * 90.0) * 90.0).sqrt() as usize).min(THETA_H_BINS - 1)
        };
        let id = ((theta_d / FRAC_PI_2 * 90.0).max(0.0) as usize).min(THETA_D_BINS - 1);
        let pd = phi_d.rem_euclid(PI);
        let ip = ((pd / PI * 180.0).max(0.0) as usize).min(PHI_D_BINS - 1);
        ip + PHI_D_BINS * (id + THETA_D_BINS * ih)
    }

    /// The bin of a direction pair (unit vectors); `None` when ωi = −ωo.
    pub fn bin_index_of(wi: DVec3, wo: DVec3) -> Option<usize> {
        let hd = to_half_diff(wi, wo)?;
        Some(Self::bin_index(hd.theta_h, hd.theta_d, hd.phi_d))
    }

    /// The (θh, θd, φd) bin numbers of an index.
    pub fn bin_coords(idx: usize) -> (usize, usize, usize) {
        let ip = idx % PHI_D_BINS;
        let id = (idx / PHI_D_BINS) % THETA_D_BINS;
        let ih = idx / (PHI_D_BINS * THETA_D_BINS);
        (ih, id, ip)
    }

    /// Centre of a bin, (θh, θd, φd) in radians: θh_deg = (i + ½)²/90 (the middle in MERL's
    /// √ spacing), θd_deg = j + ½, φd_deg = k + ½. Indices ≥ BINS are clamped to the last bin.
    pub fn bin_center(idx: usize) -> (f64, f64, f64) {
        let (ih, id, ip) = Self::bin_coords(idx.min(BINS - 1));
        let u = ih as f64 + 0.5;
        (
            (u * u / 90.0).to_radians(),
            (id as f64 + 0.5).to_radians(),
            (ip as f64 + 0.5).to_radians(),
        )
    }

    /// f of a bin (RGB, 1/sr) as MERL's reader computes it (stored × SCALE), or `None` when the
    /// bin has no data (any channel negative) or the index is out of range.
    pub fn get_bin(&self, idx: usize) -> Option<[f64; 3]> {
        if idx >= BINS {
            return None;
        }
        let r = self.raw_bin(idx);
        if r.iter().any(|v| v.is_nan() || *v < 0.0) {
            return None;
        }
        Some([r[0] * SCALE[0], r[1] * SCALE[1], r[2] * SCALE[2]])
    }

    /// The stored (file) values of a bin, −1 for no data. Panics if `idx >= BINS`.
    pub fn raw_bin(&self, idx: usize) -> [f64; 3] {
        [self.raw[idx], self.raw[BINS + idx], self.raw[2 * BINS + idx]]
    }

    /// Sets f of a bin (RGB, 1/sr; finite and ≥ 0). Stored as f / SCALE, so [`Self::get_bin`]
    /// returns it to within an ulp or so.
    pub fn set_bin(&mut self, idx: usize, rgb: [f64; 3]) -> Result<(), TableError> {
        if idx >= BINS {
            return Err(TableError::IndexOutOfRange { index: idx });
        }
        for (channel, &value) in rgb.iter().enumerate() {
            if !(value.is_finite() && value >= 0.0) {
                return Err(TableError::InvalidValue { index: idx, channel, value });
            }
        }
        for (ch, v) in rgb.iter().enumerate() {
            self.raw[ch * BINS + idx] = v / SCALE[ch];
        }
        Ok(())
    }

    /// Marks a bin as having no data (−1 in every channel); out-of-range indices are ignored.
    pub fn clear_bin(&mut self, idx: usize) {
        if idx < BINS {
            for ch in 0..3 {
                self.raw[ch * BINS + idx] = NO_DATA;
            }
        }
    }

    /// How many bins hold data.
    pub fn filled_bins(&self) -> usize {
        (0..BINS).filter(|&i| self.get_bin(i).is_some()).count()
    }

    /// f of the bin the pair falls in, as MERL readers look it up; `None` for no data or
    /// ωi = −ωo.
    pub fn lookup_nearest(&self, wi: DVec3, wo: DVec3) -> Option<[f64; 3]> {
        self.get_bin(Self::bin_index_of(wi, wo)?)
    }

    /// f interpolated trilinearly between the centres of the 8 surrounding bins — in √θh (the
    /// table's own spacing), θd and φd (periodic over 180°) — ignoring corners without data
    /// and renormalizing the weights; falls back to [`Self::lookup_nearest`] when no corner
    /// with weight has data.
    pub fn lookup_interpolated(&self, wi: DVec3, wo: DVec3) -> Option<[f64; 3]> {
        let hd = to_half_diff(wi, wo)?;
        let u = ((hd.theta_h.max(0.0).to_degrees() * 90.0).sqrt() - 0.5)
            .clamp(0.0, (THETA_H_BINS - 1) as f64);
        let v = (hd.theta_d.to_degrees() - 0.5).clamp(0.0, (THETA_D_BINS - 1) as f64);
        let w = hd.phi_d.rem_euclid(PI).to_degrees() - 0.5;
        let (i0, t) = split(u, THETA_H_BINS);
        let (j0, s) = split(v, THETA_D_BINS);
        let wf = w.floor();
        let r = w - wf;
        let k0 = (wf as i64).rem_euclid(PHI_D_BINS as i64) as usize;
        let mut acc = [0.0; 3];
        let mut wsum = 0.0;
        for (di, wt_i) in [(0, 1.0 - t), (1, t)] {
            for (dj, wt_j) in [(0, 1.0 - s), (1, s)] {
                for (dk, wt_k) in [(0, 1.0 - r), (1, r)] {
                    let weight = wt_i * wt_j * wt_k;
                    if weight <= 0.0 {
                        continue;
                    }
                    let ih = (i0 + di).min(THETA_H_BINS - 1);
                    let id = (j0 + dj).min(THETA_D_BINS - 1);
                    let ip = (k0 + dk) % PHI_D_BINS;
                    if let Some(f) = self.get_bin(ip + PHI_D_BINS * (id + THETA_D_BINS * ih)) {
                        for ch in 0..3 {
                            acc[ch] += weight * f[ch];
                        }
                        wsum += weight;
                    }
                }
            }
        }
        if wsum > 1e-12 {
            Some(acc.map(|a| a / wsum))
        } else {
            self.lookup_nearest(wi, wo)
        }
    }
}

/// Integer part (clamped to the last bin) and fraction of a continuous bin coordinate.
fn split(x: f64, bins: usize) -> (usize, f64) {
    let i = (x.floor() as usize).min(bins - 1);
    (i, x - i as f64)
}

impl Brdf for MeasuredTable {
    /// Nearest-bin lookup; 0 at or below the horizon and where the table has no data.
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        if !(wi.z > HORIZON_COS && wo.z > HORIZON_COS) {
            return [0.0; 3];
        }
        self.lookup_nearest(wi, wo).unwrap_or([0.0; 3])
    }
}
