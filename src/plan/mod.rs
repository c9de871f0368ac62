//! Sampling plans: the `Plan` file (versioned JSON), the strategies that make poses, the
//! reachability filter with a reason per rejected pose, travel-time ordering and the rig-time
//! estimate. Executing a plan is the engine's; the rig's geometry is `kinematics`', move timing
//! `motion`'s.

pub mod adaptive;
pub mod bounds;
pub mod cost;
pub mod estimate;
pub mod forecast;
pub mod grid;
pub mod list;
mod neighbours;
pub mod order;
pub mod rgl;
pub mod rusinkiewicz;
pub mod spec;
pub mod study;
mod summary;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use estimate::{BusModel, BusTransaction, Estimate, ExposureModel, Measuring, Moves};
pub use forecast::ExposureForecast;
pub use list::isotropic_rotation;
pub use spec::{AdaptiveSpec, GridSpec, ListSpec, RglSpec, RusinkiewiczSpec, StrategySpec};
pub use summary::PlanSummary;

use crate::config::RigConfig;
use crate::kinematics::{Kinematics, Unreachable};
use crate::measure::BracketPolicy;
use crate::motion::MotionModel;
use crate::pose::Pose;
use crate::sample::Sample;
use cost::{AxisCost, CostModel, Instance};

/// Version of the plan file format this build writes and reads.
pub const PLAN_VERSION: u32 = 1;

/// What went wrong making, reading or checking a plan.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("cannot read or write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The plan file is not valid JSON or not a plan.
    #[error("{origin}:{line}:{column}: {message}")]
    Json { origin: String, line: usize, column: usize, message: String },
    /// A plan file from another format version.
    #[error("{origin}: plan format version {found} is not supported (this gonio reads version {PLAN_VERSION})")]
    Version { origin: String, found: u32 },
    /// A bad row of a pose list.
    #[error("{origin}:{line}: {message}")]
    List { origin: String, line: u64, message: String },
    /// A bad pose of a plan document (out-of-range angle, a duplicate, too many poses).
    #[error("{origin}: pose {index}: {message}")]
    Pose { origin: String, index: usize, message: String },
    /// A plan or pose-list file larger than `bounds::MAX_FILE_BYTES`.
    #[error("{}: {bytes} bytes is more than the {} a plan file may have", path.display(), bounds::MAX_FILE_BYTES)]
    TooLarge { path: PathBuf, bytes: u64 },
    /// A strategy parameter out of range.
    #[error("strategy parameter {field}: {message}")]
    BadSpec { field: String, message: String },
    /// An anisotropic strategy on a rig that cannot turn the sample or the light about the
    /// normal: all but the poses at φi ∈ {0°, 180°} would be unreachable.
    #[error("strategy {strategy}: {field} makes an anisotropic plan (φi ≠ 0), which needs an axis that turns the sample or the light about the normal (a `sample_phi` or `phi_i` axis); this rig has neither (`gonio init --axes 4` writes a four-axis rig)")]
    NeedsAzimuthAxis { strategy: &'static str, field: &'static str },
    /// A pose of a plan that the rig cannot reach (checked before anything moves).
    #[error("pose {index} ({pose:?}) is unreachable: {reason}")]
    Unreachable { index: usize, pose: Pose, reason: Unreachable },
}

/// A requested pose the rig cannot reach, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rejected {
    pub pose: Pose,
    pub reason: Unreachable,
}

/// Move time (profile + settle, seconds) of the poses in strategy order and in the optimized
/// order, each including the move from the start position.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrderReport {
    pub method: String,
    pub strategy_order_s: f64,
    pub optimized_s: f64,
}

impl OrderReport {
    /// How much shorter the optimized order's moves are than the strategy order's, %.
    pub fn shorter_pct(&self) -> f64 {
        shorter_pct(self.strategy_order_s, self.optimized_s)
    }
}

/// How much shorter `optimized_s` is than `strategy_order_s`, % (0 when the strategy order
/// costs nothing).
pub fn shorter_pct(strategy_order_s: f64, optimized_s: f64) -> f64 {
    if strategy_order_s > 0.0 {
        100.0 * (1.0 - optimized_s / strategy_order_s)
    } else {
        0.0
    }
}

