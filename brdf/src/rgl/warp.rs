//! The 2D marginal warp of the RGL format, ported from Mitsuba 3
//! (`include/mitsuba/core/distr_2d.h`, `Marginal2D<Float, Dimension, Continuous = true>`, with
//! `Distribution2D::interpolate_weights` and `dr::binary_search`), in f32 as the readers run
//! it: a bilinear density on [0, 1]² (optionally one per grid of parameter values, linearly
//! blended), its inversion-method `sample`, the inverse `invert`, and `eval`. Owns no file
//! layout; the file (`gonio::export::rgl`) says which field becomes which warp.

/// `dr::Epsilon<float>` and `dr::OneMinusEpsilon<float>`.
const EPSILON: f32 = 5.960_464_5e-8;
const ONE_MINUS_EPSILON: f32 = 0.999_999_94;

/// Why a warp cannot be built from the given array.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WarpError {
    #[error("a 2D table needs at least 2 × 2 values, got {0} × {1}")]
    TooSmall(u32, u32),
    #[error("parameter {0} has no values")]
    NoParamValues(usize),
    #[error("the table holds {found} values; its shape needs {expected}")]
    WrongLength { expected: usize, found: usize },
}

/// `drjit::lerp(a, b, t)` = fmadd(b, t, fnmadd(a, t, a)).
#[inline]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    b.mul_add(t, (-a).mul_add(t, a))
}

/// `dr::binary_search(start, end, pred)`: the first index in [start, end] where `pred` is
/// false (end when it holds everywhere before), with drjit's fixed iteration count.
fn binary_search(start: u32, end: u32, pred: impl Fn(u32) -> bool) -> u32 {
    let iterations = if start < end { (end - start).ilog2() + 1 } else { 0 };
    let (mut lo, mut hi) = (start, end);
    for _ in 0..iterations {
        let middle = (lo + hi) >> 1;
        if pred(middle) {
            lo = (middle + 1).min(hi);
        } else {
            hi = middle;
        }
    }
    lo
}

/// Mitsuba's `MarginalContinuous2D<Dimension>`: `data` is `N0 × … × Nn × h × w` (last index
/// fastest), the parameters' value grids are `params` (one `Vec` per parameter, `N0` first).
#[derive(Clone, Debug)]
pub struct Marginal2D {
    w: u32,
    h: u32,
    patch: [f32; 2],
    inv_patch: [f32; 2],
    param_values: Vec<Vec<f32>>,
    param_strides: Vec<u32>,
    data: Vec<f32>,
    marg_cdf: Vec<f32>,
    cond_cdf: Vec<f32>,
    normalized: bool,
}

