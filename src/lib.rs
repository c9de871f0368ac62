//! gonio: the controller library — config, bus client, kinematics, camera, measurement,
//! planner, capture engine, run store, daemon, export, fit and charts. `src/main.rs` is a thin
//! CLI over it; docs/architecture.md maps the modules.

pub mod accuracy;
pub mod bus;
pub mod camera;
pub mod chart;
pub mod client;
pub mod config;
pub mod control;
pub mod daemon;
pub mod engine;
pub mod export;
pub mod fit;
pub mod kinematics;
pub mod measure;
pub mod motion;
pub mod operator;
pub mod plan;
pub mod pose;
pub mod rig;
pub mod sample;
pub mod sim_spec;
pub mod store;
pub mod timefmt;
pub mod tradeoff;
