//! gonio-brdf: the lecture's BRDF terms and models (Cook–Torrance exact, classic and Walter
//! normalizations, conductors, sums of lobes, the anisotropic Beckmann models of `aniso`), the
//! `Material` type and its presets, the forward model of a measured patch value (`patch`),
//! sample-frame coordinates, MERL-format measured tables and the RGL parameterization (`rgl`).
//! Knows nothing of tokio, the rig or the protocol.
//!
//! Every function takes radians and unit `glam::DVec3` vectors in the sample frame (z = normal,
//! DESIGN.md §2) and returns f in 1/sr.

pub mod aniso;
pub mod coords;
mod form;
pub mod fresnel;
mod kernel;
pub mod material;
pub mod merl;
pub mod microfacet;
pub mod models;
pub mod patch;
pub mod presets;
pub mod rgl;
pub mod sum;
pub mod table;

pub use aniso::{beckmann_aniso, AnisoConductor, AnisoCookTorrance, Tangent};
pub use fresnel::{f0_conductor, f0_dielectric, fresnel, fresnel_conductor, schlick};
pub use kernel::{cook_torrance_lobe_jet, fresnel_dn};
pub use material::{Material, MaterialError, TermValue};
pub use microfacet::{beckmann, beckmann_normalized, geometry, HalfVector, HORIZON_COS};
pub use models::{
    Brdf, Conductor, CookTorrance, Diffuse, FresnelKind, Lambert, Normalization, Term,
};
pub use patch::{Order, PatchError, PatchGeometry, PatchWeight};
pub use sum::Sum;
pub use table::{MeasuredTable, TableError};
