//! Integration tests of `gonio-sim`: one test binary (one link of the crate and its
//! dependencies) with a module per area; shared helpers are modules too.

mod common;

mod aniso;
mod bus;
mod camera;
mod faults;
mod pty;
mod servo;
