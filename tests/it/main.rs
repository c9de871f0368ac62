//! Integration tests of `gonio`: one test binary (one link of the crate and its
//! dependencies) with a module per area; shared helpers are modules too.

mod daemon_support;
mod sim_process;

mod aniso;
mod bus_client;
mod calibration;
mod camera_command;
mod capture_bad_input;
mod capture_crash;
mod capture_e2e;
mod capture_faults;
mod cells;
mod chart;
mod config;
mod daemon_api;
mod daemon_estop;
mod daemon_limits;
mod daemon_load;
mod daemon_restart;
mod dashboard;
mod drift;
mod export;
mod fit;
mod fit_coverage;
mod fit_roundtrip;
mod formats;
mod hardware_path;
mod kinematics;
mod layers;
mod measure;
mod operator;
mod plan;
mod plan_adaptive_capture;
mod plan_estimate;
mod plan_four_axes;
mod readout;
mod safety_bounds;
mod safety_errors;
mod safety_resume;
mod safety_separation;
mod sdk_conformance;
mod store;
mod tradeoff;
mod uncertainty;
