//! The way between two poses. Every axis starts at once and follows its own trapezoid
//! (`motion`), so on the way the arms show directions that no pose of the plan has: the light
//! and camera can pass closer than `min_separation_deg` although both ends obey it. [`route`]
//! bounds the closest approach along the move (a certified bound, not samples) and, when the
//! direct move passes too close, splits it into legs (some axes first, the rest after) that do
//! not. Owns no bus and no timing beyond `motion`'s profiles: the mover executes the legs, the
//! planner's estimate counts them.

use super::{separation_deg, Kinematics, Unreachable, ANGLE_EPS_DEG};
use crate::config::Coordinate;
use crate::motion::{MotionModel, MoveTime};

/// How much closer than `min_separation_deg` the arms may come on the way (never at a pose):
/// the bound below is exact only as the sampled pieces shrink to nothing, and a pose at exactly
/// the minimum is approached along it. A twentieth of a degree is far below a servo's following
/// error.
pub const PATH_TOLERANCE_DEG: f64 = 0.05;

/// Bisection depth before a piece of the path that cannot be shown clear counts as blocked.
const MAX_DEPTH: u32 = 30;

/// A move split into legs, executed one after another.
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    /// Goal tick vectors in order (config axis order); the last is the move's target. A move
    /// that needs no detour (or goes nowhere) has one leg.
    pub legs: Vec<Vec<i32>>,
    /// A lower bound of the light–camera angle along the whole route, degrees.
    pub closest_deg: f64,
}

impl Route {
    /// The route's time from `from`: each leg a move of its own (its slowest axis, then its
    /// settle), one after another.
    pub fn move_time(&self, motion: &MotionModel, from: &[i32]) -> MoveTime {
        let mut cur = from;
        let mut total = MoveTime::default();
        for leg in &self.legs {
            let m = motion.move_time(cur, leg);
            total.travel += m.travel;
            total.settle += m.settle;
            cur = leg;
        }
        total
    }
}

impl Kinematics {
    /// The configured minimum angle between light and camera, degrees.
    pub fn min_separation_deg(&self) -> f64 {
        self.min_separation_deg
    }

    /// How to move from `from` to `to` (tick vectors, config order) without the light and camera
    /// ever closer than `min_separation_deg` (less [`PATH_TOLERANCE_DEG`]; from a start closer
    /// than that, such as the rest position, never closer than the start) on the way: the direct
    /// move when it is clear, else the fastest clear split into legs — single axes in every
    /// order, one group of axes then the rest, one axis out of the way (an arm at the normal, a
    /// turntable a quarter turn round) while the rest move, or by way of one out-of-the-way
    /// configuration. `Unreachable::Path` when none is clear (e.g. a rig without a turntable
    /// asked to move one arm over the other).
    ///
    /// Both ends must be reachable poses (they are judged exactly by `to_ticks`); the motion
    /// model is the controller's (`motion`), so the bound holds for axes that follow their
    /// profile.
    ///
    /// Where no route to `to` is clear, a route to the same pose with a turntable one turn
    /// round (within its soft limits) is taken instead, the fastest of those that are clear:
    /// a camera that would cross the light's plane on the short way comes round the other
    /// side. The route ends at `legs.last()`, which callers take as the axes' new position.
    pub fn route(
        &self,
        motion: &MotionModel,
        from: &[i32],
        to: &[i32],
    ) -> Result<Route, Unreachable> {
        let err = match self.route_exact(motion, from, to) {
            Ok(r) => return Ok(r),
            Err(e) => e,
        };
        let mut best: Option<(f64, Route)> = None;
        for alternative in self.turns_round(to) {
            if let Ok(r) = self.route_exact(motion, from, &alternative) {
                let t = r.move_time(motion, from).total().as_secs_f64();
                if best.as_ref().is_none_or(|(b, _)| t < *b) {
                    best = Some((t, r));
                }
            }
        }
        best.map(|(_, r)| r).ok_or(err)
    }