/// A sampling plan: poses in the order to measure them, what was rejected and why, and the
/// estimate. JSON on disk; `Plan::load` also takes a bare JSON list of `Pose` objects
/// (`[{"theta_i_deg": 30, "phi_i_deg": 0, "theta_o_deg": 30, "phi_o_deg": 180}, …]`, every
/// field required) for hand-written plans — those are neither filtered nor ordered, so
/// `Planner::check` them. Loading refuses angles beyond ±720°, more than `bounds::MAX_POSES`
/// poses and duplicate poses (the same directions twice).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub version: u32,
    pub strategy: StrategySpec,
    /// True when requested poses were rotated about the normal to φi = 0 (isotropic material
    /// assumed; `rotated` of them changed).
    #[serde(default)]
    pub isotropic_rotation: bool,
    #[serde(default)]
    pub rotated: usize,
    pub poses: Vec<Pose>,
    #[serde(default)]
    pub rejected: Vec<Rejected>,
    #[serde(default)]
    pub order: Option<OrderReport>,
    #[serde(default)]
    pub estimate: Option<Estimate>,
}

impl Plan {
    /// A hand-written plan of `poses` as given.
    pub fn from_poses(poses: Vec<Pose>) -> Plan {
        Plan {
            version: PLAN_VERSION,
            strategy: StrategySpec::Poses,
            isotropic_rotation: false,
            rotated: 0,
            poses,
            rejected: Vec::new(),
            order: None,
            estimate: None,
        }
    }

    /// Read a plan file: a plan document, or a bare JSON list of poses.
    pub fn load(path: impl AsRef<Path>) -> Result<Plan, PlanError> {
        let path = path.as_ref();
        bounds::check_file_size(path)?;
        let text = std::fs::read_to_string(path)
            .map_err(|source| PlanError::Io { path: path.to_path_buf(), source })?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// Parse plan JSON; `origin` names it in errors.
    pub fn from_json_str(text: &str, origin: &str) -> Result<Plan, PlanError> {
        let json_err = |e: serde_json::Error| PlanError::Json {
            origin: origin.to_string(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        };
        let plan = if text.trim_start().starts_with('[') {
            Plan::from_poses(serde_json::from_str::<Vec<Pose>>(text).map_err(json_err)?)
        } else {
            #[derive(Deserialize)]
            struct VersionOnly {
                version: u32,
            }
            let v: VersionOnly = serde_json::from_str::<serde_json::Value>(text)
                .and_then(serde_json::from_value)
                .map_err(json_err)?;
            if v.version != PLAN_VERSION {
                return Err(PlanError::Version { origin: origin.to_string(), found: v.version });
            }
            serde_json::from_str::<Plan>(text).map_err(json_err)?
        };
        let bad = |index: usize, message: String| PlanError::Pose {
            origin: origin.to_string(),
            index,
            message,
        };
        if plan.poses.len() > bounds::MAX_POSES {
            return Err(bad(
                bounds::MAX_POSES,
                format!(
                    "the plan has {} poses, more than the {} a plan may hold",
                    plan.poses.len(),
                    bounds::MAX_POSES
                ),
            ));
        }
        for (i, p) in plan.poses.iter().enumerate() {
            if let Some((field, _, why)) = bounds::pose_problem(p) {
                return Err(bad(i, format!("{field}: {why}")));
            }
        }
        if let Some((first, again)) = bounds::first_duplicate(&plan.poses) {
            return Err(bad(again, format!("measures the same directions as pose {first}")));
        }
        Ok(plan)
    }

    /// Write the plan as pretty JSON.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), PlanError> {
        let path = path.as_ref();
        let text = self.to_json();
        std::fs::write(path, text)
            .map_err(|source| PlanError::Io { path: path.to_path_buf(), source })
    }

    /// The plan as pretty JSON.
    pub fn to_json(&self) -> String {
        // ok: a Plan holds only strings, finite numbers and enums; serialization cannot fail.
        serde_json::to_string_pretty(self).expect("plan serializes")
    }

    /// Rejected poses counted per rule (`grazing`, `separation`, …), in a fixed order.
    pub fn rejected_by_rule(&self) -> Vec<(&'static str, usize)> {
        let rules =
            ["grazing", "separation", "axis_limit", "no_axis", "not_finite", "out_of_range"];
        rules
            .iter()
            .map(|r| (*r, self.rejected.iter().filter(|x| x.reason.rule() == *r).count()))
            .filter(|(_, n)| *n > 0)
            .collect()
    }

    /// A human-readable summary (poses, rejected by reason, order, estimate, lower bound).
    pub fn summary(&self) -> PlanSummary<'_> {
        PlanSummary(self)
    }
}

