//! The command line: one file per verb, each a clap `Args` and a `run`. Thin by design —
//! every verb calls into the library modules; no logic lives here.

pub mod calibrate;
pub mod capture;
pub mod chart;
pub mod coverage;
pub mod daemon;
pub mod demo;
pub mod eval;
pub mod export;
pub mod fit;
pub mod init;
pub mod plan;
pub mod remote;
pub mod scan;
pub mod sim;
pub mod tradeoff;
