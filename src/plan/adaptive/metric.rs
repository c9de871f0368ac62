//! The refinement's metric space: a pose's coordinates (θi, θo, φd, φi in degrees), the
//! distance between two of them, their midpoint and the pose back, and the lower bound on the
//! azimuth weight the index prunes with. Which poses to propose is `adaptive`'s; the index over
//! these coordinates is `adaptive::index`.

use gonio_brdf::coords::to_isotropic;

use crate::kinematics::wrap360;
use crate::pose::Pose;

/// A point of the refinement space, degrees: [θi, θo, φd, φi].
pub type Point = [f64; 4];

/// The refinement's coordinates of a pose, degrees: [θi, θo, φd, φi].
/// Isotropic: φd folded into [0°, 180°], φi = 0 (unused). Anisotropic: the pose turned by a
/// half turn about the normal where that puts φi in [0°, 180°) (`plan::grid`, "Anisotropic
/// grids"), φd = φo − φi in [0°, 360°); both azimuths wrap.
pub fn coords(p: &Pose, anisotropic: bool) -> Point {
    if !anisotropic {
        let (ti, to, pd) = to_isotropic(p.wi(), p.wo());
        return [ti.to_degrees(), to.to_degrees(), pd.to_degrees(), 0.0];
    }
    let (mut pi, mut po) = (wrap360(p.phi_i_deg), p.phi_o_deg);
    if pi >= 180.0 {
        pi -= 180.0;
        po -= 180.0;
    }
    [p.theta_i_deg, p.theta_o_deg, wrap360(po - pi), pi]
}

/// The periods of the coordinates that wrap (φd 360°, φi 180°; none when isotropic).
pub fn periods(anisotropic: bool) -> [Option<f64>; 4] {
    if anisotropic {
        [None, None, Some(360.0), Some(180.0)]
    } else {
        [None; 4]
    }
}

/// b − a per coordinate, the short way round where the coordinate wraps.
fn difference(a: &Point, b: &Point, anisotropic: bool) -> Point {
    let p = periods(anisotropic);
    std::array::from_fn(|k| {
        let d = b[k] - a[k];
        p[k].map_or(d, |t| d - t * (d / t).round())
    })
}

/// Distance in the refinement metric, degrees: θ differences as they are, azimuths weighted by
/// the sine of the mean polar angles (an azimuth step moves a direction less near the normal):
/// φd by the larger of θi's and θo's, φi by θi's. So it is at least |Δθi| and |Δθo|, and at
/// least |Δφd| times that weight (what `index` prunes with).
pub fn distance(a: &Point, b: &Point, anisotropic: bool) -> f64 {
    let si = (0.5 * (a[0] + b[0])).to_radians().sin();
    let w = si.max((0.5 * (a[1] + b[1])).to_radians().sin());
    let e = difference(a, b, anisotropic);
    let d = [e[0], e[1], e[2] * w, e[3] * si];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3]).sqrt()
}

/// The midpoint of `a` and `b`: the mean where a coordinate does not wrap, halfway along the
/// short way round where it does.
pub fn midpoint(a: &Point, b: &Point, anisotropic: bool) -> Point {
    let p = periods(anisotropic);
    let e = difference(a, b, anisotropic);
    std::array::from_fn(|k| match p[k] {
        None => 0.5 * (a[k] + b[k]),
        Some(t) => (a[k] + 0.5 * e[k]).rem_euclid(t),
    })
}

/// The pose at refinement coordinates `m`.
pub fn pose_at(m: &Point, anisotropic: bool) -> Pose {
    if anisotropic {
        Pose::new(m[0], m[3], m[1], wrap360(m[3] + m[2]))
    } else {
        Pose::new(m[0], 0.0, m[1], m[2])
    }
}