impl Marginal2D {
    /// Builds the warp (Mitsuba's constructor): with `enable_sampling` the conditional and
    /// marginal CDFs of each slice (trapezoid sums in f64, stored in f32) and, with
    /// `normalize`, the slice scaled to integrate to 1 over the unit square.
    pub fn new(
        data: &[f32],
        size: [u32; 2],
        params: Vec<Vec<f32>>,
        normalize: bool,
        enable_sampling: bool,
    ) -> Result<Self, WarpError> {
        let [w, h] = size;
        if w < 2 || h < 2 {
            return Err(WarpError::TooSmall(w, h));
        }
        let mut slices = 1u32;
        let mut param_strides = vec![0u32; params.len()];
        for i in (0..params.len()).rev() {
            let res = params[i].len() as u32;
            if res < 1 {
                return Err(WarpError::NoParamValues(i));
            }
            param_strides[i] = if res > 1 { slices } else { 0 };
            slices *= res;
        }
        let n_data = (w * h) as usize;
        let expected = slices as usize * n_data;
        if data.len() != expected {
            return Err(WarpError::WrongLength { expected, found: data.len() });
        }
        let (n_marg, n_cond) = ((h - 1) as usize, ((w - 1) * h) as usize);
        let (scale_x, scale_y) = (0.5 / f64::from(w - 1), 0.5 / f64::from(h - 1));
        let mut data_out = Vec::with_capacity(expected);
        let mut marg_cdf = Vec::new();
        let mut cond_cdf = Vec::new();
        for slice in data.chunks_exact(n_data) {
            let mut norm = 1.0f32;
            if enable_sampling {
                let mut row_sum = vec![0f64; h as usize];
                let c0 = cond_cdf.len();
                for (y, sum) in row_sum.iter_mut().enumerate() {
                    let mut accum = 0f64;
                    for x in 0..(w - 1) as usize {
                        let i = y * w as usize + x;
                        accum += scale_x * (f64::from(slice[i]) + f64::from(slice[i + 1]));
                        cond_cdf.push(accum as f32);
                    }
                    *sum = accum;
                }
                let m0 = marg_cdf.len();
                let mut accum = 0f64;
                for y in 0..(h - 1) as usize {
                    accum += scale_y * (row_sum[y] + row_sum[y + 1]);
                    marg_cdf.push(accum as f32);
                }
                if normalize {
                    norm = (1.0 / accum) as f32;
                }
                cond_cdf[c0..c0 + n_cond].iter_mut().for_each(|v| *v *= norm);
                marg_cdf[m0..m0 + n_marg].iter_mut().for_each(|v| *v *= norm);
            } else if normalize {
                let mut sum = 0f64;
                for y in 0..(h - 1) as usize {
                    for x in 0..(w - 1) as usize {
                        let i = y * w as usize + x;
                        sum += f64::from(slice[i])
                            + f64::from(slice[i + 1])
                            + f64::from(slice[i + w as usize])
                            + f64::from(slice[i + w as usize + 1]);
                    }
                }
                norm = (1.0 / (scale_x * scale_y * sum)) as f32;
            }
            data_out.extend(slice.iter().map(|v| v * norm));
        }
        Ok(Self {
            w,
            h,
            patch: [1.0 / (w - 1) as f32, 1.0 / (h - 1) as f32],
            inv_patch: [(w - 1) as f32, (h - 1) as f32],
            param_values: params,
            param_strides,
            data: data_out,
            marg_cdf,
            cond_cdf,
            normalized: normalize,
        })
    }

    /// `interpolate_weights`: the slice offset and, per parameter, the weights of the two
    /// neighbouring grid values (clamped at the ends).
    fn weights(&self, param: &[f32]) -> (u32, Vec<f32>) {
        let mut weight = vec![0f32; 2 * self.param_values.len()];
        let mut slice_offset = 0u32;
        for (dim, values) in self.param_values.iter().enumerate() {
            if values.len() == 1 {
                weight[2 * dim] = 1.0;
                weight[2 * dim + 1] = 0.0;
                continue;
            }
            let p = param.get(dim).copied().unwrap_or(0.0);
            let n = values.len() as u32;
            // math::find_interval: binary_search(1, n − 1, values[i] < p) − 1
            let index = binary_search(1, n - 1, |i| values[i as usize] < p) - 1;
            let (p0, p1) = (values[index as usize], values[index as usize + 1]);
            let w1 = ((p - p0) / (p1 - p0)).clamp(0.0, 1.0);
            weight[2 * dim + 1] = w1;
            weight[2 * dim] = 1.0 - w1;
            slice_offset += self.param_strides[dim] * index;
        }
        (slice_offset, weight)
    }

    /// `lookup<Dim>`: `data[i0 + offset]` blended over the parameters' two neighbours.
    fn lookup(&self, data: &[f32], offset: u32, i0: u32, size: u32, w: &[f32], dim: usize) -> f32 {
        if dim == 0 {
            return data.get((i0 + offset) as usize).copied().unwrap_or(0.0);
        }
        let i1 = i0 + self.param_strides[dim - 1] * size;
        let (w0, w1) = (w[2 * dim - 2], w[2 * dim - 1]);
        let v0 = self.lookup(data, offset, i0, size, w, dim - 1);
        let v1 = if w1 == 0.0 { 0.0 } else { self.lookup(data, offset, i1, size, w, dim - 1) };
        v0.mul_add(w0, v1 * w1)
    }

    fn dims(&self) -> usize {
        self.param_values.len()
    }

    /// A patch's four corner densities, blended over the slices: (x, y) = (0, 0), (1, 0),
    /// (0, 1), (1, 1) from the data index `off` of its lower corner.
    fn corners(&self, off: u32, wt: &[f32]) -> [f32; 4] {
        let (n_data, d) = (self.w * self.h, self.dims());
        [0, 1, self.w, self.w + 1].map(|o| self.lookup(&self.data, o, off, n_data, wt, d))
    }

