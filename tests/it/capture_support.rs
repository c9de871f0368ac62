//! The integration tests' one capture on the in-process simulator under tokio's paused clock:
//! a plan of a rig config (its simulator's spec changed first if asked) into a run file, run to
//! completion and checked completed. Not the captures that drive faults, stops, stored
//! calibrations or read the event stream: those tests keep their own loops.

use std::path::{Path, PathBuf};

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, JobControl, Summary};
use gonio::plan::Plan;
use gonio::store::Durability;

/// A change to the simulator's spec before it starts.
type SpecChange<'a> = Box<dyn FnOnce(&mut gonio_sim::RigSpec) + 'a>;

/// One capture of `plan` on a fresh simulated rig of `config` into `out` (not resumed),
/// labelled `config.sim.material` unless [`Capture::label`] says otherwise.
pub struct Capture<'a> {
    config: &'a RigConfig,
    plan: &'a Plan,
    out: PathBuf,
    label: String,
    spec: Option<SpecChange<'a>>,
    durability: Durability,
}

/// What a completed capture gives: its summary and the simulator it ran on (ground truth).
pub struct Completed {
    pub summary: Summary,
    pub sim: gonio_sim::SimRig,
}

impl<'a> Capture<'a> {
    pub fn new(config: &'a RigConfig, plan: &'a Plan, out: &Path) -> Self {
        let label = config.sim.material.clone();
        let durability = Durability::default();
        Self { config, plan, out: out.to_path_buf(), label, spec: None, durability }
    }

    /// The run file's durability (the job's; `PowerLoss` unless given).
    pub fn durability(mut self, durability: Durability) -> Self {
        self.durability = durability;
        self
    }

    /// The run's material label.
    pub fn label(mut self, label: &str) -> Self {
        self.label = label.into();
        self
    }

    /// Changes the simulator's spec (`gonio::sim_spec::sim_spec` of the config) before it
    /// starts, e.g. its sensor.
    pub fn sim(mut self, change: impl FnOnce(&mut gonio_sim::RigSpec) + 'a) -> Self {
        self.spec = Some(Box::new(change));
        self
    }

    /// Runs the capture on the current (paused) runtime; panics unless it completed every
    /// pose of the plan.
    pub async fn run(self) -> Completed {
        let mut spec = gonio::sim_spec::sim_spec(self.config).unwrap();
        if let Some(change) = self.spec {
            change(&mut spec);
        }
        let sim = gonio_sim::SimRig::start(spec).unwrap();
        let mut rig = gonio::rig::Rig::with_sim(self.config, sim.clone(), 1.0).unwrap();
        let job = CaptureJob {
            plan: self.plan.clone(),
            out: self.out,
            label: self.label,
            resume: false,
            durability: self.durability,
        };
        let (tx, _) = tokio::sync::broadcast::channel(16);
        let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
        assert_eq!(
            (summary.outcome.as_str(), summary.done),
            ("completed", self.plan.poses.len()),
            "{summary:?}"
        );
        Completed { summary, sim }
    }

    /// As [`Capture::run`], on a paused current-thread runtime of its own.
    pub fn run_paused(self) -> Completed {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()
            .unwrap();
        rt.block_on(self.run())
    }
}