/// Moves of a pose sequence as the rig will make them.
#[derive(Clone, Debug, PartialEq)]
pub struct Travel {
    /// Moves that changed some axis.
    pub moves: usize,
    /// Σ slowest-axis profile time, seconds.
    pub travel_s: f64,
    /// Σ settle time, seconds.
    pub settle_s: f64,
    /// Where the axes end.
    pub end_ticks: Vec<i32>,
}

impl Travel {
    /// Travel plus settle.
    pub fn total_s(&self) -> f64 {
        self.travel_s + self.settle_s
    }
}

/// Makes plans for one rig.
#[derive(Clone, Debug)]
pub struct Planner {
    pub config: RigConfig,
    pub kinematics: Kinematics,
    pub motion: MotionModel,
    /// The exposure model when there is no forecast (and the frame costs either way).
    pub exposure: ExposureModel,
    /// The bracket forecast for this rig's camera and expected sample, when it can be made.
    pub forecast: Option<ExposureForecast>,
    /// Why exposures are assumed rather than forecast (empty with a forecast).
    pub assumed_because: String,
    pub bus: BusModel,
}

impl Planner {
    /// A planner for `config`: the rig's bus model, and the bracket forecast of the engine's
    /// policy (`BracketPolicy::default()`) where the camera is known, else the assumed model.
    pub fn new(config: &RigConfig) -> Planner {
        let (forecast, assumed_because) =
            match ExposureForecast::for_rig(config, &BracketPolicy::default()) {
                Ok(Some(f)) => (Some(f), String::new()),
                Ok(None) => (None, "the planner does not know this camera's response".into()),
                Err(e) => (None, format!("no forecast: {e}")),
            };
        Planner {
            config: config.clone(),
            kinematics: Kinematics::new(config),
            motion: MotionModel::new(config),
            exposure: ExposureModel::default(),
            forecast,
            assumed_because,
            bus: BusModel::for_rig(config),
        }
    }

    /// Drops the forecast: every pose is estimated with `self.exposure` (`why` is reported).
    pub fn assume_exposures(&mut self, why: &str) {
        self.forecast = None;
        self.assumed_because = why.to_string();
    }

    /// Generate, filter, order and estimate a plan for `spec`.
    pub fn plan(&self, spec: &StrategySpec) -> Result<Plan, PlanError> {
        self.check_anisotropy(spec)?;
        let (candidates, rotated) = self.candidates(spec)?;
        let isotropic = matches!(spec, StrategySpec::List(l) if l.isotropic);
        let mut plan = self.plan_poses(spec.clone(), candidates)?;
        plan.isotropic_rotation = isotropic;
        plan.rotated = rotated;
        if let StrategySpec::Adaptive(a) = spec {
            if plan.poses.len() > a.budget as usize {
                return Err(PlanError::BadSpec {
                    field: "budget".into(),
                    message: format!(
                        "the coarse grid has {} reachable poses, more than the budget {}",
                        plan.poses.len(),
                        a.budget
                    ),
                });
            }
        }
        Ok(plan)
    }

    /// An anisotropic `spec` needs a rig that can set φi: a sample turntable or a light azimuth.
    pub fn check_anisotropy(&self, spec: &StrategySpec) -> Result<(), PlanError> {
        use crate::config::Coordinate;
        let can_turn = [Coordinate::SamplePhi, Coordinate::PhiI]
            .iter()
            .any(|&c| self.kinematics.axis_index(c).is_some());
        if !spec.anisotropic() || can_turn {
            return Ok(());
        }
        let field = match spec {
            StrategySpec::Rusinkiewicz(_) => "phi_h_bins",
            _ => "phi_i_step_deg",
        };
        Err(PlanError::NeedsAzimuthAxis { strategy: spec.name(), field })
    }

