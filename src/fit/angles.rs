//! Angle errors in the fit (issue 15): each axis's error about its reading as the run's config
//! states it (`measure::budget::axis_errors_deg`), carried through the slope of the model being
//! fitted — not the patch's measured slope — and, where several samples share one error, as a
//! nuisance offset with its prior. An axis's tick and repeatability error is drawn on each of
//! its moves and kept while it stays (samples in a row with its coordinate unchanged); its
//! backlash is one offset per approach direction. Owns the grouping and the slopes; the re-fit
//! is `solve`'s, the residuals `problem`'s.

use crate::config::{Coordinate, RigConfig};
use crate::measure::budget::{axis_errors_deg, shifted, AxisErrors};
use crate::pose::Pose;
use crate::sample::Sample;
use gonio_brdf::Brdf;

/// Step of the central difference of the model along a coordinate, degrees.
const SLOPE_STEP_DEG: f64 = 1e-3;

/// The run's axes' errors (`FitOptions::angles`), from its config.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AngleErrors {
    pub axes: Vec<AxisErrors>,
}

impl AngleErrors {
    /// The axes of `config` that have an error (`None`: every axis exact).
    pub fn from_config(config: &RigConfig) -> Option<Self> {
        let axes: Vec<AxisErrors> = axis_errors_deg(config)
            .into_iter()
            .filter(|a| a.coordinate != Coordinate::SamplePhi)
            .filter(|a| a.random_deg > 0.0 || a.backlash_half_deg > 0.0)
            .collect();
        (!axes.is_empty()).then_some(AngleErrors { axes })
    }

    /// The terms of the observations drawn from `samples` (`source[i]`: the sample of
    /// observation i). `None` when a sample's budget is unknown (a run file from before it):
    /// its σ then holds an angle part already, and the fit keeps it as it is.
    pub fn terms(&self, samples: &[Sample], source: &[usize]) -> Option<AngleTerms> {
        if source.iter().any(|&s| !samples[s].budget.is_known()) {
            return None;
        }
        // The visits in the order the rig made them (cells of one pose share one visit).
        let mut visits: Vec<(f64, u32, Pose)> =
            samples.iter().map(|s| (s.rig_time_s, s.plan_index, s.nominal)).collect();
        visits.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        visits.dedup_by_key(|v| v.1);
        let mut axes = Vec::with_capacity(self.axes.len());
        for a in &self.axes {
            // Per plan index: its stay and the direction of the move that began it.
            let mut of_index = std::collections::HashMap::new();
            let (mut stay, mut last, mut dir) = (0usize, None::<f64>, Direction::Unknown);
            for (_, index, pose) in &visits {
                let q = coordinate(pose, a.coordinate);
                if let Some(prev) = last {
                    if (q - prev).abs() > 1e-9 {
                        stay += 1;
                        dir = if q > prev { Direction::Up } else { Direction::Down };
                    }
                }
                last = Some(q);
                of_index.insert(*index, (stay, dir));
            }
            let per_obs: Vec<(usize, Direction)> = source
                .iter()
                .map(|&s| of_index.get(&samples[s].plan_index).copied().unwrap_or((0, dir)))
                .collect();
            axes.push(AxisTerms { errors: *a, per_obs });
        }
        Some(AngleTerms {
            axes,
            pose: source.iter().map(|&s| samples[s].measured).collect(),
            sigma_other: source.iter().map(|&s| other_sigma(&samples[s])).collect(),
        })
    }
}

/// The angle errors of the run in `store`, from its stored config (`None`: no config, or
/// every axis exact). The error names the run.
pub fn run_angles(store: &crate::store::RunStore) -> Result<Option<AngleErrors>, String> {
    let info = store.info().map_err(|e| format!("{}: {e}", store.path().display()))?;
    if info.config_toml.trim().is_empty() {
        return Ok(None);
    }
    let origin = format!("{} (stored config)", store.path().display());
    let config = RigConfig::from_toml_str(&info.config_toml, &origin).map_err(|e| e.to_string())?;
    Ok(AngleErrors::from_config(&config))
}

/// The value of coordinate `c` of `pose`, degrees (the light arm's θi signed: negative on the
/// far side, φi = 180°).
fn coordinate(pose: &Pose, c: Coordinate) -> f64 {
    match c {
        Coordinate::ThetaI if pose.phi_i_deg.to_radians().cos() < 0.0 => -pose.theta_i_deg,
        Coordinate::ThetaI => pose.theta_i_deg,
        Coordinate::PhiI => pose.phi_i_deg,
        Coordinate::ThetaO => pose.theta_o_deg,
        Coordinate::PhiO => pose.phi_o_deg,
        Coordinate::SamplePhi => 0.0,
    }
}

/// A sample's σ without its angle parts: noise, dark, patch and drift in quadrature.
fn other_sigma(s: &Sample) -> [f64; 3] {
    let b = &s.budget;
    std::array::from_fn(|c| {
        [b.noise, b.dark, b.patch, b.drift]
            .iter()
            .flatten()
            .map(|p| p[c] * p[c])
            .sum::<f64>()
            .sqrt()
    })
}

