//! Rig kinematics: `Pose` ↔ axis angles (per configured coordinate) ↔ motor ticks, with the
//! reachability rules (grazing, light/camera separation, soft limits, missing axes) checked
//! before any Goal Position exists, and the inverse (ticks → the actual `Pose`); the way
//! between two poses, split where the direct move would pass too close (`path`).
//! Does not own move timing (`motion`) or talk to the bus.

pub mod path;

use serde::{Deserialize, Serialize};

use crate::config::{AxisMode, Coordinate, RigConfig};
use crate::pose::Pose;

/// Angles closer than this (degrees) count as equal: "φ is 0°", "θ is 0°", "on the limit".
pub const ANGLE_EPS_DEG: f64 = 1e-6;

/// Which of the two directions a rule is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Light,
    Camera,
}

impl std::fmt::Display for Direction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Direction::Light => "light",
            Direction::Camera => "camera",
        })
    }
}

/// Why a pose cannot be reached. Every variant carries the numbers that broke the rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum Unreachable {
    /// An angle of the pose is NaN or infinite.
    #[error("the pose has an angle that is not a finite number")]
    NotFinite,
    /// An angle of the pose is beyond ±720° (`pose::MAX_ABS_ANGLE_DEG`): refused
    /// rather than normalized, since such a number is a mistake, not a direction.
    #[error("{field} = {value_deg}° is outside ±{max_deg}°")]
    OutOfRange { field: String, value_deg: f64, max_deg: f64 },
    /// θ of the light or the camera is beyond `max_theta_deg` (or below the horizon).
    #[error(
        "{direction} at θ = {theta_deg:.3}° is beyond the grazing limit max_theta_deg = {max_deg}°"
    )]
    Grazing { direction: Direction, theta_deg: f64, max_deg: f64 },
    /// ωi and ωo are closer than `min_separation_deg`.
    #[error(
        "light and camera are {angle_deg:.3}° apart, closer than min_separation_deg = {min_deg}°"
    )]
    Separation { angle_deg: f64, min_deg: f64 },
    /// Every way there (the direct move, and every split into legs) passes the light and camera
    /// closer than `min_separation_deg` on the way (`path::route`).
    #[error(
        "every way there passes light and camera {closest_deg:.3}° apart on the way, closer than \
         min_separation_deg = {min_deg}°"
    )]
    Path { closest_deg: f64, min_deg: f64 },
    /// An axis would have to go outside its soft limits.
    #[error(
        "axis `{axis}` would need {value_deg:.3}°, outside its soft limits {min_deg}°…{max_deg}°"
    )]
    AxisLimit { axis: String, value_deg: f64, min_deg: f64, max_deg: f64 },
    /// The pose needs a coordinate the rig has no axis for (e.g. φi = 37° without a light or
    /// sample turntable).
    #[error("{coordinate} = {value_deg:.3}° needs an axis the rig does not have")]
    NoAxisFor { coordinate: Coordinate, value_deg: f64 },
}

impl Unreachable {
    /// The rule's name as summaries count it: `grazing`, `separation`, `axis_limit`, ….
    pub fn rule(&self) -> &'static str {
        match self {
            Unreachable::NotFinite => "not_finite",
            Unreachable::OutOfRange { .. } => "out_of_range",
            Unreachable::Grazing { .. } => "grazing",
            Unreachable::Separation { .. } => "separation",
            Unreachable::Path { .. } => "path",
            Unreachable::AxisLimit { .. } => "axis_limit",
            Unreachable::NoAxisFor { .. } => "no_axis",
        }
    }
}

/// One axis as kinematics needs it.
#[derive(Clone, Debug)]
struct AxisKin {
    name: String,
    coordinate: Coordinate,
    ticks_per_deg: f64,
    zero_ticks: i32,
    sign: f64,
    soft_min_deg: f64,
    soft_max_deg: f64,
    mode: AxisMode,
}

/// The configured rig's geometry.
///
/// An arm sets a signed polar angle in its plane; without a turntable for its azimuth the plane
/// is the rig's φ = 0 plane, so negative angles are the far side (φ = 180°). A pose whose φi is
/// neither 0° nor 180° therefore needs a `phi_i` or `sample_phi` axis; on the default rig it is
/// `NoAxisFor { phi_i }`. (For isotropic materials the planner may rotate such a pose about the
/// normal first — explicitly, see `plan::isotropic_rotation` — kinematics never does it.)
/// A sample turntable at angle s shows a rig azimuth α as the sample azimuth α − s.
#[derive(Clone, Debug)]
pub struct Kinematics {
    axes: Vec<AxisKin>,
    min_separation_deg: f64,
    max_theta_deg: f64,
}