    /// The strategy's requested poses in strategy order, and how many were rotated to φi = 0.
    pub fn candidates(&self, spec: &StrategySpec) -> Result<(Vec<Pose>, usize), PlanError> {
        let max_theta = self.config.max_theta_deg;
        Ok(match spec {
            StrategySpec::Grid(g) => (grid::poses(g, max_theta)?, 0),
            StrategySpec::Adaptive(a) => {
                adaptive::check(a)?;
                (grid::poses(&a.coarse, max_theta)?, 0)
            }
            StrategySpec::Rusinkiewicz(r) => {
                (rusinkiewicz::poses(r)?.into_iter().map(|(_, p)| p).collect(), 0)
            }
            StrategySpec::List(l) => list::candidates(l)?,
            StrategySpec::Rgl(r) => (rgl::poses(r)?, 0),
            StrategySpec::Poses => (Vec::new(), 0),
        })
    }

    /// Filter `candidates` (strategy order) for reachability, order them and estimate.
    pub fn plan_poses(
        &self,
        strategy: StrategySpec,
        candidates: Vec<Pose>,
    ) -> Result<Plan, PlanError> {
        let mut poses = Vec::with_capacity(candidates.len());
        let mut rejected = Vec::new();
        for pose in candidates {
            match self.kinematics.check(&pose) {
                Ok(()) => poses.push(pose),
                Err(reason) => rejected.push(Rejected { pose, reason }),
            }
        }
        let start = self.kinematics.home_ticks();
        let (ordered, report) = self.order(&poses, &start)?;
        let estimate = self.estimate(&ordered, &start)?;
        Ok(Plan {
            version: PLAN_VERSION,
            strategy,
            isotropic_rotation: false,
            rotated: 0,
            poses: ordered,
            rejected,
            order: Some(report),
            estimate: Some(estimate),
        })
    }

    /// The moves of visiting `poses` in order from `start_ticks`, exactly as `to_ticks` will
    /// command them (short way round, azimuths that do not matter left alone) and the mover
    /// will split them (`kinematics::path::route`: a move that would pass too close to the
    /// light goes in legs, each counted as a move).
    pub fn travel(&self, poses: &[Pose], start_ticks: &[i32]) -> Result<Travel, PlanError> {
        let mut cur = start_ticks.to_vec();
        let (mut moves, mut travel_s, mut settle_s) = (0, 0.0, 0.0);
        for (index, pose) in poses.iter().enumerate() {
            let next = self
                .kinematics
                .to_ticks(pose, &cur)
                .map_err(|reason| PlanError::Unreachable { index, pose: *pose, reason })?;
            let route = self
                .kinematics
                .route(&self.motion, &cur, &next)
                .map_err(|reason| PlanError::Unreachable { index, pose: *pose, reason })?;
            let m = route.move_time(&self.motion, &cur);
            if next != cur {
                moves += route.legs.len();
            }
            travel_s += m.travel.as_secs_f64();
            settle_s += m.settle.as_secs_f64();
            cur = route.legs.last().cloned().unwrap_or(next);
        }
        Ok(Travel { moves, travel_s, settle_s, end_ticks: cur })
    }

    /// Every pose of `plan` is reachable on this rig; else the first that is not.
    pub fn check(&self, plan: &Plan) -> Result<(), PlanError> {
        for (index, pose) in plan.poses.iter().enumerate() {
            self.kinematics.check(pose).map_err(|reason| PlanError::Unreachable {
                index,
                pose: *pose,
                reason,
            })?;
        }
        Ok(())
    }

    /// The move-cost model the ordering uses: each axis's profile and settle; azimuth axes whose
    /// soft limits span a full turn or more measure distance the short way round.
    pub fn cost_model(&self) -> CostModel {
        CostModel {
            axes: self
                .config
                .axes
                .iter()
                .zip(&self.motion.axes)
                .map(|(a, m)| AxisCost {
                    motion: m.clone(),
                    settle_s: m.settle.as_secs_f64(),
                    period_ticks: (a.coordinate.is_azimuth()
                        && a.soft_max_deg - a.soft_min_deg >= 360.0)
                        .then_some(360.0 * a.ticks_per_deg),
                })
                .collect(),
        }
    }

