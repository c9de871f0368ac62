//! Integration tests of `gonio-protocol`: one test binary (one link of the crate and its
//! dependencies) with a module per area; shared helpers are modules too.

mod common;

mod decoder;
mod device;
mod golden;
mod props;
mod tables;
