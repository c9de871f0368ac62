//! `AxesMap`: where a chart's data coordinates land in pixels, so a caller (or a test) can find
//! a plotted point in the PNG; and `LogTicks`, the labelled ticks of a log axis (≥ 3 labels on
//! any range). Owns the axis arithmetic only; drawing is the charts'.

use plotters::chart::SeriesLabelPosition;
use serde::Serialize;

/// The plotting area of one chart panel and the data ranges it shows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AxesMap {
    /// Data range of x (left → right) and y (bottom → top), in data units.
    pub x: (f64, f64),
    pub y: (f64, f64),
    /// Whether each axis is logarithmic.
    pub log_x: bool,
    pub log_y: bool,
    /// Pixel extent of the plotting area: columns `px.0..px.1`, rows `py.0..py.1` (top first).
    pub px: (i32, i32),
    pub py: (i32, i32),
}

impl AxesMap {
    /// Pixel (column, row) of data point (x, y); y grows upwards in data, downwards in pixels.
    pub fn to_pixel(&self, x: f64, y: f64) -> (i32, i32) {
        let frac = |v: f64, (a, b): (f64, f64), log: bool| {
            if log {
                (v.ln() - a.ln()) / (b.ln() - a.ln())
            } else {
                (v - a) / (b - a)
            }
        };
        let fx = frac(x, self.x, self.log_x);
        let fy = frac(y, self.y, self.log_y);
        let col = f64::from(self.px.0) + fx * f64::from(self.px.1 - self.px.0 - 1);
        let row = f64::from(self.py.1 - 1) - fy * f64::from(self.py.1 - self.py.0 - 1);
        (col.round() as i32, row.round() as i32)
    }

    pub(crate) fn from_area(
        area: (std::ops::Range<i32>, std::ops::Range<i32>),
        x: (f64, f64),
        y: (f64, f64),
        log_x: bool,
        log_y: bool,
    ) -> Self {
        AxesMap {
            x,
            y,
            log_x,
            log_y,
            px: (area.0.start, area.0.end),
            py: (area.1.start, area.1.end),
        }
    }
}

/// Smallest gap between two tick labels of a log axis, pixels, along x (labels side by side)
/// and y (labels stacked).
pub(crate) const MIN_LABEL_GAP_X_PX: f64 = 60.0;
pub(crate) const MIN_LABEL_GAP_Y_PX: f64 = 24.0;

/// The labelled ticks of one log axis: the values (data units) where plotters draws a tick
/// and the text of each, chosen so every axis shows at least three labels.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct LogTicks {
    /// Tick positions in data units, ascending.
    pub values: Vec<f64>,
    /// Label of each tick, in display units (data × scale), no float noise.
    pub labels: Vec<String>,
}

impl LogTicks {
    /// Ticks for a log axis over data range `[lo, hi]` shown in display units `data × scale`
    /// (e.g. 100 for a fraction shown in percent), `axis_px` long, labels at least `min_gap_px`
    /// apart. Tried in order, the first that gives ≥ 3 labels that far apart wins:
    /// 1. powers of ten (every k-th decade when decades are too close);
    /// 2. 1, 2, 5 × 10^e (or 1, 3 × 10^e when those crowd);
    /// 3. a linear 1-2-5 step: the largest step s = {1, 2, 5} × 10^e with s ≤ (hi − lo) / 3
    ///    (so ≥ 3 multiples of s lie in the range), all multiples of s in it.
    ///
    /// Rule 3 always gives ≥ 3 ticks, and is taken (gap or not) when 1 and 2 do not.
    /// An empty or non-positive range gives no ticks.
    pub fn new(lo: f64, hi: f64, scale: f64, axis_px: f64, min_gap_px: f64) -> LogTicks {
        let display = log_tick_values(lo * scale, hi * scale, axis_px, min_gap_px);
        let labels = display.iter().map(|v| tick_label(*v)).collect();
        let values = display.iter().map(|v| v / scale).collect();
        LogTicks { values, labels }
    }

    /// Ticks at `preferred` (data units, e.g. the swept values) when at least 3 of them lie in
    /// `[lo, hi]` at least `min_gap_px` apart; else [`LogTicks::new`].
    pub fn at(
        preferred: &[f64],
        lo: f64,
        hi: f64,
        scale: f64,
        axis_px: f64,
        min_gap_px: f64,
    ) -> LogTicks {
        let mut p: Vec<f64> =
            preferred.iter().copied().filter(|v| *v >= lo && *v <= hi && *v > 0.0).collect();
        p.sort_by(f64::total_cmp);
        p.dedup();
        let px_per_ln = axis_px / (hi / lo).ln();
        let spaced = p.windows(2).all(|w| (w[1] / w[0]).ln() * px_per_ln >= min_gap_px);
        if p.len() >= 3 && spaced && px_per_ln.is_finite() {
            let labels = p.iter().map(|v| tick_label(v * scale)).collect();
            return LogTicks { values: p, labels };
        }
        LogTicks::new(lo, hi, scale, axis_px, min_gap_px)
    }

