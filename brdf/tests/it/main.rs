//! Integration tests of `gonio-brdf`: one test binary (one link of the crate and its
//! dependencies) with a module per area; shared helpers are modules too.

mod aniso;
mod batch;
mod coords;
mod material;
mod merl;
mod oracles;
mod patch;
mod stability;
mod sum;
mod terms;