    /// `to` with one azimuth axis a whole turn round, each way, where its soft limits allow.
    fn turns_round(&self, to: &[i32]) -> Vec<Vec<i32>> {
        let mut out = Vec::new();
        for (j, a) in self.axes.iter().enumerate() {
            if !a.coordinate.is_azimuth() {
                continue;
            }
            let angle = self.tick_to_angle(j, to[j]);
            for turn in [360.0, -360.0] {
                let t = angle + turn;
                if t >= a.soft_min_deg - ANGLE_EPS_DEG && t <= a.soft_max_deg + ANGLE_EPS_DEG {
                    let mut v = to.to_vec();
                    v[j] = self.angle_to_tick(j, t.clamp(a.soft_min_deg, a.soft_max_deg));
                    out.push(v);
                }
            }
        }
        out
    }

    fn route_exact(
        &self,
        motion: &MotionModel,
        from: &[i32],
        to: &[i32],
    ) -> Result<Route, Unreachable> {
        if from == to {
            let closest_deg = separation_deg(&self.to_pose(from));
            return Ok(Route { legs: vec![to.to_vec()], closest_deg });
        }
        // A move that starts closer than the minimum (the rest position has both arms at the
        // normal, 0° apart) must not get closer than it starts.
        let start = separation_deg(&self.to_pose(from));
        let floor = self.min_separation_deg.min(start) - PATH_TOLERANCE_DEG - ANGLE_EPS_DEG;
        let direct = match self.leg_clearance(motion, from, to, floor) {
            Ok(closest_deg) => return Ok(Route { legs: vec![to.to_vec()], closest_deg }),
            Err(closest) => closest,
        };
        let mut candidates = split_legs(from, to);
        // Arms that would sweep through each other (trading places in the plane, one passing
        // over the other): take one out of the way first — an arm parked at the normal, or a
        // turntable a quarter turn round — move the rest (split as above), then bring it to its
        // target.
        for j in 0..self.axes.len() {
            let angle = self.tick_to_angle(j, from[j]);
            let aside: &[f64] = if self.axes[j].coordinate.is_azimuth() {
                &[angle + 90.0, angle - 90.0]
            } else {
                &[0.0]
            };
            for &a in aside {
                let mut parked = from.to_vec();
                parked[j] = self.angle_to_tick(j, a);
                let mut rest = to.to_vec();
                rest[j] = parked[j];
                if parked == from || rest == to || parked == rest {
                    continue;
                }
                for middle in split_legs(&parked, &rest) {
                    let mut legs = vec![parked.clone()];
                    legs.extend(middle);
                    legs.push(to.to_vec());
                    candidates.push(legs);
                }
            }
        }
        // Failing those, by way of one out-of-the-way configuration, of the start or of the
        // target: an arm at the normal or lifted to either side by twice the minimum, with or
        // without a turntable a quarter turn round (a light arm sweeping over the camera parked
        // at the normal; a camera that must rise to a pose near the light from the normal,
        // because coming down to it would pass the light closer than it ends).
        let lift = 2.0 * self.min_separation_deg;
        let arms: Vec<usize> =
            (0..self.axes.len()).filter(|&j| !self.axes[j].coordinate.is_azimuth()).collect();
        let tables: Vec<usize> =
            (0..self.axes.len()).filter(|&j| self.axes[j].coordinate.is_azimuth()).collect();
        let mut vias = Vec::new();
        for base in [from, to] {
            for &j in &arms {
                for a in [0.0, lift, -lift] {
                    let mut via = base.to_vec();
                    via[j] = self.angle_to_tick(j, a);
                    vias.push(via.clone());
                    for &z in &tables {
                        let angle = self.tick_to_angle(z, base[z]);
                        for turn in [90.0, -90.0] {
                            let mut v = via.clone();
                            v[z] = self.angle_to_tick(z, angle + turn);
                            vias.push(v);
                        }
                    }
                }
            }
        }
        vias.retain(|v| v.as_slice() != from && v.as_slice() != to);
        vias.sort();
        vias.dedup();
        for via in &vias {
            for first in split_legs(from, via) {
                for second in split_legs(via, to) {
                    let mut legs = first.clone();
                    legs.extend(second);
                    candidates.push(legs);
                }
            }
        }
        // The fastest first; the first clear one is the route.
        let time = |legs: &[Vec<i32>]| {
            let r = Route { legs: legs.to_vec(), closest_deg: 0.0 };
            r.move_time(motion, from).total().as_secs_f64()
        };
        let mut timed: Vec<(f64, Vec<Vec<i32>>)> =
            candidates.into_iter().map(|legs| (time(&legs), legs)).collect();
        timed.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, legs) in timed {
            let mut closest = f64::INFINITY;
            let mut start = from;
            let clear = legs.iter().all(|leg| {
                let c = self.leg_clearance(motion, start, leg, floor);
                start = leg;
                c.map(|c| closest = closest.min(c)).is_ok()
            });
            if clear {
                return Ok(Route { legs, closest_deg: closest });
            }
        }
        Err(Unreachable::Path { closest_deg: direct, min_deg: self.min_separation_deg })
    }

    /// The light–camera angle along one simultaneous move `a` → `b`: `Ok(bound)`, a lower
    /// bound of it that is at least `floor`, or `Err(angle)` with an angle below `floor` found on
    /// the way (or the bound where bisection gave up).
    ///
    /// The bound: over a piece of the move where the arm axes (θ and φ of light and camera;
    /// a sample turntable turns both directions alike and changes no angle between them)
    /// change by C = Σ |Δangle| in total, each direction moves by at most its axes' share of C
    /// (a θ step of δ moves it δ along a great circle, a φ step δ·sin θ ≤ δ), so the angle
    /// between them stays above (s₀ + s₁ − C)/2, with s₀, s₁ the angles at the piece's ends.
    /// Pieces whose bound is under `floor` are halved (in time) until it is not.
    fn leg_clearance(
        &self,
        motion: &MotionModel,
        a: &[i32],
        b: &[i32],
        floor: f64,
    ) -> Result<f64, f64> {
        let n = self.axes.len();
        let from: Vec<f64> = (0..n).map(|i| self.tick_to_angle(i, a[i])).collect();
        let to: Vec<f64> = (0..n).map(|i| self.tick_to_angle(i, b[i])).collect();
        let ticks: Vec<f64> = (0..n).map(|i| f64::from(b[i]) - f64::from(a[i])).collect();
        let duration = (0..n)
            .map(|i| motion.axes.get(i).map_or(0.0, |m| m.profile_seconds(ticks[i])))
            .fold(0.0, f64::max);
        let at = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let d = ticks[i].abs();
                    let frac = match motion.axes.get(i) {
                        Some(m) if d > 0.0 => m.travelled(d, t) / d,
                        _ => 1.0,
                    };
                    from[i] + (to[i] - from[i]) * frac
                })
                .collect()
        };
        let arm = |i: usize| self.axes[i].coordinate != Coordinate::SamplePhi;
        let change = |x: &[f64], y: &[f64]| -> f64 {
            (0..n).filter(|&i| arm(i)).map(|i| (y[i] - x[i]).abs()).sum()
        };
        let sep = |angles: &[f64]| separation_deg(&self.pose_of_angles(angles));
        // Most moves are clear on the bound of the whole move: no pieces needed.
        let (s_from, s_to) = (sep(&from), sep(&to));
        let whole = (s_from + s_to - change(&from, &to)) / 2.0;
        if s_from >= floor && s_to >= floor && whole >= floor {
            return Ok(whole.min(s_from).min(s_to));
        }
        // Pieces of about a degree of arm motion to start with; halved where needed.
        let pieces = change(&from, &to).ceil().clamp(1.0, 4096.0) as usize;
        let mut stack: Vec<(f64, f64, u32)> = (0..pieces)
            .map(|k| {
                let t0 = duration * k as f64 / pieces as f64;
                (t0, duration * (k + 1) as f64 / pieces as f64, 0)
            })
            .collect();
        let mut closest = f64::INFINITY;
        while let Some((t0, t1, depth)) = stack.pop() {
            let (x0, x1) = (at(t0), at(t1));
            let (s0, s1) = (sep(&x0), sep(&x1));
            for s in [s0, s1] {
                if s < floor {
                    return Err(s);
                }
            }
            let bound = (s0 + s1 - change(&x0, &x1)) / 2.0;
            if bound >= floor {
                closest = closest.min(bound.min(s0).min(s1));
                continue;
            }
            if depth >= MAX_DEPTH {
                return Err(bound);
            }
            let tm = 0.5 * (t0 + t1);
            stack.push((t0, tm, depth + 1));
            stack.push((tm, t1, depth + 1));
        }
        Ok(closest)
    }
}

