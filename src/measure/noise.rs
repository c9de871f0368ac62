//! Pixel noise estimated from one frame, without a sensor model: the variance of second
//! differences of neighbouring (optionally binned) pixels. A patch's smooth variation — pixels
//! see slightly different geometry — cancels in a second difference (linear trends exactly, a
//! constant curvature through the mean), so what remains is the frame's temporal noise.

/// Per-pixel noise variance of a `width`×`height` channel given by `value(x, y)`, estimated with
/// `bin`×`bin` binning: [`pixel_noise_var_of`] of the values, row-major.
pub fn pixel_noise_var(
    width: u32,
    height: u32,
    bin: u32,
    value: impl Fn(u32, u32) -> f64,
) -> Option<f64> {
    let values: Vec<f64> = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| value(x, y))
        .collect();
    pixel_noise_var_of(width, height, bin, &values)
}

/// Per-pixel noise variance of a `width`×`height` channel (`values` row-major), estimated with
/// `bin`×`bin` binning, in units² of the values, scaled so that
/// `variance / (width·height)` is the variance of the mean over all pixels.
///
/// Method: average `bin`×`bin` blocks into B (remainder rows/columns dropped); for every row and
/// column of B take second differences d = B[i−1] − 2B[i] + B[i+1]; for independent noise of
/// variance σ_B² per block var(d) = 6σ_B². Row and column differences are pooled, each about its
/// own mean (removing a constant curvature). The block variance times bin² is the per-pixel
/// variance for independent pixels; when neighbours share noise within a bin (demosaicing),
/// it is what the mean's variance needs. `None` when there are too few second differences
/// to estimate a variance about their mean (B needs 4 cells along a side, or 3×3), or when
/// `values` holds fewer than `width`·`height` values.
pub fn pixel_noise_var_of(width: u32, height: u32, bin: u32, values: &[f64]) -> Option<f64> {
    let bin = bin.max(1);
    let (bw, bh) = ((width / bin) as usize, (height / bin) as usize);
    if (bw < 3 && bh < 3) || values.len() < (width as usize) * (height as usize) {
        return None;
    }
    let norm = f64::from(bin * bin);
    let binned;
    let blocks: &[f64] = if bin == 1 {
        values
    } else {
        binned = block_means(values, width as usize, bin as usize, bw, bh);
        &binned
    };
    // B is bw wide: rows of `blocks` are `width` long unbinned, `bw` binned.
    let stride = if bin == 1 { width as usize } else { bw };
    let mut pooled = Pooled::default();
    let mut d = Vec::with_capacity(bw.max(bh) * bw.max(bh));
    let row = |y: usize| &blocks[y * stride..y * stride + bw];
    if bw >= 3 {
        // Along each row, y outer and x inner.
        for y in 0..bh {
            d.extend(row(y).windows(3).map(|b| b[0] - 2.0 * b[1] + b[2]));
        }
        pooled.add(&d);
    }
    if bh >= 3 {
        // Along each column, x outer and y inner: computed a row of B at a time (three rows
        // side by side), each difference stored where that order puts it.
        let n = bh - 2;
        d.clear();
        d.resize(bw * n, 0.0);
        for y in 1..bh - 1 {
            let (up, mid, down) = (row(y - 1), row(y), row(y + 1));
            for x in 0..bw {
                d[x * n + y - 1] = up[x] - 2.0 * mid[x] + down[x];
            }
        }
        pooled.add(&d);
    }
    let var_d = pooled.var()?;
    Some(var_d / 6.0 * norm)
}

/// The `bin`×`bin` block means of a row-major image `width` wide: `bw`×`bh` of them.
fn block_means(values: &[f64], width: usize, bin: usize, bw: usize, bh: usize) -> Vec<f64> {
    let norm = (bin * bin) as f64;
    let mut blocks = vec![0.0; bw * bh];
    for by in 0..bh {
        for bx in 0..bw {
            let mut s = 0.0;
            for y in 0..bin {
                for x in 0..bin {
                    s += values[(by * bin + y) * width + bx * bin + x];
                }
            }
            blocks[by * bw + bx] = s / norm;
        }
    }
    blocks
}

/// Sums of squared deviations of groups of values, each about its own mean (two passes:
/// the mean, then the squares), pooled over the groups.
#[derive(Clone, Copy, Debug, Default)]
struct Pooled {
    n: usize,
    m2: f64,
    groups: usize,
}

impl Pooled {
    /// Adds a group of values.
    fn add(&mut self, group: &[f64]) {
        if group.is_empty() {
            return;
        }
        let mean = sum(group) / group.len() as f64;
        self.m2 += sum_squares_about(group, mean);
        self.n += group.len();
        self.groups += 1;
    }

    /// Pooled variance (one degree of freedom lost per group).
    fn var(&self) -> Option<f64> {
        let dof = self.n.checked_sub(self.groups)?;
        (dof > 0).then(|| self.m2 / dof as f64)
    }
}

/// Sample variance of `values` (n − 1 denominator), two passes; 0 with fewer than two values.
pub(crate) fn sample_var(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return 0.0;
    }
    let mean = sum(values) / n as f64;
    sum_squares_about(values, mean) / (n - 1) as f64
}

