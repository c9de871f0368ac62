//! gonio-brdf: BRDF models, coordinates, measured tables and the MERL format.
//! (Skeleton; the brdf work fills it in.)

pub mod coords;