/// Ways to split a move of the axes `moving` into legs: every order of single axes, and every
/// group of them first with the rest after.
fn splits(moving: &[usize]) -> Vec<Vec<Vec<usize>>> {
    let mut out = Vec::new();
    let mut order = moving.to_vec();
    permutations(&mut order, 0, &mut out);
    let k = moving.len();
    if k <= 16 {
        for mask in 1..(1u32 << k) - 1 {
            let (first, rest): (Vec<usize>, Vec<usize>) =
                (0..k).partition(|&j| mask & (1 << j) != 0);
            let pick = |js: Vec<usize>| js.into_iter().map(|j| moving[j]).collect::<Vec<_>>();
            let split = vec![pick(first), pick(rest)];
            if split.iter().any(|g| g.len() > 1) {
                out.push(split);
            }
        }
    }
    out
}

/// The legs of every split ([`splits`]) of the move `from` → `to`.
fn split_legs(from: &[i32], to: &[i32]) -> Vec<Vec<Vec<i32>>> {
    let moving: Vec<usize> = (0..from.len().min(to.len())).filter(|&i| from[i] != to[i]).collect();
    splits(&moving)
        .into_iter()
        .map(|groups| {
            let mut cur = from.to_vec();
            groups
                .iter()
                .map(|group| {
                    for &i in group {
                        cur[i] = to[i];
                    }
                    cur.clone()
                })
                .collect()
        })
        .collect()
}