/// `a` reduced to [0°, 360°).
pub fn wrap360(a: f64) -> f64 {
    let r = a.rem_euclid(360.0);
    if r >= 360.0 {
        0.0
    } else {
        r
    }
}

/// Angular distance of two azimuths, [0°, 180°].
fn az_distance(a: f64, b: f64) -> f64 {
    let d = wrap360(a - b);
    d.min(360.0 - d)
}

/// The pose with θ in [0°, 180°] and φ in [0°, 360°) per direction (a negative θ is the far
/// side: θ → −θ, φ → φ + 180°). The directions are unchanged.
pub fn canonical(pose: &Pose) -> Pose {
    let fold = |theta: f64, phi: f64| {
        let t = wrap360(theta);
        if t > 180.0 {
            (360.0 - t, wrap360(phi + 180.0))
        } else {
            (t, wrap360(phi))
        }
    };
    let (ti, pi) = fold(pose.theta_i_deg, pose.phi_i_deg);
    let (to, po) = fold(pose.theta_o_deg, pose.phi_o_deg);
    Pose::new(ti, pi, to, po)
}

/// The angle between ωi and ωo of `pose`, degrees (the pose should be normalized first, see
/// [`canonical`]: the trigonometry of huge angles is inexact).
pub fn separation_deg(pose: &Pose) -> f64 {
    pose.wi().dot(pose.wo()).clamp(-1.0, 1.0).acos().to_degrees()
}

/// A direction's arm angle and the azimuth its turntable must show (None = any).
type ArmSolution = (f64, Option<f64>);

impl Kinematics {
    /// The kinematics of a (validated) config; the first axis per coordinate is used.
    pub fn new(config: &RigConfig) -> Self {
        let axes = config
            .axes
            .iter()
            .map(|a| AxisKin {
                name: a.name.clone(),
                coordinate: a.coordinate,
                ticks_per_deg: a.ticks_per_deg,
                zero_ticks: a.zero_ticks,
                sign: if a.sign < 0 { -1.0 } else { 1.0 },
                soft_min_deg: a.soft_min_deg,
                soft_max_deg: a.soft_max_deg,
                mode: a.mode,
            })
            .collect();
        Kinematics {
            axes,
            min_separation_deg: config.min_separation_deg,
            max_theta_deg: config.max_theta_deg,
        }
    }

    /// Number of axes (the length of every tick vector).
    pub fn axis_count(&self) -> usize {
        self.axes.len()
    }

    /// Index of the axis setting `coordinate`.
    pub fn axis_index(&self, coordinate: Coordinate) -> Option<usize> {
        self.axes.iter().position(|a| a.coordinate == coordinate)
    }

    /// Axis name, for messages.
    pub fn axis_name(&self, axis: usize) -> &str {
        self.axes.get(axis).map_or("?", |a| a.name.as_str())
    }

    /// True when the axis sets an azimuth (periodic modulo 360°).
    pub fn is_azimuth_axis(&self, axis: usize) -> bool {
        self.axes.get(axis).is_some_and(|a| a.coordinate.is_azimuth())
    }

    /// The coordinate angle (degrees) of motor position `ticks` on `axis`.
    pub fn tick_to_angle(&self, axis: usize, ticks: i32) -> f64 {
        let a = &self.axes[axis];
        a.sign * (ticks as f64 - a.zero_ticks as f64) / a.ticks_per_deg
    }

    /// The motor position nearest to `angle_deg` on `axis`, kept inside its soft limits.
    pub fn angle_to_tick(&self, axis: usize, angle_deg: f64) -> i32 {
        let a = &self.axes[axis];
        let t = |deg: f64| a.zero_ticks as f64 + a.sign * deg * a.ticks_per_deg;
        let (t1, t2) = (t(a.soft_min_deg), t(a.soft_max_deg));
        let (lo, hi) = (t1.min(t2).ceil(), t1.max(t2).floor());
        t(angle_deg).round().clamp(lo, hi) as i32
    }

    /// Axis angles of a tick vector (config axis order).
    pub fn ticks_to_angles(&self, ticks: &[i32]) -> Vec<f64> {
        (0..self.axes.len())
            .map(|i| ticks.get(i).map_or(0.0, |&t| self.tick_to_angle(i, t)))
            .collect()
    }

    /// Tick vector of axis angles.
    pub fn angles_to_ticks(&self, angles: &[f64]) -> Vec<i32> {
        angles.iter().enumerate().map(|(i, &a)| self.angle_to_tick(i, a)).collect()
    }

    /// The rest position: every axis at angle 0, or at the soft limit nearest to 0.
    pub fn home_ticks(&self) -> Vec<i32> {
        let angles: Vec<f64> =
            self.axes.iter().map(|a| 0.0f64.clamp(a.soft_min_deg, a.soft_max_deg)).collect();
        self.angles_to_ticks(&angles)
    }

