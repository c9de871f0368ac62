//! The devices' Return Delay Time against the one the timing assumes: read from each control
//! table at bring-up; a device slower than the config says would turn every reply into a
//! timeout, so it is reported (tracing and to the caller) and the longer delay is adopted.
//! Owns only that check; when it runs is the rig's bring-up.

use super::client::BusClient;
use super::error::BusError;
use gonio_protocol::table::addr;
use std::fmt;
use std::time::Duration;

/// Units of the Return Delay Time register (address 9).
const UNIT: Duration = Duration::from_micros(2);

/// A device whose Return Delay Time is longer than the configured one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlowReturnDelay {
    pub id: u8,
    /// What the device's register holds.
    pub device: Duration,
    /// What the timing assumed (`bus.return_delay_us`).
    pub configured: Duration,
}

impl fmt::Display for SlowReturnDelay {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "ID {}: Return Delay Time is {} µs, above bus.return_delay_us = {} µs; timeouts use \
             {} µs now (set bus.return_delay_us = {}, or write the device's Return Delay Time, \
             address 9, in 2 µs units)",
            self.id,
            self.device.as_micros(),
            self.configured.as_micros(),
            self.device.as_micros(),
            self.device.as_micros()
        )
    }
}

impl BusClient {
    /// Reads Return Delay Time (address 9) of each of `ids`; every device above the timing's
    /// `return_delay` is logged (`tracing::warn!`) and returned, and the longest delay becomes
    /// the timing's. For the rig's bring-up, after the devices answered Ping.
    pub async fn check_return_delay(
        &mut self,
        ids: &[u8],
    ) -> Result<Vec<SlowReturnDelay>, BusError> {
        let configured = self.timing.return_delay;
        let mut slow = Vec::new();
        for &id in ids {
            let device = UNIT * u32::from(self.read_u8(id, addr::RETURN_DELAY_TIME).await?);
            if device > configured {
                let s = SlowReturnDelay { id, device, configured };
                tracing::warn!("{s}");
                slow.push(s);
            }
        }
        if let Some(longest) = slow.iter().map(|s| s.device).max() {
            self.timing.return_delay = longest;
        }
        Ok(slow)
    }
}