    /// The density at `pos` (bilinear; the slice blend by `param`).
    pub fn eval(&self, pos: [f32; 2], param: &[f32]) -> f32 {
        let (slice, w) = self.weights(param);
        let mut p = [pos[0].clamp(0.0, 1.0), pos[1].clamp(0.0, 1.0)];
        p[0] *= self.inv_patch[0];
        p[1] *= self.inv_patch[1];
        let ox = (p[0] as u32).min(self.w - 2);
        let oy = (p[1] as u32).min(self.h - 2);
        p[0] -= ox as f32;
        p[1] -= oy as f32;
        let [v00, v10, v01, v11] = self.corners(ox + oy * self.w + slice * self.w * self.h, &w);
        lerp(lerp(v00, v10, p[0]), lerp(v01, v11, p[0]), p[1])
    }

    /// `sample_segment`: the position in a linear segment [v0, v1] of width 1/inv_width whose
    /// integral from its start is `sample`.
    fn sample_segment(sample: f32, inv_width: f32, v0: f32, v1: f32) -> f32 {
        let non_const = (v0 - v1).abs() > 1e-4 * (v0 + v1);
        let divisor = if non_const { v0 - v1 } else { v0 + v1 };
        let mut s = sample * 2.0 * inv_width;
        if non_const {
            s = v0 - (v0 * v0 + s * (v1 - v0)).max(0.0).sqrt();
        }
        if divisor != 0.0 {
            s /= divisor;
        }
        s
    }

    /// `invert_segment`: the integral of the segment from its start to `sample`.
    fn invert_segment(sample: f32, width: f32, v0: f32, v1: f32) -> f32 {
        sample * lerp(v0, v1, 0.5 * sample) * width
    }

    /// `sample_continuous`: a uniform point of [0, 1]² to a point distributed as the density,
    /// and the density there. Needs `enable_sampling`.
    pub fn sample(&self, sample: [f32; 2], param: &[f32]) -> ([f32; 2], f32) {
        let (w, h) = (self.w, self.h);
        let (n_cond, n_marg, n_data) = (h * (w - 1), h - 1, w * h);
        let (slice, wt) = self.weights(param);
        let d = self.dims();
        let mut s = [
            sample[0].clamp(EPSILON, ONE_MINUS_EPSILON),
            sample[1].clamp(EPSILON, ONE_MINUS_EPSILON),
        ];
        let offset_marg = slice * n_marg;
        let fetch_marginal =
            |idx: u32| self.lookup(&self.marg_cdf, 0, offset_marg + idx, n_marg, &wt, d);
        if !self.normalized {
            s[1] *= fetch_marginal(n_marg - 1);
        }
        let row = binary_search(0, n_marg - 1, |i| fetch_marginal(i) < s[1]);
        if row > 0 {
            s[1] -= fetch_marginal(row - 1);
        }
        let offset_cond = slice * n_cond + row * (w - 1);
        let r0 = self.lookup(&self.cond_cdf, (w - 1) - 1, offset_cond, n_cond, &wt, d);
        let r1 = self.lookup(&self.cond_cdf, 2 * (w - 1) - 1, offset_cond, n_cond, &wt, d);
        s[1] = Self::sample_segment(s[1], self.inv_patch[1], r0, r1);
        s[0] *= lerp(r0, r1, s[1]);
        let sy = s[1];
        let fetch_conditional = |idx: u32| {
            let i = idx + offset_cond;
            let v0 = self.lookup(&self.cond_cdf, 0, i, n_cond, &wt, d);
            let v1 = self.lookup(&self.cond_cdf, w - 1, i, n_cond, &wt, d);
            lerp(v0, v1, sy)
        };
        // Mitsuba searches [0, w − 1]; the last index only arises from round-off and would
        // read past the row, so it is clamped to the last patch.
        let col = binary_search(0, w - 1, |i| fetch_conditional(i) < s[0]).min(w - 2);
        if col > 0 {
            s[0] -= fetch_conditional(col - 1);
        }
        let off = slice * n_data + row * w + col;
        let [v00, v10, v01, v11] = self.corners(off, &wt);
        let c0 = lerp(v00, v01, s[1]);
        let c1 = lerp(v10, v11, s[1]);
        s[0] = Self::sample_segment(s[0], self.inv_patch[0], c0, c1);
        (
            [(col as f32 + s[0]) * self.patch[0], (row as f32 + s[1]) * self.patch[1]],
            lerp(c0, c1, s[0]),
        )
    }

