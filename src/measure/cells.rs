//! Every pixel a sample (`[measure] cells = N`, issue 19): the region of interest split into
//! N × N cells, each a sample at the angles of the patch point its centre sees, with its own
//! value, sensor noise and budget (the patch model over the cell). Owns the pixel → patch map,
//! the split and the cells' values; the merge is `hdr`'s, the directions at a patch point
//! `gonio_brdf::patch`'s, storing `store`'s.

use gonio_brdf::{PatchGeometry, PatchWeight};
use serde::Serialize;

pub(super) mod local;

use local::Local;

use super::budget::{self, AngleModel, BudgetInputs, Value};
use super::calibration::Calibration;
use super::{MeasureError, PoseMeasurement};
use crate::config::RigConfig;
use crate::pose::Pose;
use crate::sample::{flags, Sample};

/// The pixel → patch map every cell's angles come from, as the run states it.
pub const PIXEL_MAP: &str = "the region of interest spans the patch edge to edge, columns along \
    the sample's x, rows along its y: pixel (x, y) of a W × H region sees the patch point \
    ((x + ½)/W − ½, (y + ½)/H − ½) · [sample] size_mm (the simulated camera's convention); a \
    cell's angles are those of its centre's point, from the encoder angles, [light] and \
    [camera] distance_mm";

/// One channel's merged per-pixel rates (DN/s, row-major) and their noise model: the per-pixel
/// variance `var` of a rate, its signal-independent part `floor` (read noise of the frames
/// and their darks), the per-pixel dark's part `dark_var` (inside `var`), and `level_var`,
/// the variance of a subtracted dark level common to every pixel (beside `var`). (DN/s)².
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChannelPixels {
    pub rate: Vec<f64>,
    pub var: f64,
    pub floor: f64,
    pub dark_var: f64,
    pub level_var: f64,
}

/// The three channels' [`ChannelPixels`] of one merge.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PixelRates {
    pub channels: [ChannelPixels; 3],
}

impl ChannelPixels {
    /// Per-pixel variance of a pixel whose rate is `r`, (DN/s)²: F + (V − F)⁺ · r / r̄ (photon
    /// noise grows with the signal, read noise does not), r̄ = `mean` the region's mean rate.
    pub(super) fn pixel_var(&self, r: f64, mean: f64) -> f64 {
        let scale = if mean > 0.0 { (r / mean).max(0.0) } else { 1.0 };
        self.floor + (self.var - self.floor).max(0.0) * scale
    }

    pub(super) fn mean(&self) -> f64 {
        self.rate.iter().sum::<f64>() / self.rate.len() as f64
    }
}

impl PixelRates {
    pub(super) fn set_channel(&mut self, c: usize, pixels: ChannelPixels) {
        self.channels[c] = pixels;
    }
}

/// A sample of one cell: `cell` = row · N + column (row along the sample's y).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CellSample {
    pub cell: u32,
    pub sample: Sample,
}

/// The split of a rig's frames into cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Cells {
    n: u32,
    geometry: PatchGeometry,
}

/// One cell's pixel spans and value, per channel (DN/s).
struct CellRate {
    /// Columns [x0, x1) and rows [y0, y1) of the region.
    x: (u32, u32),
    y: (u32, u32),
    rate: [f64; 3],
    /// Variance of `rate` from sensor noise, and the dark's part of it, (DN/s)².
    var: [f64; 3],
    dark_var: [f64; 3],
}

impl Cells {
    /// The cells of `config` (`[measure] cells`); `None` for one cell (one sample per pose).
    pub fn of(config: &RigConfig) -> Result<Option<Cells>, MeasureError> {
        let n = config.measure.cells;
        if n <= 1 {
            return Ok(None);
        }
        let geometry = PatchGeometry::new(
            config.sample.size_mm,
            config.light.distance_mm,
            config.camera.distance_mm,
            PatchWeight::Mean,
        )
        .map_err(|e| MeasureError::Cells { cells: n, reason: e.to_string() })?;
        Ok(Some(Cells { n, geometry }))
    }