/// The direction of the move that began a stay.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Direction {
    /// The first stay of the run (the move before it is not among the samples).
    Unknown,
    Up,
    Down,
}

/// One axis's grouping of the observations.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisTerms {
    pub errors: AxisErrors,
    /// Per observation: its stay (samples in a row with this coordinate unchanged) and the
    /// direction of the move that began it.
    pub per_obs: Vec<(usize, Direction)>,
}

/// What the fit needs to carry the angle errors, per observation (`Observations::angles`).
#[derive(Clone, Debug, PartialEq)]
pub struct AngleTerms {
    pub axes: Vec<AxisTerms>,
    /// The measured pose of each observation.
    pub pose: Vec<Pose>,
    /// Each observation's σ without its angle parts, 1/sr.
    pub sigma_other: Vec<[f64; 3]>,
}

/// The angle errors at one model: each observation's σ (the other parts and, where its stay is
/// its own, the random part through the model's slope), and the shared offsets.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Offsets {
    pub sigma: Vec<[f64; 3]>,
    /// Per observation: (offset index, ∂value/∂z per channel, 1/sr), z = offset / its prior σ.
    pub entries: Vec<Vec<(usize, [f64; 3])>>,
    /// What each offset is ("theta_o stay 4", "phi_o backlash up").
    pub names: Vec<String>,
}

impl Offsets {
    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The value shift of observation `i` at offsets `z`, per channel, 1/sr.
    pub fn shift(&self, i: usize, z: &[f64]) -> [f64; 3] {
        let mut s = [0.0; 3];
        for (j, a) in &self.entries[i] {
            for c in 0..3 {
                s[c] += a[c] * z[*j];
            }
        }
        s
    }
}

impl AngleTerms {
    /// The slope of the measured value along each axis at observation `i` for `model`, per
    /// radian per channel: d/dq [f(pose + q) · cos θi(pose + q) / cos θi(pose)] — the value is
    /// divided by the cosine at the read angle (`Calibration::brdf`), the light falls at the
    /// true one.
    fn slopes(&self, i: usize, model: &dyn Brdf) -> Vec<[f64; 3]> {
        let pose = &self.pose[i];
        let cos = pose.wi().z;
        let value = |p: Pose| model.eval(p.wi(), p.wo()).map(|f| f * p.wi().z / cos);
        let k = 1.0 / (2.0 * SLOPE_STEP_DEG).to_radians();
        self.axes
            .iter()
            .map(|a| {
                let c = a.errors.coordinate;
                let plus = value(shifted(pose, c, SLOPE_STEP_DEG));
                let minus = value(shifted(pose, c, -SLOPE_STEP_DEG));
                std::array::from_fn(|ch| {
                    let d = (plus[ch] - minus[ch]) * k;
                    if d.is_finite() {
                        d
                    } else {
                        0.0
                    }
                })
            })
            .collect()
    }

    /// The σ and offsets at `model` (e.g. the optimum of a fit with the samples' own σ);
    /// `fallback`: each observation's σ as fitted so far, taken where the other parts are 0.
    pub fn offsets(&self, model: &dyn Brdf, fallback: &[[f64; 3]]) -> Offsets {
        let n = self.pose.len();
        let slopes: Vec<Vec<[f64; 3]>> = (0..n).map(|i| self.slopes(i, model)).collect();
        let sigma = self
            .sigma_other
            .iter()
            .zip(fallback)
            .map(|(s, f)| std::array::from_fn(|c| if s[c] > 0.0 { s[c] } else { f[c] }))
            .collect();
        let mut out = Offsets { sigma, entries: vec![Vec::new(); n], names: Vec::new() };
        for (k, a) in self.axes.iter().enumerate() {
            let name = format!("{:?}", a.errors.coordinate).to_lowercase();
            let random = a.errors.random_deg.to_radians();
            let half = a.errors.backlash_half_deg.to_radians();
            let mut stay_size = std::collections::HashMap::new();
            for (stay, _) in &a.per_obs {
                *stay_size.entry(*stay).or_insert(0usize) += 1;
            }
            let mut stay_index = std::collections::HashMap::new();
            let mut dir_index = std::collections::HashMap::new();
            for (i, (&(stay, dir), slope)) in a.per_obs.iter().zip(&slopes).enumerate() {
                let d = slope[k];
                if random > 0.0 {
                    if stay_size[&stay] == 1 {
                        // Its own draw: independent, in the observation's σ.
                        let s = &mut out.sigma[i];
                        *s = std::array::from_fn(|c| s[c].hypot(d[c] * random));
                    } else {
                        let j = *stay_index.entry(stay).or_insert_with(|| {
                            out.names.push(format!("{name} stay {stay}"));
                            out.names.len() - 1
                        });
                        out.entries[i].push((j, d.map(|d| d * random)));
                    }
                }
                if half > 0.0 {
                    let j = *dir_index.entry(dir).or_insert_with(|| {
                        out.names.push(format!("{name} backlash {dir:?}").to_lowercase());
                        out.names.len() - 1
                    });
                    out.entries[i].push((j, d.map(|d| d * half)));
                }
            }
        }
        out
    }
}