    /// The label of the tick at data value `v` (plotters passes the tick values back); empty
    /// for a value that is not a tick.
    pub fn label(&self, v: f64) -> String {
        self.values
            .iter()
            .position(|t| (t - v).abs() <= 1e-9 * t.abs().max(v.abs()))
            .map(|i| self.labels[i].clone())
            .unwrap_or_default()
    }
}

/// Where the legend of a `size` (w, h px) box goes: of the plotting area's corners and edge
/// middles, the one whose box holds the fewest `occupied` pixels (data points, their labels,
/// line samples); ties go to the first of upper right, upper left, lower left, lower right,
/// then the middles. The box sits 5 px in from the area's edges, as plotters places it.
pub(crate) fn legend_corner(
    map: &AxesMap,
    occupied: &[(i32, i32)],
    size: (i32, i32),
) -> SeriesLabelPosition {
    use SeriesLabelPosition as P;
    let (w, h) = size;
    let (x0, x1, y0, y1) = (map.px.0, map.px.1, map.py.0, map.py.1);
    let (left, right, mid_x) = (x0 + 5, x1 - w - 5, (x0 + x1 - w) / 2);
    let (top, bottom, mid_y) = (y0 + 5, y1 - h - 5, (y0 + y1 - h) / 2);
    let candidates = [
        (P::UpperRight, right, top),
        (P::UpperLeft, left, top),
        (P::LowerLeft, left, bottom),
        (P::LowerRight, right, bottom),
        (P::UpperMiddle, mid_x, top),
        (P::LowerMiddle, mid_x, bottom),
        (P::MiddleRight, right, mid_y),
        (P::MiddleLeft, left, mid_y),
    ];
    let margin = 6;
    let inside = |bx: i32, by: i32| {
        occupied
            .iter()
            .filter(|(x, y)| {
                (bx - margin..=bx + w + margin).contains(x)
                    && (by - margin..=by + h + margin).contains(y)
            })
            .count()
    };
    let mut best = (usize::MAX, P::UpperRight);
    for (pos, bx, by) in candidates {
        let n = inside(bx, by);
        if n < best.0 {
            best = (n, pos);
        }
    }
    best.1
}

/// A pixel box: columns x0..x1, rows y0..y1 (top first).
pub(crate) type PxBox = (i32, i32, i32, i32);

/// A label to place: its anchor pixel (the point) and its size (w, h) in pixels.
pub(crate) type LabelSpec = ((i32, i32), (i32, i32));

fn overlaps(a: PxBox, b: PxBox) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// Where each point label goes: for label i of `(anchor, (w, h))`, the offset of its top-left
/// corner from the anchor, among right-above, right-below, left-above, left-below, above and
/// below the point, the one with the least weight of `obstacles` (box, weight) and of labels
/// already placed (weight 10 each) under it; leaving `area` costs 100. Ties: the first.
pub(crate) fn place_labels(
    labels: &[LabelSpec],
    obstacles: &[(PxBox, u32)],
    area: PxBox,
) -> Vec<(i32, i32)> {
    let mut placed: Vec<PxBox> = Vec::new();
    labels
        .iter()
        .map(|&((x, y), (w, h))| {
            let candidates =
                [(6, -h - 5), (6, 5), (-6 - w, -h - 5), (-6 - w, 5), (-w / 2, -h - 9), (-w / 2, 9)];
            let cost = |(dx, dy): (i32, i32)| {
                let b = (x + dx, y + dy, x + dx + w, y + dy + h);
                let out = b.0 < area.0 || b.1 < area.1 || b.2 > area.2 || b.3 > area.3;
                let hit: u32 = obstacles.iter().filter(|o| overlaps(b, o.0)).map(|o| o.1).sum();
                let labels = 10 * placed.iter().filter(|p| overlaps(b, **p)).count() as u32;
                hit + labels + if out { 100 } else { 0 }
            };
            // ok: the candidate list is not empty
            let best = candidates.into_iter().min_by_key(|c| cost(*c)).unwrap_or((6, -h - 5));
            placed.push((x + best.0, y + best.1, x + best.0 + w, y + best.1 + h));
            best
        })
        .collect()
}

/// `m / 10^-e` or `m × 10^e`, exact to the last bit where the result is representable: `v` is
/// m × 10^e with integer m (a division by an exact power of ten rounds once).
fn scaled(m: f64, e: i32) -> f64 {
    if e >= 0 {
        m * 10f64.powi(e)
    } else {
        m / 10f64.powi(-e)
    }
}