    /// Cells along a side.
    pub fn per_side(&self) -> u32 {
        self.n
    }

    /// The samples of every cell of measurement `m`, taken at `actual` (encoder) angles and
    /// commanded as `nominal`, in cell order. Per cell, channel c:
    ///
    /// - rate r = the mean of its pixels' merged rates, corrected to the value at the cell's
    ///   centre by the cell's local surface (`local::fit`: ln R a cubic over the window of 3 × 3
    ///   cells around it): r + (M(0) − M̄), M the surface, M̄ its mean over the cell. Without
    ///   it the mean of a cell spanning a curved lobe is off by ½ tr(H Σ) — 3 % at 4 cells on a
    ///   40 mm patch at 200 mm, 15σ; the correction leaves ~10 % of that (noise off). Where
    ///   that surface does not describe its window (a lobe's edge sweeping across it: at
    ///   θi = θo = 80°, 10° off specular, ln R rises by ~9 over the 40 mm patch past a flat
    ///   diffuse floor, and a cell's mean was up to 4.6× its centre's value), the narrower
    ///   surfaces centred on the cell (`local::NARROW`: the cell alone, half of it, its central
    ///   2 × 2 pixels, of falling order) are fitted, and of those that describe their pixels
    ///   the one of least estimated error (its noise and its change at one order lower, in
    ///   quadrature) is taken; the cell's σ keeps its mean's noise beside the surface's
    ///   (conservative where the surface's value replaces the mean);
    /// - sensor noise: per-pixel variance V_cell = F + (V − F)⁺ · r / r̄ (photon noise grows with
    ///   the signal, read noise does not; V and F the region's, r̄ its mean rate), so
    ///   σ² = V_cell / n + var(dark level) + var(correction), n the cell's pixels;
    /// - angles: ωi', ωo' of the patch point at the cell's centre (`PatchGeometry::at`, the map
    ///   of [`PIXEL_MAP`]);
    /// - value f = r / (K · cos θi' · (d_l/r')²) (`Calibration::brdf` with the point's
    ///   irradiance relative to the centre's distance, E = I cos θi'/r'², DESIGN §5);
    /// - budget (`budget::of_value`): the patch part is what the correction still depends on,
    ///   |its change at one order lower| (a quadratic in ln R); the angle part uses the local
    ///   surface's slope at the centre; flags are the frame's (saturation, clipping, …) and the
    ///   cell's own PATCH_MODEL: no surface, wide or narrow, describes its window's pixels
    ///   (χ²/dof beyond its spread), and the cell keeps its uncorrected mean and the wide
    ///   surface's correction as its patch part, an estimate and not a bound.
    #[allow(clippy::too_many_arguments)]
    pub fn samples(
        &self,
        m: &PoseMeasurement,
        calibration: &Calibration,
        plan_index: u32,
        nominal: &Pose,
        actual: &Pose,
        rig_time_s: f64,
        angles: &AngleModel,
    ) -> Result<Vec<CellSample>, MeasureError> {
        let (w, h) = m.budget_inputs.roi_px;
        let rates = self.rates(&m.budget_inputs)?;
        let frame_flags = m.flags & !flags::PATCH_MODEL;
        let mut out = Vec::with_capacity(rates.len());
        for (k, cell) in rates.iter().enumerate() {
            let u = f64::from(cell.x.0 + cell.x.1) / f64::from(w) - 1.0;
            let v = f64::from(cell.y.0 + cell.y.1) / f64::from(h) - 1.0;
            let (wi, wo, g) = self.geometry.at(actual.wi(), actual.wo(), u, v);
            let (nwi, nwo, _) = self.geometry.at(nominal.wi(), nominal.wo(), u, v);
            let pose = Pose::from_dirs(wi, wo);
            let mut own_flags = 0;
            let (mut rate, mut std) = (cell.rate, cell.var.map(f64::sqrt));
            let mut patch = [None; 3];
            for c in 0..3 {
                let Some(l) = self.local(&m.budget_inputs, cell, c) else {
                    // No surface (too few pixels, a singular fit): the mean stands, its bias
                    // against the centre unknown.
                    own_flags |= flags::PATCH_MODEL;
                    continue;
                };
                // A surface that does not describe the window's pixels corrects nothing: the
                // mean stands, flagged, with the surface's correction as the size of its bias.
                let (correction, residual) = if l.misfit {
                    own_flags |= flags::PATCH_MODEL;
                    (0.0, l.correction.abs())
                } else {
                    (l.correction, l.lower_order_change)
                };
                rate[c] += correction;
                std[c] = std[c].hypot(l.correction_std);
                // Corrected to the centre: no bias left to estimate, only the surface's own
                // model error, always counted (`budget::patch_part` takes the larger).
                patch[c] = Some(l.patch_fit(residual));
            }
            let inputs = BudgetInputs {
                dark_std: cell.dark_var.map(f64::sqrt),
                patch,
                roi_px: (w, h),
                pixels: Default::default(),
            };
            let value = Value { rate, std, inputs: &inputs };
            let geometry = actual.wi().z * g;
            let (brdf, budget, own_flags) = match calibration.brdf(value.rate, value.std, geometry)
            {
                Ok((f, _)) => {
                    let b = budget::of_value(&value, calibration, &pose, f, angles, geometry);
                    (f, b, own_flags | budget::angle_flags(angles, &pose, f, &b))
                }
                // No value at all (cos θi ≤ 0 at the cell): 0 is stored, NO_VALUE says so.
                Err(_) => ([0.0; 3], Default::default(), flags::NO_VALUE),
            };
            let sample = Sample {
                plan_index,
                nominal: Pose::from_dirs(nwi, nwo),
                measured: pose,
                brdf,
                std: budget.independent(),
                flags: frame_flags | own_flags,
                rig_time_s,
                budget,
            };
            out.push(CellSample { cell: k as u32, sample });
        }
        Ok(out)
    }