    /// Whether the pose is reachable at all (independent of where the rig is now).
    pub fn check(&self, pose: &Pose) -> Result<(), Unreachable> {
        self.to_angles(pose, &self.home_ticks()).map(|_| ())
    }

    /// Motor targets for `pose`, given where the axes are now (`current_ticks`, config order;
    /// missing entries count as home). Checks every rule and every soft limit first; an azimuth
    /// axis goes to the representative of its angle (mod 360°) nearest to where it is, within
    /// its soft limits — the short way round where the limits allow; an azimuth that does not
    /// matter (θ = 0) stays where it is.
    pub fn to_ticks(&self, pose: &Pose, current_ticks: &[i32]) -> Result<Vec<i32>, Unreachable> {
        let angles = self.to_angles(pose, current_ticks)?;
        let ticks = self.angles_to_ticks(&angles);
        for (i, (&t, a)) in ticks.iter().zip(&self.axes).enumerate() {
            let (lo, hi) = a.mode.tick_range();
            if (t as i64) < lo || (t as i64) > hi {
                return Err(Unreachable::AxisLimit {
                    axis: a.name.clone(),
                    value_deg: angles[i],
                    min_deg: a.soft_min_deg,
                    max_deg: a.soft_max_deg,
                });
            }
        }
        Ok(ticks)
    }