/// A lower bound on the φd weight of [`distance`] between `q` and any point whose θi and θo
/// are each within `r` degrees of `q`'s: the larger of the least sines of the two mean polar
/// angles over those ranges, less a margin for rounding (≤ 0: no bound).
pub fn azimuth_weight_bound(q: &Point, r: f64) -> f64 {
    let least = |theta: f64| sin_min_deg(theta - 0.5 * r, theta + 0.5 * r);
    least(q[0]).max(least(q[1])) - 1e-12
}

/// The least value of sin over the angles `lo…hi`, degrees.
fn sin_min_deg(lo: f64, hi: f64) -> f64 {
    // sin's troughs are at 270° + k · 360°.
    let trough = 270.0 + 360.0 * ((lo - 270.0) / 360.0).ceil();
    if lo.is_nan() || hi.is_nan() || hi - lo >= 360.0 || trough <= hi {
        return -1.0;
    }
    lo.to_radians().sin().min(hi.to_radians().sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Anisotropic coordinates take the half turn (φi into [0°, 180°)) and wrap their azimuths;
    /// isotropic ones fold φd and ignore φi.
    #[test]
    fn anisotropic_coordinates_wrap_and_midpoints_go_the_short_way() {
        let c = coords(&Pose::new(30.0, 200.0, 40.0, 250.0), true);
        assert_eq!(c, [30.0, 40.0, 50.0, 20.0]);
        let iso = coords(&Pose::new(30.0, 200.0, 40.0, 250.0), false);
        assert!((iso[2] - 50.0).abs() < 1e-9 && iso[3] == 0.0, "{iso:?}");
        let (a, b) = ([30.0, 40.0, 350.0, 170.0], [30.0, 40.0, 10.0, 10.0]);
        let m = midpoint(&a, &b, true);
        assert!(m[2].abs() < 1e-12 || (m[2] - 360.0).abs() < 1e-12, "{m:?}");
        assert!(m[3].abs() < 1e-12 || (m[3] - 180.0).abs() < 1e-12, "{m:?}");
        // 20° of φd and 20° of φi the short way round, weighted by sin 30° and sin 40°.
        let d = distance(&a, &b, true);
        let w = 30f64.to_radians().sin().max(40f64.to_radians().sin());
        let want = ((20.0 * w).powi(2) + (20.0 * 30f64.to_radians().sin()).powi(2)).sqrt();
        assert!((d - want).abs() < 1e-9, "{d} vs {want}");
        let p = pose_at(&[30.0, 40.0, 50.0, 20.0], true);
        assert_eq!(p, Pose::new(30.0, 20.0, 40.0, 70.0));
    }

    /// The least sine over a range: at an end inside a half period, −1 over a trough.
    #[test]
    fn the_least_sine_is_at_an_end_or_a_trough() {
        assert!((sin_min_deg(10.0, 80.0) - 10f64.to_radians().sin()).abs() < 1e-15);
        assert!((sin_min_deg(100.0, 170.0) - 170f64.to_radians().sin()).abs() < 1e-15);
        assert_eq!(sin_min_deg(200.0, 300.0), -1.0);
        assert_eq!(sin_min_deg(-100.0, -80.0), -1.0);
        assert_eq!(sin_min_deg(0.0, 400.0), -1.0);
        assert!((sin_min_deg(-5.0, 5.0) - (-5f64).to_radians().sin()).abs() < 1e-15);
        // The bound holds for every pair of points within the θ ranges (sampled).
        let q = [20.0, 50.0, 0.0, 0.0];
        let r = 7.0;
        let bound = azimuth_weight_bound(&q, r);
        for i in 0..=20 {
            for o in 0..=20 {
                let b = [q[0] - r + 0.7 * i as f64, q[1] - r + 0.7 * o as f64, 0.0, 0.0];
                let si = (0.5 * (q[0] + b[0])).to_radians().sin();
                let w = si.max((0.5 * (q[1] + b[1])).to_radians().sin());
                assert!(w >= bound, "{b:?}: {w} < {bound}");
            }
        }
    }
}