    /// Every cell's rate and noise from the merged pixels (cell order: row-major).
    fn rates(&self, inputs: &BudgetInputs) -> Result<Vec<CellRate>, MeasureError> {
        let (w, h) = inputs.roi_px;
        let n = self.n;
        let px = &inputs.pixels.channels;
        let complete = px.iter().all(|p| p.rate.len() == (w as usize) * (h as usize));
        if w < n || h < n || !complete {
            return Err(MeasureError::Cells {
                cells: n,
                reason: format!("the region of interest ({w}×{h} pixels) has fewer pixels a side"),
            });
        }
        let span = |k: u32, len: u32| (k * len / n, (k + 1) * len / n);
        let mean_all: [f64; 3] = std::array::from_fn(|c| px[c].mean());
        let mut out = Vec::with_capacity((n * n) as usize);
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (span(i, w), span(j, h));
                let count = f64::from((x.1 - x.0) * (y.1 - y.0));
                let rate: [f64; 3] = std::array::from_fn(|c| {
                    let mut s = 0.0;
                    for row in y.0..y.1 {
                        let at = (row * w) as usize;
                        s += px[c].rate[at + x.0 as usize..at + x.1 as usize].iter().sum::<f64>();
                    }
                    s / count
                });
                let var = std::array::from_fn(|c| {
                    px[c].pixel_var(rate[c], mean_all[c]) / count + px[c].level_var
                });
                let dark_var = std::array::from_fn(|c| px[c].dark_var / count + px[c].level_var);
                out.push(CellRate { x, y, rate, var, dark_var });
            }
        }
        Ok(out)
    }

    /// Channel `c` of `cell`'s local surface from the merged pixels (`local::fit`), each
    /// pixel's variance by [`ChannelPixels::pixel_var`]: the wide window's where it describes
    /// its pixels, else of `local::NARROW`'s that do (with a positive value) the one of least
    /// estimated error, else the wide one (misfit).
    fn local(&self, inputs: &BudgetInputs, cell: &CellRate, c: usize) -> Option<Local> {
        let surfaces = local::Surfaces::new(&inputs.pixels.channels[c], inputs.roi_px);
        let span = local::Span { x: cell.x, y: cell.y };
        let wide =
            surfaces.fit(span, cell.rate[c], local::Edge::Cells(local::WINDOW_CELLS), local::ORDER);
        if wide.is_some_and(|l| !l.misfit) {
            return wide;
        }
        surfaces.narrow(span, cell.rate[c], &local::NARROW).or(wide)
    }
}

