//! Weighted local polynomial regression (quadratic, linear or constant) at a point, as its
//! equivalent kernel: the weights lᵢ such that the fitted value at the point is Σ lᵢ yᵢ for
//! any data yᵢ (Fan & Gijbels 1996, §3.2), in the directions the data span. Owns the basis,
//! the choice of directions and the solve; the coordinates, weights, which degree and what y
//! is are the caller's (`resample`).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Terms of the quadratic in three coordinates: 1, x, y, z, x², y², z², xy, xz, yz.
pub const TERMS: usize = 10;

/// Terms of the linear polynomial in three coordinates: 1, x, y, z.
pub const LINEAR_TERMS: usize = 4;

/// Ridge on every term but the constant, relative to Σ wᵢ: a guard against rounding, far
/// below any term the fitted directions carry.
const RIDGE: f64 = 1e-9;

/// What the regression at a point came to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fit {
    /// The kernel is in `l`; the quadratic was fitted in `dims` directions (3: the data
    /// spread in every direction; fewer: they lie on a sheet or a line).
    Kernel { dims: usize },
    /// The data are thin in some direction and the point lies off them along it by more than
    /// `off`: no estimate.
    OffTheData,
    /// Zero weights, or the system could not be solved.
    Unsolved,
}

/// The basis of degree `degree` (1 or 2) at coordinates `t` (the first `dims` used): 1, the
/// `dims` coordinates and, for 2, their squares and products; the unused terms 0.
fn basis(t: [f64; 3], dims: usize, degree: usize) -> SVector<f64, TERMS> {
    let mut p = SVector::<f64, TERMS>::zeros();
    p[0] = 1.0;
    let mut k = 1;
    for &ta in &t[..dims] {
        p[k] = ta;
        k += 1;
    }
    if degree >= 2 {
        for a in 0..dims {
            for b in a..dims {
                p[k] = t[a] * t[b];
                k += 1;
            }
        }
    }
    p
}

/// Terms of the polynomial of degree `degree` (0, 1 or 2) in `dims` coordinates.
pub const fn terms(dims: usize, degree: usize) -> usize {
    match degree {
        0 => 1,
        1 => 1 + dims,
        _ => 1 + dims + dims * (dims + 1) / 2,
    }
}