/// Tick values (display units) of [`LogTicks::new`].
pub(crate) fn log_tick_values(lo: f64, hi: f64, axis_px: f64, min_gap_px: f64) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return Vec::new();
    }
    let px_per_ln = axis_px / (hi / lo).ln();
    let far_enough = |t: &[f64]| t.windows(2).all(|w| (w[1] / w[0]).ln() * px_per_ln >= min_gap_px);
    let (e0, e1) = (lo.log10().floor() as i32 - 1, hi.log10().ceil() as i32 + 1);
    let in_range = |v: &f64| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12);
    // 1. Decades, thinned to every k-th when they crowd.
    let decades: Vec<f64> = (e0..=e1).map(|e| scaled(1.0, e)).filter(in_range).collect();
    for k in 1..=decades.len().max(1) {
        let t: Vec<f64> = decades.iter().copied().step_by(k).collect();
        if t.len() < 3 {
            break;
        }
        if far_enough(&t) {
            return t;
        }
    }
    // 2. 1-2-5.
    let t: Vec<f64> =
        (e0..=e1).flat_map(|e| [1.0, 2.0, 5.0].map(|m| scaled(m, e))).filter(in_range).collect();
    if t.len() >= 3 && far_enough(&t) {
        return t;
    }
    // 2b. 1-2-5 crowds but spans enough: 1 and 3 × 10^e.
    let t: Vec<f64> =
        (e0..=e1).flat_map(|e| [1.0, 3.0].map(|m| scaled(m, e))).filter(in_range).collect();
    if t.len() >= 3 && far_enough(&t) {
        return t;
    }
    // 3. A linear 1-2-5 step.
    let third = (hi - lo) / 3.0;
    let e = third.log10().floor() as i32;
    let (m, e) = [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| (m, e))
        .find(|&(m, e)| scaled(m, e) <= third * (1.0 + 1e-12))
        .unwrap_or((5.0, e - 1)); // ok: 10^floor(log10 x) ≤ x, so m = 1 always fits
    let step = scaled(m, e);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .map(|k| if e >= 0 { k as f64 * m * 10f64.powi(e) } else { k as f64 * m / 10f64.powi(-e) })
        .filter(in_range)
        .collect()
}