/// Every order of `v[k..]` (Heap-style swaps), each as single-axis legs.
fn permutations(v: &mut Vec<usize>, k: usize, out: &mut Vec<Vec<Vec<usize>>>) {
    if k + 1 >= v.len() {
        out.push(v.iter().map(|&i| vec![i]).collect());
        return;
    }
    for j in k..v.len() {
        v.swap(k, j);
        permutations(v, k + 1, out);
        v.swap(k, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RigConfig;
    use crate::pose::Pose;

    fn rig() -> (Kinematics, MotionModel) {
        let c = RigConfig::default_rig();
        (Kinematics::new(&c), MotionModel::new(&c))
    }

    /// The light–camera angle along a route, sampled densely in time: the independent check.
    fn sampled_closest(k: &Kinematics, m: &MotionModel, from: &[i32], route: &Route) -> f64 {
        let mut closest = f64::INFINITY;
        let mut a = from.to_vec();
        for leg in &route.legs {
            let n = a.len();
            let d: Vec<f64> = (0..n).map(|i| f64::from(leg[i] - a[i])).collect();
            let dur = (0..n).map(|i| m.axes[i].profile_seconds(d[i])).fold(0.0, f64::max);
            for s in 0..=20_000 {
                let t = dur * f64::from(s) / 20_000.0;
                let angles: Vec<f64> = (0..n)
                    .map(|i| {
                        let (x, y) = (k.tick_to_angle(i, a[i]), k.tick_to_angle(i, leg[i]));
                        let f = if d[i] == 0.0 {
                            1.0
                        } else {
                            m.axes[i].travelled(d[i], t) / d[i].abs()
                        };
                        x + (y - x) * f
                    })
                    .collect();
                closest = closest.min(separation_deg(&k.pose_of_angles(&angles)));
            }
            a = leg.clone();
        }
        closest
    }

    /// Found by `plan::optimized_order_is_never_longer`: from the light at the normal and the
    /// camera at (43°, 90°) to the light at 29.5° and the camera at (21°, −19°), 11.6° apart.
    /// Every split of the move on the short turn of the turntable passes the light closer than
    /// 10° (the camera's meridian at −19° comes within 9.3° of it); round the other side, or by
    /// way of the target with the camera parked at the normal, it is clear.
    #[test]
    fn a_camera_that_would_cross_the_light_finds_a_clear_way() {
        let (k, m) = rig();
        let home = k.home_ticks();
        let a = k.to_ticks(&Pose::new(0.0, 0.0, 43.1387309915794, 90.47969935478221), &home);
        let a = a.unwrap();
        let b = Pose::new(29.518058396636313, 0.0, 21.121983365661187, 340.8993743788268);
        let to = k.to_ticks(&b, &a).unwrap();
        let route = k.route(&m, &a, &to).unwrap();
        let sampled = sampled_closest(&k, &m, &a, &route);
        assert!(sampled >= k.min_separation_deg() - PATH_TOLERANCE_DEG, "{route:?}: {sampled}°");
        let end = route.legs.last().unwrap();
        let reached = k.to_pose(end);
        assert!(reached.wi().angle_between(b.wi()) < 1e-3, "{reached:?}");
        assert!(reached.wo().angle_between(b.wo()) < 1e-3, "{reached:?}");
        let direct = Route { legs: vec![to.clone()], closest_deg: 0.0 };
        let sampled_direct = sampled_closest(&k, &m, &a, &direct);
        assert!(sampled_direct < k.min_separation_deg() - 0.5, "direct {sampled_direct}°");
        assert!(route.legs.len() > 1, "{route:?}");
    }

    /// Found by `plan::optimized_order_is_never_longer` in CI: the light at 26.6° and the
    /// camera at (16.9°, −20.1°), 10.6° apart, from the light on the far side and the turntable
    /// above a whole turn. The camera's meridian at −20° passes within 9.1° of the light, so a
    /// camera coming down to 16.9° along it would pass too close; it must rise to the pose from
    /// the normal, by way of the target with the camera parked there.
    #[test]
    fn a_camera_just_below_the_light_rises_to_it_from_the_normal() {
        let mut c = RigConfig::default_rig();
        c.axes[2].profile_velocity_deg_s = 85.47120842106331;
        let (k, m) = (Kinematics::new(&c), MotionModel::new(&c));
        let from = vec![-1921, 2567, 4908];
        let b = Pose::new(26.59849490857131, 0.0, 16.859386743761792, 339.9078420826353);
        let to = k.to_ticks(&b, &from).unwrap();
        let route = k.route(&m, &from, &to).unwrap();
        let sampled = sampled_closest(&k, &m, &from, &route);
        assert!(sampled >= k.min_separation_deg() - PATH_TOLERANCE_DEG, "{route:?}: {sampled}°");
        assert!(route.closest_deg <= sampled + 1e-9, "the bound is a lower bound");
        let reached = k.to_pose(route.legs.last().unwrap());
        assert!(reached.wi().angle_between(b.wi()) < 1e-3, "{reached:?}");
        assert!(reached.wo().angle_between(b.wo()) < 1e-3, "{reached:?}");
    }

    #[test]
    fn arms_trading_places_in_the_plane_go_round_each_other() {
        let (k, m) = rig();
        // In the plane, light 20° → 50° and camera 50° → 20° at once: half way both are at
        // 35°, 0° apart. Neither arm may go first either (it would end on the other).
        let (li, ci) =
            (k.axis_index(Coordinate::ThetaI).unwrap(), k.axis_index(Coordinate::ThetaO).unwrap());
        let at = |light: f64, camera: f64| {
            let mut angles = vec![0.0; k.axis_count()];
            (angles[li], angles[ci]) = (light, camera);
            k.angles_to_ticks(&angles)
        };
        let (from, to) = (at(20.0, 50.0), at(50.0, 20.0));
        let direct = Route { legs: vec![to.clone()], closest_deg: 0.0 };
        let sampled_direct = sampled_closest(&k, &m, &from, &direct);
        assert!(
            sampled_direct < 1.0,
            "the direct move passes through the light: {sampled_direct}°"
        );
        let route = k.route(&m, &from, &to).unwrap();
        let sampled = sampled_closest(&k, &m, &from, &route);
        assert!(
            sampled >= k.min_separation_deg() - PATH_TOLERANCE_DEG,
            "route {route:?}: closest {sampled}°"
        );
        assert!(route.legs.len() > 1, "{route:?}");
        assert_eq!(route.legs.last(), Some(&to));
        assert!(route.closest_deg <= sampled + 1e-9, "the bound is a lower bound");
        // Trading places at the minimum, one of them at the normal: the camera turns a quarter
        // round, then the arms move one after the other.
        let (from, to) = (at(0.0, 10.0), at(10.0, 0.0));
        let route = k.route(&m, &from, &to).unwrap();
        let sampled = sampled_closest(&k, &m, &from, &route);
        assert!(sampled >= k.min_separation_deg() - PATH_TOLERANCE_DEG, "{route:?}: {sampled}°");
        // One arm passing over the other: round it, out of the plane, on the turntable.
        let (from, to) = (at(30.0, 60.0), at(30.0, 15.0));
        let route = k.route(&m, &from, &to).unwrap();
        let sampled = sampled_closest(&k, &m, &from, &route);
        let table = k.axis_index(Coordinate::PhiO).unwrap();
        assert!(route.legs.iter().any(|leg| leg[table] != from[table]), "{route:?}");
        assert!(sampled >= k.min_separation_deg() - PATH_TOLERANCE_DEG, "{route:?}: {sampled}°");
    }

    #[test]
    fn ordinary_moves_stay_direct_and_the_bound_is_below_the_sampled_angle() {
        let (k, m) = rig();
        // From the rest position (both arms at the normal, 0° apart): allowed out.
        let home = k.home_ticks();
        let mut cur = k.to_ticks(&Pose::new(20.0, 0.0, 40.0, 0.0), &home).unwrap();
        assert_eq!(k.route(&m, &home, &cur).unwrap().legs.len(), 1);
        for p in [
            Pose::new(30.0, 0.0, 40.0, 0.0), // exactly the minimum, approached directly
            Pose::new(60.0, 0.0, 30.0, 90.0),
            Pose::new(10.0, 0.0, 70.0, 180.0),
        ] {
            let next = k.to_ticks(&p, &cur).unwrap();
            let r = k.route(&m, &cur, &next).unwrap();
            let sampled = sampled_closest(&k, &m, &cur, &r);
            assert!(r.closest_deg <= sampled + 1e-9, "{p:?}: {} > {sampled}", r.closest_deg);
            assert!(sampled >= k.min_separation_deg() - PATH_TOLERANCE_DEG, "{p:?}");
            cur = next;
        }
        assert_eq!(k.route(&m, &cur, &cur).unwrap().legs, vec![cur.clone()]);
    }

    #[test]
    fn splits_cover_every_order_and_every_group() {
        let s = splits(&[0, 1, 2]);
        // 3! single-axis orders + 6 two-leg splits with a group of two.
        assert_eq!(s.len(), 6 + 6);
        assert!(s.contains(&vec![vec![2], vec![0], vec![1]]));
        assert!(s.contains(&vec![vec![0, 2], vec![1]]));
        assert_eq!(splits(&[4]), vec![vec![vec![4]]]);
    }
}
