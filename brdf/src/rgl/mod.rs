//! The RGL-EPFL parameterization of measured BRDFs (Dupuy & Jakob 2018, "An Adaptive
//! Parameterization for Efficient Material Acquisition and Rendering"): the 2D marginal warp
//! the readers invert (`warp`, ported from Mitsuba 3), the retro-reflection NDF and projected
//! area (`ndf`) and the grid of φi and θi slices and warped nodes (`grid`). Pure geometry: the
//! `.bsdf` file itself (tensor container, fields, writer, reader) is `gonio::export::rgl`'s, and
//! the capture plan on this grid `gonio::plan::rgl`'s.

pub mod grid;
pub mod ndf;
pub mod warp;

pub use grid::{Grid, Node, PhiRange, RglResolution};
pub use warp::{Marginal2D, WarpError};
