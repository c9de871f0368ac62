//! Fresnel reflectance terms: the lecture's dielectric `fresnel`, `schlick`'s approximation and
//! the exact `fresnel_conductor` for a complex index n + ik. Pure functions of the cosine
//! c = ωo·h = ωi·h; the models that use them live in `models`.

/// Dielectric Fresnel reflectance, unpolarized (the lecture's formula, exact):
///
/// F = ½ · (g − c)² / (g + c)² · (1 + [c(g + c) − 1]² / [c(g − c) + 1]²),  g = √(n² + c² − 1)
///
/// - `c`: cosine of the angle between the incident direction and the (micro)facet normal,
///   c = ωo·h (dimensionless, clamped to [0, 1]).
/// - `n`: relative index of refraction n_material / n_outside (dimensionless, > 0). For n < 1
///   (light inside the denser medium) total internal reflection happens when n² + c² − 1 < 0,
///   and then F = 1 exactly.
///
/// Returns F in [0, 1] (dimensionless). F(c = 1) = ((n − 1)/(n + 1))²; F → 1 at grazing
/// incidence (c → 0) for every n ≠ 1 (the lecture's prose swaps the angle words; the formula is
/// right). n = 1 exactly is no interface at all: F = 0 (the formula's 0/0 at c = 0 is avoided).
/// NaN inputs give NaN.
#[inline]
pub fn fresnel(c: f64, n: f64) -> f64 {
    if n == 1.0 {
        return 0.0;
    }
    let c = c.clamp(0.0, 1.0);
    let g2 = n * n + c * c - 1.0;
    if g2 < 0.0 {
        return 1.0; // total internal reflection
    }
    let g = g2.sqrt();
    let a = g - c;
    let b = g + c;
    let u = c * b - 1.0;
    let v = c * a + 1.0;
    // ½ (a²/b²)(1 + u²/v²) with one division; b > 0 and v > 0 whenever n > 0, n ≠ 1.
    0.5 * (a * a) * (v * v + u * u) / ((b * b) * (v * v))
}

/// Normal-incidence reflectance of a dielectric: F0 = ((n − 1)/(n + 1))² (dimensionless).
#[inline]
pub fn f0_dielectric(n: f64) -> f64 {
    let r = (n - 1.0) / (n + 1.0);
    r * r
}

/// Normal-incidence reflectance of a conductor with complex index n + ik:
/// F0 = ((n − 1)² + k²) / ((n + 1)² + k²) (dimensionless).
#[inline]
pub fn f0_conductor(n: f64, k: f64) -> f64 {
    ((n - 1.0) * (n - 1.0) + k * k) / ((n + 1.0) * (n + 1.0) + k * k)
}

/// Schlick's approximation of Fresnel reflectance:
///
/// F ≈ F0 + (1 − F0)(1 − c)⁵
///
/// - `c`: cosine ωo·h (dimensionless, clamped to [0, 1]).
/// - `f0`: reflectance at normal incidence (dimensionless, [0, 1]); see [`f0_dielectric`] and
///   [`f0_conductor`].
///
/// Exact at c = 1 and c = 0; at 80° with F0 = 0.04 it gives 0.40991 where [`fresnel`] gives
/// 0.38770. It does not model total internal reflection.
#[inline]
pub fn schlick(c: f64, f0: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    let x = 1.0 - c;
    let x2 = x * x;
    f0 + (1.0 - f0) * x2 * x2 * x
}

/// Exact unpolarized Fresnel reflectance of a conductor (absorbing medium) with complex relative
/// index η = n + ik, from the s and p amplitude coefficients:
///
/// sin²θt = (1 − c²)/η², cos θt = √(1 − sin²θt) (principal complex root),
/// r_s = (c − η cos θt)/(c + η cos θt), r_p = (η c − cos θt)/(η c + cos θt),
/// F = ½ (|r_s|² + |r_p|²)
///
/// - `c`: cosine of the angle of incidence ωo·h (dimensionless, clamped to [0, 1]).
/// - `n`, `k`: real and imaginary parts of the relative index (dimensionless, n > 0, k ≥ 0).
///
/// Returns F in [0, 1]. With k = 0 it equals [`fresnel`] (including total internal reflection
/// for n < 1, and F = 0 for n + ik = 1 exactly); at c = 1 it equals [`f0_conductor`]; at c = 0
/// it is 1.
pub fn fresnel_conductor(c: f64, n: f64, k: f64) -> f64 {
    if n == 1.0 && k == 0.0 {
        return 0.0; // no interface (as `fresnel`; avoids 1 − (1 − c²) rounding to 0 at grazing)
    }
    let c = c.clamp(0.0, 1.0);
    let eta = Complex::new(n, k);
    let sin2_t = Complex::new(1.0 - c * c, 0.0).div(eta.mul(eta));
    let cos_t = Complex::new(1.0 - sin2_t.re, -sin2_t.im).sqrt();
    let eta_cos_t = eta.mul(cos_t);
    let ci = Complex::new(c, 0.0);
    let rs = ci.sub(eta_cos_t).div(ci.add(eta_cos_t));
    let eta_c = eta.scale(c);
    let rp = eta_c.sub(cos_t).div(eta_c.add(cos_t));
    let f = 0.5 * (rs.norm_sqr() + rp.norm_sqr());
    if f.is_nan() && c == 0.0 {
        1.0 // 0/0 only when c = 0 and η cos θt = 0 (η = 1 at grazing): grazing limit
    } else {
        f
    }
}

/// The few complex operations [`fresnel_conductor`] needs.
#[derive(Clone, Copy, Debug)]
struct Complex {
    re: f64,
    im: f64,
}

impl Complex {
    fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }
    fn mul(self, o: Self) -> Self {
        Self::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
    fn scale(self, s: f64) -> Self {
        Self::new(self.re * s, self.im * s)
    }
    fn norm_sqr(self) -> f64 {
        self.re * self.re + self.im * self.im
    }
    fn div(self, o: Self) -> Self {
        let d = o.norm_sqr();
        Self::new((self.re * o.re + self.im * o.im) / d, (self.im * o.re - self.re * o.im) / d)
    }
    /// Principal square root (real part ≥ 0).
    fn sqrt(self) -> Self {
        let r = self.re.hypot(self.im);
        let re = ((r + self.re) * 0.5).max(0.0).sqrt();
        let im = ((r - self.re) * 0.5).max(0.0).sqrt();
        Self::new(re, if self.im < 0.0 { -im } else { im })
    }
}