/// Label text of a tick value: the shortest decimal that reads back as `v`, in exponent form
/// outside 10⁻⁴ … 10⁶ (`0.05`, `2000`, `1e-5`).
pub(crate) fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-4..1e6).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed-form tick sets: each case is (lo, hi, axis px, gap px) → expected ticks.
    #[test]
    fn log_ticks_follow_the_decade_then_1_2_5_then_linear_rule() {
        // Three decades on a roomy axis: the powers of ten.
        assert_eq!(log_tick_values(0.9e-3, 1.1, 600.0, 24.0), vec![0.001, 0.01, 0.1, 1.0]);
        // 1.5 decades: two powers of ten only, so 1-2-5 (5 labels).
        assert_eq!(log_tick_values(0.003, 0.11, 600.0, 24.0), vec![0.005, 0.01, 0.02, 0.05, 0.1]);
        // Under a decade, no power of ten inside: 1-2-5 gives 2, 5 only (2 labels) → linear.
        // hi − lo = 3.8, a third is 1.27 → step 1: 2, 3, 4, 5.
        assert_eq!(log_tick_values(1.9, 5.7, 600.0, 24.0), vec![2.0, 3.0, 4.0, 5.0]);
        // Errors 0.42 % … 0.61 % padded ×1.5 (the study's margin): 0.28 … 0.915 %; a third of
        // the span is 0.2117 → step 0.2: 0.4, 0.6, 0.8.
        let (lo, hi) = (0.42 / 1.5, 0.61 * 1.5);
        assert_eq!(log_tick_values(lo, hi, 600.0, 24.0), vec![0.4, 0.6, 0.8]);
        // A very narrow range: 1.02 … 1.08, a third 0.02 → step 0.02: 1.02, 1.04, 1.06, 1.08.
        assert_eq!(log_tick_values(1.02, 1.08, 600.0, 24.0), vec![1.02, 1.04, 1.06, 1.08]);
        // Eight decades on a short axis (160 px, 20 px a decade < 24): every 2nd decade.
        assert_eq!(log_tick_values(1.0, 1e8, 160.0, 24.0), vec![1.0, 100.0, 1e4, 1e6, 1e8]);
        // Rig times 150 s … 9000 s on a 900 px x axis (gap 60 px): one power of ten inside, so
        // 1-2-5, whose closest pair (×2) is 900/ln(60)·ln 2 = 152 px apart.
        assert_eq!(
            log_tick_values(150.0, 9000.0, 900.0, 60.0),
            vec![200.0, 500.0, 1000.0, 2000.0, 5000.0]
        );
        // 0.02 … 2 on a 150 px axis with 40 px gaps: decades give 0.1, 1 only; 1-2-5 pairs (×2)
        // are 150/ln(100)·ln 2 = 22.6 px apart, 1-3 pairs (×3) 35.8 px: both too close; so the
        // linear step: a third of 1.98 is 0.66 → step 0.5: 0.5, 1, 1.5, 2.
        assert_eq!(log_tick_values(0.02, 2.0, 150.0, 40.0), vec![0.5, 1.0, 1.5, 2.0]);
        // … and with 30 px gaps the 1-3 set fits: 0.03, 0.1, 0.3, 1 (×3 = 35.8 px, ×3.33 =
        // 39.3 px).
        assert_eq!(log_tick_values(0.02, 2.0, 150.0, 30.0), vec![0.03, 0.1, 0.3, 1.0]);
        // Nothing for a bad range.
        assert!(log_tick_values(0.0, 1.0, 600.0, 24.0).is_empty());
        assert!(log_tick_values(2.0, 1.0, 600.0, 24.0).is_empty());
    }

    #[test]
    fn every_sub_decade_range_gets_three_distinct_labels() {
        // Ranges from a factor 1.01 to 10 at several scales: always ≥ 3 ticks inside the range,
        // ascending, with distinct labels.
        for e in -6..6 {
            for f in [1.01, 1.1, 1.5, 2.0, 2.25, 3.0, 5.0, 9.9] {
                for start in [1.0, 1.3, 2.7, 4.9, 8.8] {
                    let lo = start * 10f64.powi(e);
                    let hi = lo * f;
                    let t = LogTicks::new(lo, hi, 1.0, 500.0, 24.0);
                    assert!(t.values.len() >= 3, "{lo}…{hi}: {:?}", t.values);
                    assert!(t.values.windows(2).all(|w| w[0] < w[1]));
                    assert!(t.values.iter().all(|v| *v >= lo * 0.999_999 && *v <= hi * 1.000_001));
                    let mut l = t.labels.clone();
                    l.dedup();
                    assert_eq!(l.len(), t.labels.len(), "{:?}", t.labels);
                }
            }
        }
    }

    #[test]
    fn the_legend_goes_to_the_emptiest_corner() {
        use SeriesLabelPosition as P;
        let map = AxesMap {
            x: (1.0, 10.0),
            y: (1.0, 10.0),
            log_x: true,
            log_y: true,
            px: (0, 400),
            py: (0, 300),
        };
        let size = (100, 60);
        // Nothing anywhere: the first preference.
        assert_eq!(legend_corner(&map, &[], size), P::UpperRight);
        // Points in the upper right box (x 295…395, y 5…65): upper left instead.
        assert_eq!(legend_corner(&map, &[(350, 30), (300, 10)], size), P::UpperLeft);
        // Both upper corners taken: lower left.
        assert_eq!(legend_corner(&map, &[(350, 30), (50, 30)], size), P::LowerLeft);
        // All four corners taken, once each, the top middle twice: lower middle.
        let busy = [(350, 30), (50, 30), (50, 260), (350, 260), (200, 30), (210, 40)];
        assert_eq!(legend_corner(&map, &busy, size), P::LowerMiddle);
    }

    #[test]
    fn point_labels_dodge_each_other_and_obstacles() {
        let area = (0, 0, 400, 300);
        // Alone: above right of the point.
        assert_eq!(place_labels(&[((100, 100), (30, 12))], &[], area), vec![(6, -17)]);
        // Two points at the same place: the second label goes below right.
        let two = [((100, 100), (30, 12)), ((100, 100), (30, 12))];
        assert_eq!(place_labels(&two, &[], area), vec![(6, -17), (6, 5)]);
        // An obstacle above right: below right; at the top edge: never outside the area.
        let ob = [((110, 80, 130, 95), 5)];
        assert_eq!(place_labels(&[((100, 100), (30, 12))], &ob, area), vec![(6, 5)]);
        assert_eq!(place_labels(&[((100, 5), (30, 12))], &[], area), vec![(6, 5)]);
        // At the right edge: to the left.
        assert_eq!(place_labels(&[((390, 100), (30, 12))], &[], area), vec![(-36, -17)]);
    }

    #[test]
    fn labels_are_in_display_units_and_found_by_data_value() {
        // A fraction shown in percent: 0.0028 … 0.00915 → 0.4 %, 0.6 %, 0.8 %.
        let t = LogTicks::new(0.0028, 0.00915, 100.0, 600.0, 24.0);
        assert_eq!(t.labels, ["0.4", "0.6", "0.8"]);
        assert_eq!(t.label(0.006), "0.6");
        assert_eq!(t.label(0.007), "");
        assert_eq!(tick_label(2000.0), "2000");
        assert_eq!(tick_label(0.05), "0.05");
        assert_eq!(tick_label(2e-5), "2e-5");
        assert_eq!(tick_label(1e7), "1e7");
    }
}
