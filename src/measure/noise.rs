//! Pixel noise estimated from one frame, without a sensor model: the variance of second
//! differences of neighbouring (optionally binned) pixels. A patch's smooth variation — pixels
//! see slightly different geometry — cancels in a second difference (linear trends exactly, a
//! constant curvature through the mean), so what remains is the frame's temporal noise.

/// Per-pixel noise variance of a `width`×`height` channel given by `value(x, y)`, estimated with
/// `bin`×`bin` binning, in units² of `value`, scaled so that
/// `variance / (width·height)` is the variance of the mean over all pixels.
///
/// Method: average `bin`×`bin` blocks into B (remainder rows/columns dropped); for every row and
/// column of B take second differences d = B[i−1] − 2B[i] + B[i+1]; for independent noise of
/// variance σ_B² per block var(d) = 6σ_B². Row and column differences are pooled, each about its
/// own mean (removing a constant curvature). The block variance times bin² is the per-pixel
/// variance for independent pixels; when neighbours share noise within a bin (demosaicing),
/// it is what the mean's variance needs. `None` when there are too few second differences
/// to estimate a variance about their mean (B needs 4 cells along a side, or 3×3).
pub fn pixel_noise_var(
    width: u32,
    height: u32,
    bin: u32,
    value: impl Fn(u32, u32) -> f64,
) -> Option<f64> {
    let bin = bin.max(1);
    let (bw, bh) = ((width / bin) as usize, (height / bin) as usize);
    if bw < 3 && bh < 3 {
        return None;
    }
    let norm = f64::from(bin * bin);
    let mut blocks = vec![0.0; bw * bh];
    for by in 0..bh {
        for bx in 0..bw {
            let mut s = 0.0;
            for y in 0..bin {
                for x in 0..bin {
                    s += value(bx as u32 * bin + x, by as u32 * bin + y);
                }
            }
            blocks[by * bw + bx] = s / norm;
        }
    }
    let at = |x: usize, y: usize| blocks[y * bw + x];
    let mut pooled = Welford::default();
    if bw >= 3 {
        let mut rows = Welford::default();
        for y in 0..bh {
            for x in 1..bw - 1 {
                rows.push(at(x - 1, y) - 2.0 * at(x, y) + at(x + 1, y));
            }
        }
        pooled.merge_ss(&rows);
    }
    if bh >= 3 {
        let mut cols = Welford::default();
        for x in 0..bw {
            for y in 1..bh - 1 {
                cols.push(at(x, y - 1) - 2.0 * at(x, y) + at(x, y + 1));
            }
        }
        pooled.merge_ss(&cols);
    }
    let var_d = pooled.pooled_var()?;
    Some(var_d / 6.0 * norm)
}

/// Running mean and sum of squared deviations (Welford), with pooling of groups about their own
/// means.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Welford {
    n: usize,
    mean: f64,
    m2: f64,
    groups: usize,
}

impl Welford {
    pub(crate) fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }

    /// Sample variance (n − 1 denominator); 0 with fewer than two values.
    pub(crate) fn var(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            self.m2 / (self.n - 1) as f64
        }
    }

    /// Adds another group's squared deviations about its own mean.
    fn merge_ss(&mut self, other: &Welford) {
        if other.n > 0 {
            self.n += other.n;
            self.m2 += other.m2;
            self.groups += 1;
        }
    }

    /// Pooled variance of merged groups (one degree of freedom lost per group).
    fn pooled_var(&self) -> Option<f64> {
        let dof = self.n.checked_sub(self.groups)?;
        (dof > 0).then(|| self.m2 / dof as f64)
    }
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