/// Σ of the values in eight interleaved partial sums (independent chains the CPU overlaps
/// and vectorizes; a single running sum waits on each addition): value i goes to partial
/// sum i mod 8. Rounding differs from the sequential sum's by a few ulp of the total.
pub(crate) fn sum(values: &[f64]) -> f64 {
    sum_of(values, |v| v)
}

/// Σ (v − mean)² over `values`, summed as [`sum`] sums.
fn sum_squares_about(values: &[f64], mean: f64) -> f64 {
    sum_of(values, |v| (v - mean) * (v - mean))
}

/// Σ f(v) in [`sum`]'s eight partial sums, a chunk of eight at a time.
#[inline(always)]
fn sum_of(values: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let chunks = values.chunks_exact(8);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (a, &v) in acc.iter_mut().zip(chunk) {
            *a += f(v);
        }
    }
    for (a, &v) in acc.iter_mut().zip(rest) {
        *a += f(v);
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Standard normal deviate by Box–Muller.
    pub(crate) fn gauss(rng: &mut impl Rng) -> f64 {
        let u: f64 = 1.0 - rng.random::<f64>();
        let v: f64 = rng.random();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// Welford's running variance, pooled over groups as the estimate pools rows and columns:
    /// the independent reference for the two-pass sums.
    fn welford_pooled(groups: &[Vec<f64>]) -> f64 {
        let (mut n, mut m2) = (0usize, 0.0);
        for g in groups {
            let (mut k, mut mean, mut s) = (0usize, 0.0, 0.0);
            for &x in g {
                k += 1;
                let d = x - mean;
                mean += d / k as f64;
                s += d * (x - mean);
            }
            n += k;
            m2 += s;
        }
        m2 / (n - groups.len()) as f64
    }

    /// The estimate against its definition, second differences written out and their variance
    /// by Welford's method: within 1e-12, binned and not.
    #[test]
    fn matches_the_definition_by_welford() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (w, h) = (32u32, 24u32);
        let img: Vec<f64> =
            (0..w * h).map(|i| 1000.0 + 0.5 * f64::from(i % w) + 7.0 * gauss(&mut rng)).collect();
        for bin in [1u32, 2, 3] {
            let (bw, bh) = ((w / bin) as usize, (h / bin) as usize);
            let b = |x: usize, y: usize| {
                let mut s = 0.0;
                for yy in 0..bin as usize {
                    for xx in 0..bin as usize {
                        s += img[(y * bin as usize + yy) * w as usize + x * bin as usize + xx];
                    }
                }
                s / f64::from(bin * bin)
            };
            let rows: Vec<f64> = (0..bh)
                .flat_map(|y| (1..bw - 1).map(move |x| (x, y)))
                .map(|(x, y)| b(x - 1, y) - 2.0 * b(x, y) + b(x + 1, y))
                .collect();
            let cols: Vec<f64> = (0..bw)
                .flat_map(|x| (1..bh - 1).map(move |y| (x, y)))
                .map(|(x, y)| b(x, y - 1) - 2.0 * b(x, y) + b(x, y + 1))
                .collect();
            let want = welford_pooled(&[rows, cols]) / 6.0 * f64::from(bin * bin);
            let got = pixel_noise_var_of(w, h, bin, &img).unwrap();
            assert!((got / want - 1.0).abs() < 1e-12, "bin {bin}: {got} vs {want}");
            let by_fn = pixel_noise_var(w, h, bin, |x, y| img[(y * w + x) as usize]).unwrap();
            assert_eq!(by_fn, got);
        }
        assert_eq!(pixel_noise_var_of(4, 4, 1, &[0.0; 15]), None, "too few values");
        let v: Vec<f64> = (0..100).map(|i| f64::from(i) * 0.1).collect();
        let want = welford_pooled(std::slice::from_ref(&v));
        assert!((sample_var(&v) / want - 1.0).abs() < 1e-12);
        assert_eq!(sample_var(&[1.0]), 0.0);
    }

    #[test]
    fn gradients_do_not_count_as_noise() {
        // A plane plus a constant curvature: no noise at all.
        let v = pixel_noise_var(20, 10, 1, |x, y| {
            100.0 + 3.0 * f64::from(x) - 2.0 * f64::from(y) + 0.1 * f64::from(x * x)
        })
        .unwrap();
        assert!(v.abs() < 1e-9, "{v}");
    }

    #[test]
    fn recovers_known_sigma() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let img: Vec<f64> = (0..64 * 64).map(|_| 5.0 * gauss(&mut rng)).collect();
        let v =
            pixel_noise_var(64, 64, 1, |x, y| img[(y * 64 + x) as usize] + f64::from(x)).unwrap();
        // ~7,900 differences, neighbouring ones correlated: relative error of var ≈ 3 %.
        assert!((v / 25.0 - 1.0).abs() < 0.12, "{v}");
        assert_eq!(pixel_noise_var(2, 2, 1, |_, _| 0.0), None);
        assert_eq!(pixel_noise_var(3, 1, 1, |x, _| f64::from(x)), None);
        assert!(pixel_noise_var(4, 1, 1, |x, _| f64::from(x)).is_some());
    }
}