/// The geometric check of the pixel → patch map at the white pose (`Cells::check_map`): the
/// white reference is Lambertian, so its pixels' rates follow the irradiance of the patch point
/// each sees, g = cos θi'·(d_l/r')² — a profile the map predicts.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct MapCheck {
    /// The map checked ([`PIXEL_MAP`]).
    pub map: String,
    /// Slope of ln(rate) across the region along columns and rows, per half edge (u, v ∈
    /// [−1, 1]): measured, and predicted from the map and the white pose's geometry.
    pub slope_measured: [f64; 2],
    pub slope_predicted: [f64; 2],
    /// Each edge of the region — first and last column, first and last row — in units of
    /// the interior, after dividing by the predicted profile: 1 where the patch reaches the
    /// region's edge as the map says, less where the region sees past the patch.
    pub edges: [f64; 4],
    /// Both slopes within [`MAP_SLOPE_TOLERANCE`] of the prediction and every edge within
    /// [`MAP_EDGE_TOLERANCE`] of 1.
    pub agrees: bool,
}

/// Largest |measured − predicted| slope of ln(rate) per half edge, as a fraction of the
/// predicted slope's size (at least 0.01), that still agrees with the map.
pub const MAP_SLOPE_TOLERANCE: f64 = 0.15;
/// Largest departure of an edge from the interior (relative) that still agrees with the map.
pub const MAP_EDGE_TOLERANCE: f64 = 0.05;

