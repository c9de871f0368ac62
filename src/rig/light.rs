//! The rig's light controller (a gonio light device on the bus) as the measurement's `Light`:
//! switching it on waits until the device reports Ready (warmed up). Owns nothing else.

use std::time::Duration;

use gonio_protocol::table::light;

use crate::bus::{BusClient, BusError};

/// How often Ready is polled while the light warms up (the config's, which the plan's estimate
/// also counts), and how long it may take.
const READY_POLL: Duration = crate::config::LightConfig::READY_POLL;
const READY_TIMEOUT: Duration = Duration::from_secs(5);

/// The light on the bus, borrowed from the rig for one measurement.
pub struct RigLight<'a> {
    bus: &'a mut BusClient,
    id: u8,
    on: &'a mut bool,
}

impl<'a> RigLight<'a> {
    pub(crate) fn new(bus: &'a mut BusClient, id: u8, on: &'a mut bool) -> Self {
        Self { bus, id, on }
    }
}

/// The light failed to switch.
#[derive(Debug, thiserror::Error)]
pub enum LightError {
    #[error("light controller (ID {id}): {source}")]
    Bus { id: u8, source: BusError },
    #[error("light controller (ID {id}) not ready 5 s after switching on")]
    NotReady { id: u8 },
}

impl crate::measure::Light for RigLight<'_> {
    type Error = LightError;

    async fn set_on(&mut self, on: bool) -> Result<(), LightError> {
        if *self.on == on {
            return Ok(());
        }
        let id = self.id;
        let err = |source| LightError::Bus { id, source };
        self.bus.write_u8(id, light::LED_ON.addr, u8::from(on)).await.map_err(err)?;
        *self.on = on;
        if on {
            let start = tokio::time::Instant::now();
            while self.bus.read_u8(id, light::READY.addr).await.map_err(err)? == 0 {
                if start.elapsed() > READY_TIMEOUT {
                    return Err(LightError::NotReady { id });
                }
                tokio::time::sleep(READY_POLL).await;
            }
        }
        Ok(())
    }
}