    /// Axis angles (degrees, config order) for `pose`; see [`Kinematics::to_ticks`].
    pub fn to_angles(&self, pose: &Pose, current_ticks: &[i32]) -> Result<Vec<f64>, Unreachable> {
        if !pose.is_finite() {
            return Err(Unreachable::NotFinite);
        }
        if let Some((field, value_deg, _)) = crate::pose::pose_problem(pose) {
            return Err(Unreachable::OutOfRange {
                field: field.to_string(),
                value_deg,
                max_deg: crate::pose::MAX_ABS_ANGLE_DEG,
            });
        }
        // Every rule is judged on the normalized pose (θ ≥ 0, φ mod 360°), the one the axes
        // will show, never on the raw numbers.
        let c = canonical(pose);
        for (direction, theta) in
            [(Direction::Light, c.theta_i_deg), (Direction::Camera, c.theta_o_deg)]
        {
            if theta > self.max_theta_deg + ANGLE_EPS_DEG {
                return Err(Unreachable::Grazing {
                    direction,
                    theta_deg: theta,
                    max_deg: self.max_theta_deg,
                });
            }
        }
        self.check_separation(&c)?;
        let current: Vec<f64> = {
            let home = self.home_ticks();
            (0..self.axes.len())
                .map(|i| self.tick_to_angle(i, current_ticks.get(i).copied().unwrap_or(home[i])))
                .collect()
        };
        let mut first_err = None;
        let mut best: Option<(f64, Vec<f64>)> = None;
        for s in self.sample_rotations(&c, &current) {
            match self.solve_with_rotation(&c, s, &current) {
                Ok(angles) => {
                    let cost =
                        angles.iter().zip(&current).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                        best = Some((cost, angles));
                    }
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        match (best, first_err) {
            (Some((_, angles)), _) => {
                // The directions the axes will really show at these angles obey the rules too.
                let reached = self.pose_of_angles(&angles);
                self.check_separation(&reached)?;
                Ok(angles)
            }
            (None, Some(e)) => Err(e),
            // ok: sample_rotations always yields at least one candidate.
            (None, None) => Err(Unreachable::NotFinite),
        }
    }

    /// ωi and ωo of `pose` at least `min_separation_deg` apart.
    fn check_separation(&self, pose: &Pose) -> Result<(), Unreachable> {
        let separation = separation_deg(pose);
        if separation < self.min_separation_deg - ANGLE_EPS_DEG {
            return Err(Unreachable::Separation {
                angle_deg: separation,
                min_deg: self.min_separation_deg,
            });
        }
        Ok(())
    }

    /// Candidate sample-turntable angles s (rig azimuth = sample azimuth + s).
    fn sample_rotations(&self, c: &Pose, current: &[f64]) -> Vec<f64> {
        let Some(si) = self.axis_index(Coordinate::SamplePhi) else {
            return vec![0.0];
        };
        let planar = |coord: Coordinate, theta: f64, phi: f64| {
            (self.axis_index(coord).is_none() && theta > ANGLE_EPS_DEG).then_some(phi)
        };
        let constraint = planar(Coordinate::PhiI, c.theta_i_deg, c.phi_i_deg)
            .or_else(|| planar(Coordinate::PhiO, c.theta_o_deg, c.phi_o_deg));
        match constraint {
            Some(phi) => vec![wrap360(-phi), wrap360(180.0 - phi)],
            None => vec![current[si]],
        }
    }

    /// Arm angle and required turntable azimuth of one direction, for sample rotation `s`.
    fn solve_arm(
        &self,
        theta: f64,
        phi: f64,
        s: f64,
        az: Coordinate,
    ) -> Result<ArmSolution, Unreachable> {
        let rig_phi = wrap360(phi + s);
        if theta <= ANGLE_EPS_DEG {
            return Ok((0.0, None));
        }
        if self.axis_index(az).is_some() {
            return Ok((theta, Some(rig_phi)));
        }
        if az_distance(rig_phi, 0.0) <= ANGLE_EPS_DEG {
            Ok((theta, None))
        } else if az_distance(rig_phi, 180.0) <= ANGLE_EPS_DEG {
            Ok((-theta, None))
        } else {
            Err(Unreachable::NoAxisFor { coordinate: az, value_deg: phi })
        }
    }

    fn solve_with_rotation(
        &self,
        c: &Pose,
        s: f64,
        current: &[f64],
    ) -> Result<Vec<f64>, Unreachable> {
        let light = self.solve_arm(c.theta_i_deg, c.phi_i_deg, s, Coordinate::PhiI)?;
        let camera = self.solve_arm(c.theta_o_deg, c.phi_o_deg, s, Coordinate::PhiO)?;
        for (coord, arm) in [(Coordinate::ThetaI, light.0), (Coordinate::ThetaO, camera.0)] {
            if self.axis_index(coord).is_none() {
                return Err(Unreachable::NoAxisFor { coordinate: coord, value_deg: arm });
            }
        }
        let mut angles = current.to_vec();
        for (i, a) in self.axes.iter().enumerate() {
            let target = match a.coordinate {
                Coordinate::ThetaI => Some(light.0),
                Coordinate::ThetaO => Some(camera.0),
                Coordinate::PhiI => light.1,
                Coordinate::PhiO => camera.1,
                Coordinate::SamplePhi => Some(s),
            };
            let Some(target) = target else { continue };
            angles[i] = if a.coordinate.is_azimuth() {
                self.nearest_representative(i, target, current[i])?
            } else if target < a.soft_min_deg - ANGLE_EPS_DEG
                || target > a.soft_max_deg + ANGLE_EPS_DEG
            {
                return Err(self.limit_error(i, target));
            } else {
                target.clamp(a.soft_min_deg, a.soft_max_deg)
            };
        }
        Ok(angles)
    }

    /// The angle ≡ `target` (mod 360°) inside the axis's soft limits nearest to `current`.
    fn nearest_representative(
        &self,
        axis: usize,
        target: f64,
        current: f64,
    ) -> Result<f64, Unreachable> {
        let a = &self.axes[axis];
        let k_min = ((a.soft_min_deg - ANGLE_EPS_DEG - target) / 360.0).ceil();
        let k_max = ((a.soft_max_deg + ANGLE_EPS_DEG - target) / 360.0).floor();
        if k_min > k_max {
            return Err(self.limit_error(axis, target));
        }
        let k = ((current - target) / 360.0).round().clamp(k_min, k_max);
        Ok((target + 360.0 * k).clamp(a.soft_min_deg, a.soft_max_deg))
    }

    fn limit_error(&self, axis: usize, value_deg: f64) -> Unreachable {
        let a = &self.axes[axis];
        Unreachable::AxisLimit {
            axis: a.name.clone(),
            value_deg,
            min_deg: a.soft_min_deg,
            max_deg: a.soft_max_deg,
        }
    }

    /// The pose the axes show at `ticks` (config order): what the engine stores as the measured
    /// angles. θ in [0°, 180°], φ in [0°, 360°).
    pub fn to_pose(&self, ticks: &[i32]) -> Pose {
        self.pose_of_angles(&self.ticks_to_angles(ticks))
    }

    /// The pose the axes show at `angles` (degrees, config order).
    pub fn pose_of_angles(&self, angles: &[f64]) -> Pose {
        let get = |coord| self.axis_index(coord).map_or(0.0, |i| angles[i]);
        let s = get(Coordinate::SamplePhi);
        let direction = |arm: f64, az: f64| {
            let (theta, rig_phi) = if arm < 0.0 { (-arm, az + 180.0) } else { (arm, az) };
            (theta, wrap360(rig_phi - s))
        };
        let (ti, pi) = direction(get(Coordinate::ThetaI), get(Coordinate::PhiI));
        let (to, po) = direction(get(Coordinate::ThetaO), get(Coordinate::PhiO));
        Pose::new(ti, pi, to, po)
    }
}