impl Cells {
    /// Checks the pixel → patch map against the white reference measured as `white` at `actual`
    /// angles: the white's per-pixel rates (three channels summed) against the profile the map
    /// predicts, by the slopes of their logarithm along columns and rows and by the four edges
    /// ([`MapCheck`]). `None` when the measurement has no per-pixel rates.
    pub fn check_map(&self, white: &PoseMeasurement, actual: &Pose) -> Option<MapCheck> {
        let (w, h) = white.budget_inputs.roi_px;
        let px = &white.budget_inputs.pixels.channels;
        let len = (w as usize) * (h as usize);
        if w < 3 || h < 3 || px.iter().any(|p| p.rate.len() != len) {
            return None;
        }
        let uv = |i: usize| {
            let (x, y) = ((i % w as usize) as f64, (i / w as usize) as f64);
            (2.0 * (x + 0.5) / f64::from(w) - 1.0, 2.0 * (y + 0.5) / f64::from(h) - 1.0)
        };
        let (wi, wo) = (actual.wi(), actual.wo());
        let mut measured = Vec::with_capacity(len);
        let mut predicted = Vec::with_capacity(len);
        for i in 0..len {
            let r: f64 = px.iter().map(|p| p.rate[i]).sum();
            let (u, v) = uv(i);
            measured.push(r);
            predicted.push(self.geometry.at(wi, wo, u, v).2);
        }
        if measured.iter().chain(&predicted).any(|&x| !(x > 0.0 && x.is_finite())) {
            return None;
        }
        let slopes = |vals: &[f64]| {
            let ln: Vec<f64> = vals.iter().map(|v| v.ln()).collect();
            let fit = |coord: &dyn Fn(usize) -> f64| {
                let n = len as f64;
                let (mx, my) = ((0..len).map(coord).sum::<f64>() / n, ln.iter().sum::<f64>() / n);
                let sxy: f64 = (0..len).map(|i| (coord(i) - mx) * (ln[i] - my)).sum();
                let sxx: f64 = (0..len).map(|i| (coord(i) - mx).powi(2)).sum();
                sxy / sxx
            };
            [fit(&|i| uv(i).0), fit(&|i| uv(i).1)]
        };
        let (sm, sp) = (slopes(&measured), slopes(&predicted));
        let q: Vec<f64> = measured.iter().zip(&predicted).map(|(m, p)| m / p).collect();
        let (wu, hu) = (w as usize, h as usize);
        let mean = |pred: &dyn Fn(usize, usize) -> bool| {
            let v: Vec<f64> = (0..len).filter(|&i| pred(i % wu, i / wu)).map(|i| q[i]).collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let interior = mean(&|x, y| x > 0 && x + 1 < wu && y > 0 && y + 1 < hu);
        let edges = [
            mean(&|x, _| x == 0) / interior,
            mean(&|x, _| x + 1 == wu) / interior,
            mean(&|_, y| y == 0) / interior,
            mean(&|_, y| y + 1 == hu) / interior,
        ];
        let slope_ok =
            (0..2).all(|k| (sm[k] - sp[k]).abs() <= MAP_SLOPE_TOLERANCE * sp[k].abs().max(0.01));
        let edges_ok = edges.iter().all(|e| (e - 1.0).abs() <= MAP_EDGE_TOLERANCE);
        Some(MapCheck {
            map: PIXEL_MAP.to_string(),
            slope_measured: sm,
            slope_predicted: sp,
            edges,
            agrees: slope_ok && edges_ok,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// A measurement whose merged rates are `rate(x, y)` on a `w`×`h` region, pixel noise
    /// variance 1 (all of it read noise).
    fn measured(w: u32, h: u32, rate: impl Fn(f64, f64) -> f64) -> PoseMeasurement {
        let rates: Vec<f64> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| rate(f64::from(x), f64::from(y)))
            .collect();
        let ch = ChannelPixels { rate: rates, var: 1.0, floor: 1.0, dark_var: 0.0, level_var: 0.0 };
        PoseMeasurement {
            signal_rate: [0.0; 3],
            std: [0.0; 3],
            flags: 0,
            exposures_us: vec![1000],
            frames: 1,
            dark_frames: 0,
            valid_frames: [1; 3],
            patch_spread: [0.0; 3],
            frame_states: Vec::new(),
            frame_overhead_s: 0.0,
            rig_time: std::time::Duration::ZERO,
            budget_inputs: BudgetInputs {
                roi_px: (w, h),
                pixels: PixelRates { channels: [ch.clone(), ch.clone(), ch] },
                ..Default::default()
            },
        }
    }

    fn cells(n: u32) -> Cells {
        let mut config = RigConfig::default_rig();
        config.measure.cells = n;
        Cells::of(&config).unwrap().unwrap()
    }

    #[test]
    fn a_cell_is_the_mean_of_its_pixels_and_its_local_surface_is_exact_for_a_lobe() {
        let q = |x: f64, y: f64| 100.0 + 2.0 * x - y + 0.05 * x * x + 0.03 * y * y;
        let m = measured(32, 32, q);
        let c = cells(8);
        let rates = c.rates(&m.budget_inputs).unwrap();
        assert_eq!(rates.len(), 64);
        // Cell (2, 5): columns 8…11, rows 20…23.
        let k = 5 * 8 + 2;
        assert_eq!((rates[k].x, rates[k].y), ((8, 12), (20, 24)));
        let mean: f64 =
            (20..24).flat_map(|y| (8..12).map(move |x| q(f64::from(x), f64::from(y)))).sum::<f64>()
                / 16.0;
        assert!((rates[k].rate[1] - mean).abs() < 1e-9);
        // Noise: 16 pixels of variance 1.
        assert!((rates[k].var[0] - 1.0 / 16.0).abs() < 1e-15);
        // A lobe R = exp(quadratic) across the region: ln R is the local surface's own family,
        // so the corrected value is the lobe at the cell's centre (pixel coordinates of cell
        // (i, j)'s centre: 4i + 1.5, 4j + 1.5), an edge cell's as well as an inner one's.
        let lobe = |x: f64, y: f64| {
            let (u, v) = ((x - 20.0) / 6.0, (y - 12.0) / 9.0);
            1e7 * (-(u * u + v * v + 0.3 * u * v)).exp()
        };
        let m = measured(32, 32, lobe);
        let rates = c.rates(&m.budget_inputs).unwrap();
        for (i, j) in [(2, 5), (0, 7), (7, 0), (4, 3)] {
            let cell = &rates[j * 8 + i];
            let l = c.local(&m.budget_inputs, cell, 0).unwrap();
            let centre = lobe(4.0 * i as f64 + 1.5, 4.0 * j as f64 + 1.5);
            let corrected = cell.rate[0] + l.correction;
            assert!((corrected / centre - 1.0).abs() < 1e-9, "cell ({i}, {j}): {l:?}");
            assert!((cell.rate[0] / centre - 1.0).abs() > 1e-3, "the mean alone is biased");
            assert!(!l.misfit);
        }
        // Too many cells for the region.
        assert!(cells(40).rates(&m.budget_inputs).is_err());
    }

    #[test]
    fn photon_noise_follows_the_cells_signal_read_noise_does_not() {
        // Left half twice as bright as the right; variance 5 per pixel of which 1 is read noise.
        let mut m = measured(32, 32, |x, _| if x < 16.0 { 200.0 } else { 100.0 });
        for ch in &mut m.budget_inputs.pixels.channels {
            ch.var = 5.0;
        }
        let rates = cells(2).rates(&m.budget_inputs).unwrap();
        // Mean rate 150: the bright cells' shot part is 4 · 200/150, the dark ones' 4 · 100/150.
        let per_px = |r: f64| 1.0 + 4.0 * r / 150.0;
        assert!((rates[0].var[0] - per_px(200.0) / 256.0).abs() < 1e-12);
        assert!((rates[1].var[0] - per_px(100.0) / 256.0).abs() < 1e-12);
    }

    /// The white's rate at pixel (x, y) of a 32×32 region over a 20 mm patch, light 500 mm away
    /// at θ = 30° in the x–z plane: cos θ'/r'², written out (not `PatchGeometry`).
    fn white_rate(x: f64, y: f64) -> f64 {
        let t = 30f64.to_radians();
        let light = DVec3::new(t.sin(), 0.0, t.cos()) * 500.0;
        let p = DVec3::new(((x + 0.5) / 32.0 - 0.5) * 20.0, ((y + 0.5) / 32.0 - 0.5) * 20.0, 0.0);
        let d = light - p;
        1e6 * (d.z / d.length()) / d.length_squared()
    }

    #[test]
    fn the_map_check_sees_a_mirrored_or_too_small_patch() {
        let c = cells(4);
        let pose = crate::measure::white::WHITE_POSE;
        let good = c.check_map(&measured(32, 32, white_rate), &pose).unwrap();
        assert!(good.agrees, "{good:?}");
        // d ln g/du = 3 sin θ · (a/2)/d_l = 0.03 per half edge.
        assert!((good.slope_predicted[0] - 0.03).abs() < 1e-3, "{good:?}");
        assert!((good.slope_measured[0] / good.slope_predicted[0] - 1.0).abs() < 1e-6);
        let mirrored = c.check_map(&measured(32, 32, |x, y| white_rate(31.0 - x, y)), &pose);
        assert!(!mirrored.unwrap().agrees);
        // The region sees past the patch: its outer pixels are background.
        let small = |x: f64, y: f64| {
            let inside = (1.0..31.0).contains(&x) && (1.0..31.0).contains(&y);
            white_rate(x, y) * if inside { 1.0 } else { 0.02 }
        };
        let check = c.check_map(&measured(32, 32, small), &pose).unwrap();
        assert!(!check.agrees && check.edges.iter().all(|e| *e < 0.1), "{check:?}");
    }
}