    /// The ordering problem of visiting `poses` from `start_ticks`: node 0 is the start.
    fn instance<'a>(
        &self,
        cost: &'a CostModel,
        poses: &[Pose],
        start_ticks: &[i32],
    ) -> Result<Instance<'a>, PlanError> {
        let dims = self.kinematics.axis_count();
        let mut coords = Vec::with_capacity((poses.len() + 1) * dims);
        coords.extend(start_ticks.iter().map(|&t| t as f64));
        for (index, pose) in poses.iter().enumerate() {
            let t = self
                .kinematics
                .to_ticks(pose, start_ticks)
                .map_err(|reason| PlanError::Unreachable { index, pose: *pose, reason })?;
            coords.extend(t.iter().map(|&t| t as f64));
        }
        Ok(Instance::new(cost, coords, dims))
    }

    /// A lower bound (seconds, in the ordering's cost model) on the move time of any order of
    /// `poses` from `start_ticks`: Σ over poses of the cheapest move into each.
    pub fn order_bound(&self, poses: &[Pose], start_ticks: &[i32]) -> Result<f64, PlanError> {
        let cost = self.cost_model();
        Ok(order::entry_bound(&self.instance(&cost, poses, start_ticks)?))
    }

    /// `poses` (reachable) in a short visiting order from `start_ticks`, with the strategy-order
    /// and optimized move times. The optimized order is kept only if it is not longer.
    pub fn order(
        &self,
        poses: &[Pose],
        start_ticks: &[i32],
    ) -> Result<(Vec<Pose>, OrderReport), PlanError> {
        let cost = self.cost_model();
        let path = order::optimize(&self.instance(&cost, poses, start_ticks)?);
        let optimized: Vec<Pose> = path.iter().skip(1).map(|&i| poses[i - 1]).collect();
        let strategy_s = self.travel(poses, start_ticks)?.total_s();
        let optimized_s = self.travel(&optimized, start_ticks)?.total_s();
        let method = "nearest neighbour + 2-opt + Or-opt (10 neighbours)".to_string();
        Ok(if optimized_s <= strategy_s {
            (optimized, OrderReport { method, strategy_order_s: strategy_s, optimized_s })
        } else {
            (
                poses.to_vec(),
                OrderReport {
                    method: "strategy order (optimizer found nothing shorter)".into(),
                    strategy_order_s: strategy_s,
                    optimized_s: strategy_s,
                },
            )
        })
    }

    /// The next pass of an adaptive plan: up to `remaining_budget` new reachable poses where the
    /// `measured` values change fastest, ordered from the last measured pose. Empty when
    /// `spec` is not adaptive, the budget is spent or nothing is left to refine.
    pub fn next_pass(
        &self,
        spec: &StrategySpec,
        measured: &[Sample],
        remaining_budget: usize,
    ) -> Vec<Pose> {
        self.next_pass_by(spec, measured, remaining_budget, adaptive::Search::Indexed)
    }

    /// [`Planner::next_pass`] with the refinement's neighbour search `search` (the same poses
    /// either way; `adaptive::Search`).
    pub fn next_pass_by(
        &self,
        spec: &StrategySpec,
        measured: &[Sample],
        remaining_budget: usize,
        search: adaptive::Search,
    ) -> Vec<Pose> {
        let StrategySpec::Adaptive(a) = spec else { return Vec::new() };
        let coarse = grid::poses(&a.coarse, self.config.max_theta_deg)
            .map(|c| c.iter().filter(|p| self.kinematics.check(p).is_ok()).count())
            .unwrap_or(0);
        let count = adaptive::pass_size(a, coarse).min(remaining_budget);
        let anisotropic = a.coarse.anisotropic();
        let fresh = adaptive::refine_by(search, measured, count, &self.kinematics, anisotropic);
        let start = measured
            .last()
            .and_then(|s| self.kinematics.to_ticks(&s.measured, &self.kinematics.home_ticks()).ok())
            .unwrap_or_else(|| self.kinematics.home_ticks());
        match self.order(&fresh, &start) {
            Ok((ordered, _)) => ordered,
            Err(_) => fresh,
        }
    }
}