    /// `invert_continuous`: the inverse of [`Self::sample`], and the density at the point.
    pub fn invert(&self, sample: [f32; 2], param: &[f32]) -> ([f32; 2], f32) {
        let (w, h) = (self.w, self.h);
        let (n_cond, n_marg, n_data) = (h * (w - 1), h - 1, w * h);
        let (slice, wt) = self.weights(param);
        let d = self.dims();
        let mut s = [sample[0].clamp(0.0, 1.0), sample[1].clamp(0.0, 1.0)];
        s[0] *= self.inv_patch[0];
        s[1] *= self.inv_patch[1];
        let px = (s[0] as u32).min(w - 2);
        let py = (s[1] as u32).min(h - 2);
        s[0] -= px as f32;
        s[1] -= py as f32;
        let off = slice * n_data + py * w + px;
        let [v00, v10, v01, v11] = self.corners(off, &wt);
        let c0 = lerp(v00, v01, s[1]);
        let c1 = lerp(v10, v11, s[1]);
        let pdf = lerp(c0, c1, s[0]);
        s[0] = Self::invert_segment(s[0], self.patch[0], c0, c1);
        let offset_cond = slice * n_cond + py * (w - 1);
        let sy = s[1];
        let fetch_conditional = |idx: u32| {
            let i = idx + offset_cond;
            let v0 = self.lookup(&self.cond_cdf, 0, i, n_cond, &wt, d);
            let v1 = self.lookup(&self.cond_cdf, w - 1, i, n_cond, &wt, d);
            lerp(v0, v1, sy)
        };
        if px > 0 {
            s[0] += fetch_conditional(px - 1);
        }
        let r0 = self.lookup(&self.cond_cdf, (w - 1) - 1, offset_cond, n_cond, &wt, d);
        let r1 = self.lookup(&self.cond_cdf, 2 * (w - 1) - 1, offset_cond, n_cond, &wt, d);
        s[0] /= lerp(r0, r1, s[1]);
        s[1] = Self::invert_segment(s[1], self.patch[1], r0, r1);
        let offset_marg = slice * n_marg;
        if py > 0 {
            s[1] += self.lookup(&self.marg_cdf, 0, offset_marg + py - 1, n_marg, &wt, d);
        }
        if !self.normalized {
            s[1] /= self.lookup(&self.marg_cdf, 0, offset_marg + n_marg - 1, n_marg, &wt, d);
        }
        (s, pdf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lumpy 2D density with two parameter slices.
    fn lumpy() -> Marginal2D {
        let (w, h) = (7u32, 5u32);
        let mut data = Vec::new();
        for k in 0..2 {
            for y in 0..h {
                for x in 0..w {
                    data.push(0.1 + ((x * 3 + y * 5 + k * 7) % 11) as f32);
                }
            }
        }
        Marginal2D::new(&data, [w, h], vec![vec![0.0, 1.0]], true, true).unwrap()
    }

    #[test]
    fn invert_undoes_sample() {
        let m = lumpy();
        for p in [0.0f32, 0.3, 1.0] {
            for i in 1..20 {
                for j in 1..20 {
                    let u = [i as f32 / 20.0, j as f32 / 20.0];
                    let (x, pdf) = m.sample(u, &[p]);
                    let (back, pdf2) = m.invert(x, &[p]);
                    assert!((back[0] - u[0]).abs() < 2e-4 && (back[1] - u[1]).abs() < 2e-4);
                    assert!((pdf - pdf2).abs() < 1e-3 * pdf, "{pdf} {pdf2}");
                    assert!((m.eval(x, &[p]) - pdf).abs() < 1e-3 * pdf);
                }
            }
        }
    }

    #[test]
    fn normalized_density_integrates_to_one() {
        let m = lumpy();
        let n = 200;
        let mut sum = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                let x = [(i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32];
                sum += f64::from(m.eval(x, &[0.5]));
            }
        }
        assert!((sum / (n * n) as f64 - 1.0).abs() < 1e-3, "{}", sum / (n * n) as f64);
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(Marginal2D::new(&[1.0; 2], [1, 2], vec![], true, true).is_err());
        assert!(Marginal2D::new(&[1.0; 5], [2, 2], vec![], true, true).is_err());
        assert!(Marginal2D::new(&[1.0; 4], [2, 2], vec![vec![]], true, true).is_err());
    }
}
