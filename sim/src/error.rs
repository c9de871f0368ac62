//! The simulator's typed errors. Owns only the error type.

use crate::faults::FaultParseError;

/// What can go wrong building or running the simulated rig.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A bad rig spec; the message names the field.
    #[error("rig spec: {0}")]
    Spec(String),
    #[error(transparent)]
    Faults(#[from] FaultParseError),
    /// `SimRig::start` was called outside a tokio runtime.
    #[error("the simulated rig must be started inside a tokio runtime")]
    NoRuntime,
    /// The rig was shut down.
    #[error("the simulated rig has shut down")]
    Shutdown,
    /// A pseudo-terminal or socket could not be set up (the I/O error is in the message).
    #[error("{what}: {error}")]
    Io { what: String, error: std::io::Error },
    /// No device with this ID.
    #[error("no simulated device with ID {0}")]
    NoDevice(u8),
    /// A material could not be resolved.
    #[error(transparent)]
    Material(#[from] gonio_brdf::MaterialError),
}
