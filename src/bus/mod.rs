//! The async Dynamixel Protocol 2.0 bus client (DESIGN.md §6) over a [`Transport`]: the
//! simulator's in-process port or a real serial port. Timeouts from bytes × 10 / baud +
//! adapter latency + return delay, input flushed before every instruction, retries with
//! back-off, echo skipping, typed errors. Knows nothing of axes or rigs (that is `rig`).
//!
//! ```no_run
//! # async fn demo(sim: gonio_sim::SimRig) -> Result<(), gonio::bus::BusError> {
//! use gonio::bus::{BusClient, BusTiming};
//! let mut bus = BusClient::new(sim.connect(), BusTiming::default());
//! let pos = bus.sync_read_i32(132, &[1, 2, 3]).await?;
//! # Ok(()) }
//! ```

mod client;
mod error;
mod exchange;
mod group;
mod return_delay;
mod serial;
mod timing;
mod transport;

pub use client::{BusClient, BusCounters, PingInfo, MAX_PACKET};
pub use error::{BusError, HardwareErrorBits, Who};
pub use gonio_protocol::length::status_len;
pub use return_delay::SlowReturnDelay;
pub use serial::{latency_warning, SerialTransport, MAX_GOOD_LATENCY};
pub use timing::{BusTiming, BASE_BACKOFF, MAX_BACKOFF, SERIAL_SLACK, TIMEOUT_SLACK};
pub use transport::Transport;

/// Opens the bus named by a config's `port`: `sim` is not handled here (the caller owns the
/// simulated rig and passes `SimRig::connect()`); anything else is a serial device path.
pub fn open_serial(port: &str, baud: u32) -> std::io::Result<SerialTransport> {
    SerialTransport::open(port, baud)
}
