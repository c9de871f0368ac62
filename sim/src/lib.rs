//! gonio-sim: a digital twin of the gonioreflectometer of DESIGN.md §4 — simulated X-series
//! servos and the gonio light controller on one virtual Dynamixel Protocol 2.0 bus (in-process
//! or on a pseudo-terminal), fault injection, and a camera that renders the mounted BRDF from
//! the actual joint angles through a linear 12-bit sensor. Knows nothing of the root crate.
//!
//! Start with [`SimRig::start`] on a tokio runtime; talk to it through [`SimRig::connect`]
//! (an async byte stream) or [`SimRig::serve_pty`]; expose with [`SimRig::camera`].

pub mod bus;
pub mod camera;
pub mod clock;
pub mod error;
pub mod faults;
pub mod geometry;
pub mod light;
mod link;
pub mod motion;
pub mod pty;
pub mod render;
pub mod rig;
pub mod sensor;
pub mod serve;
pub mod servo;
pub mod spec;

pub use camera::{Exposure, ExposureRecord, Frame, SimCamera};
pub use clock::Clock;
pub use error::SimError;
pub use faults::{FaultParseError, FaultSpec, Overload, SimStats};
pub use geometry::JointAngles;
pub use link::BYTE_GAP_S;
pub use rig::{Mounted, PtyServer, SharedBrdf, SimPort, SimRig, Truth};
pub use sensor::{Image, SensorInfo, MAX_DN};
pub use servo::ServoSnapshot;
pub use spec::{AxisSpec, Coordinate, GeometrySpec, LightSpec, RigSpec, SensorSpec};
