//! Test helpers for tests/measure.rs: a host connection to the simulated bus speaking
//! gonio-protocol packets, the light controller as a `measure::Light`, a light that never comes
//! on, and moving the arms of the sim's spec. Not a test target of its own.

use gonio_protocol::packet::Packet;
use gonio_protocol::{decoder::Decoder, encode};
use gonio_sim::{SimPort, SimRig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::{sleep, timeout, Duration};

/// One host connection to the simulated bus.
pub struct Wire {
    port: SimPort,
    dec: Decoder<1024>,
}

#[derive(Debug)]
pub struct WireError(pub String);
impl std::fmt::Display for WireError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for WireError {}

impl Wire {
    pub fn new(sim: &SimRig) -> Self {
        Self { port: sim.connect(), dec: Decoder::new() }
    }

    /// Sends one packet and returns the status parameters of `id`'s reply.
    async fn transact(&mut self, id: u8, packet: &[u8]) -> Result<Vec<u8>, WireError> {
        self.port.clear_input();
        self.dec.clear();
        self.port.write_all(packet).await.map_err(|e| WireError(e.to_string()))?;
        let mut buf = [0u8; 256];
        loop {
            let n = timeout(Duration::from_secs(1), self.port.read(&mut buf))
                .await
                .map_err(|_| WireError(format!("no reply from ID {id}")))?
                .map_err(|e| WireError(e.to_string()))?;
            let mut input = &buf[..n];
            while let Some(p) = self.dec.feed(&mut input) {
                if let Ok(Packet::Status(s)) = p {
                    if s.id == id {
                        if !s.error.is_ok() {
                            return Err(WireError(format!("ID {id}: {:?}", s.error)));
                        }
                        return Ok(s.params.to_vec());
                    }
                }
            }
        }
    }

    pub async fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), WireError> {
        let mut pkt = [0u8; 64];
        let n = encode::write(&mut pkt, id, addr, data).map_err(|e| WireError(format!("{e:?}")))?;
        self.transact(id, &pkt[..n]).await.map(|_| ())
    }

    pub async fn read(&mut self, id: u8, addr: u16, len: u16) -> Result<Vec<u8>, WireError> {
        let mut pkt = [0u8; 64];
        let n = encode::read(&mut pkt, id, addr, len).map_err(|e| WireError(format!("{e:?}")))?;
        self.transact(id, &pkt[..n]).await
    }
}

/// The light controller (ID 10): LED On at 64, Ready at 72 (after the warm-up ramp).
pub struct BusLight(pub Wire);

impl gonio::measure::Light for BusLight {
    type Error = WireError;
    async fn set_on(&mut self, on: bool) -> Result<(), WireError> {
        self.0.write(10, 64, &[on as u8]).await?;
        if on {
            for _ in 0..1000 {
                if self.0.read(10, 72, 1).await?[0] == 1 {
                    return Ok(());
                }
                sleep(Duration::from_millis(5)).await;
            }
            return Err(WireError("light never became ready".into()));
        }
        Ok(())
    }
}

/// A light that never comes on: every pose is black.
pub struct DeadLight;
impl gonio::measure::Light for DeadLight {
    type Error = WireError;
    async fn set_on(&mut self, _on: bool) -> Result<(), WireError> {
        Ok(())
    }
}

/// Moves the arms of the sim's spec (zero, gear, sign per axis) and waits until still.
pub async fn move_to(sim: &SimRig, wire: &mut Wire, theta_i: f64, theta_o: f64, phi_o: f64) {
    use gonio_sim::Coordinate;
    for axis in sim.spec().axes.clone() {
        let deg = match axis.coordinate {
            Coordinate::ThetaI => theta_i,
            Coordinate::ThetaO => theta_o,
            Coordinate::PhiO => phi_o,
            _ => 0.0,
        };
        // arm angle = sign · (ticks − zero) · 360°/4096 / gear ratio
        let ticks = (f64::from(axis.zero_ticks)
            + axis.sign * deg * axis.gear_ratio * 4096.0 / 360.0)
            .round() as i32;
        let id = axis.id;
        wire.write(id, 64, &[1]).await.unwrap(); // Torque Enable
        wire.write(id, 116, &ticks.to_le_bytes()).await.unwrap(); // Goal Position
    }
    for _ in 0..2000 {
        if sim.servos().iter().all(|s| !s.moving && s.goal == s.present) {
            return;
        }
        sleep(Duration::from_millis(10)).await;
    }
    panic!("the arms did not settle");
}