/// The equivalent kernel of the weighted least-squares polynomial of degree `degree` (0: the
/// weighted mean, lᵢ = wᵢ/Σw, every direction unfitted and no distance checked; 1: linear;
/// 2: quadratic) through points at offsets `x` from the point estimated (in units of the
/// bandwidth, so that the terms are O(1)) with weights `w` ≥ 0, into `l` (cleared first).
///
/// The directions: the eigenvectors of the points' weighted covariance; one along which they
/// spread less than `thin` (standard deviation) is not fitted — the data cannot tell a slope
/// there — and the point must then lie within `off` of their weighted mean along it, else
/// [`Fit::OffTheData`]. In the t coordinates along the fitted directions, β = (TᵀWT + λD)⁻¹TᵀWy
/// and the value at the point β₀ = Σ lᵢ yᵢ with lᵢ = wᵢ·φ(tᵢ)ᵀ(TᵀWT + λD)⁻¹e₀ (D = diag(0, 1,
/// …, 1), λ = [`RIDGE`]·Σw): Σ lᵢ = 1 and a polynomial of the degree in the fitted
/// directions is reproduced at the point.
pub fn equivalent_kernel(
    x: &[[f64; 3]],
    w: &[f64],
    degree: usize,
    thin: f64,
    off: f64,
    l: &mut Vec<f64>,
) -> Fit {
    l.clear();
    let total: f64 = w.iter().sum();
    if !(total > 0.0 && total.is_finite()) {
        return Fit::Unsolved;
    }
    if degree == 0 {
        l.extend(w.iter().map(|wi| wi / total));
        return Fit::Kernel { dims: 0 };
    }
    let v = |p: &[f64; 3]| Vector3::new(p[0], p[1], p[2]);
    let mean = x.iter().zip(w).fold(Vector3::zeros(), |m, (p, &wi)| m + wi * v(p)) / total;
    let cov = x.iter().zip(w).fold(Matrix3::zeros(), |c, (p, &wi)| {
        let d = v(p) - mean;
        c + wi * d * d.transpose()
    }) / total;
    let eig = cov.symmetric_eigen();
    let mut dirs: Vec<Vector3<f64>> = Vec::with_capacity(3);
    for k in 0..3 {
        let e = eig.eigenvectors.column(k).into_owned();
        if eig.eigenvalues[k] >= thin * thin {
            dirs.push(e);
        } else if e.dot(&mean).abs() > off {
            return Fit::OffTheData;
        }
    }
    let dims = dirs.len();
    let t_of = |p: &[f64; 3]| {
        let mut t = [0.0; 3];
        for (a, e) in dirs.iter().enumerate() {
            t[a] = e.dot(&v(p));
        }
        t
    };
    let mut a = SMatrix::<f64, TERMS, TERMS>::zeros();
    for (p, &wi) in x.iter().zip(w) {
        let b = basis(t_of(p), dims, degree);
        a += wi * b * b.transpose();
    }
    let used = terms(dims, degree);
    for k in 1..TERMS {
        a[(k, k)] += if k < used { RIDGE * total } else { 1.0 };
    }
    let Some(chol) = a.cholesky() else {
        return Fit::Unsolved;
    };
    let mut e0 = SVector::<f64, TERMS>::zeros();
    e0[0] = 1.0;
    let z = chol.solve(&e0);
    l.extend(x.iter().zip(w).map(|(p, &wi)| wi * basis(t_of(p), dims, degree).dot(&z)));
    if l.iter().all(|v| v.is_finite()) {
        Fit::Kernel { dims }
    } else {
        Fit::Unsolved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// A quadratic in the coordinates is reproduced at the point from scattered points around
    /// it, and off-centre (the point need not be among the data's middle).
    #[test]
    fn a_quadratic_is_reproduced_at_the_point() {
        let q = |x: [f64; 3]| {
            2.0 + 0.3 * x[0] - 0.7 * x[1] + 0.1 * x[2] + 0.5 * x[0] * x[0] - 0.2 * x[1] * x[2]
                + 0.05 * x[2] * x[2]
        };
        let mut u = uniform(7);
        for shift in [0.0, 0.4] {
            let x: Vec<[f64; 3]> = (0..40).map(|_| [u() + shift, u(), u()]).collect();
            let w: Vec<f64> = x.iter().map(|p| 1.0 + p[0] * p[0]).collect();
            let mut l = Vec::new();
            assert_eq!(equivalent_kernel(&x, &w, 2, 0.05, 0.1, &mut l), Fit::Kernel { dims: 3 });
            let got: f64 = l.iter().zip(&x).map(|(li, xi)| li * q(*xi)).sum();
            assert!((got - q([0.0; 3])).abs() < 1e-7, "shift {shift}: {got}");
            assert!((l.iter().sum::<f64>() - 1.0).abs() < 1e-7);
        }
    }

    /// Points on a sheet (z = 0.02 ± 0.001) leave z unfitted: the kernel gives the value on
    /// the sheet — a quadratic in x and y reproduced — when the point is near it, and no
    /// estimate when it is farther than `off`.
    #[test]
    fn a_direction_the_data_do_not_span_is_not_fitted() {
        let mut u = uniform(3);
        let x: Vec<[f64; 3]> = (0..30).map(|_| [u(), u(), 0.02 + 0.001 * u()]).collect();
        let w = vec![1.0; x.len()];
        let mut l = Vec::new();
        assert_eq!(equivalent_kernel(&x, &w, 2, 0.05, 0.1, &mut l), Fit::Kernel { dims: 2 });
        let y = |p: [f64; 3]| 1.0 + p[0] - 2.0 * p[1] + 0.3 * p[0] * p[1];
        let got: f64 = l.iter().zip(&x).map(|(li, xi)| li * y(*xi)).sum();
        // The fitted directions are the covariance's eigenvectors, tilted off x and y by the
        // sheet's scatter (10⁻³ against 0.02 off the point): the value comes from a foot on
        // the sheet about 10⁻⁵ away from (0, 0, 0.02), hence 10⁻⁴ rather than rounding.
        assert!((got - 1.0).abs() < 1e-4, "{got}");
        assert_eq!(equivalent_kernel(&x, &w, 2, 0.05, 0.01, &mut l), Fit::OffTheData);
        assert_eq!(equivalent_kernel(&x, &vec![0.0; x.len()], 2, 0.05, 0.1, &mut l), Fit::Unsolved);
    }

    /// Degree 1 reproduces a linear function at a point off to one side of the data (an
    /// extrapolation), which degree 2 would too; degree 0 is the weighted mean.
    #[test]
    fn lower_degrees_reproduce_their_polynomials() {
        let lin = |x: [f64; 3]| 1.5 - 0.4 * x[0] + 0.2 * x[1] + 0.9 * x[2];
        let mut u = uniform(11);
        let x: Vec<[f64; 3]> = (0..25).map(|_| [0.5 + 0.5 * u(), u(), u()]).collect();
        let w: Vec<f64> = x.iter().map(|p| 2.0 - p[1]).collect();
        let mut l = Vec::new();
        assert_eq!(equivalent_kernel(&x, &w, 1, 0.05, 0.1, &mut l), Fit::Kernel { dims: 3 });
        let got: f64 = l.iter().zip(&x).map(|(li, xi)| li * lin(*xi)).sum();
        assert!((got - lin([0.0; 3])).abs() < 1e-7, "{got}");
        assert_eq!(equivalent_kernel(&x, &w, 0, 0.05, 0.1, &mut l), Fit::Kernel { dims: 0 });
        let mean =
            x.iter().zip(&w).map(|(p, wi)| wi * lin(*p)).sum::<f64>() / w.iter().sum::<f64>();
        let got: f64 = l.iter().zip(&x).map(|(li, xi)| li * lin(*xi)).sum();
        assert!((got - mean).abs() < 1e-12, "{got} {mean}");
    }
}
