//! The bus client core: one transaction = flush input, send an instruction, collect the
//! expected status packets before a timeout (skipping echoes and stale packets), retry with
//! back-off on timeouts and corrupted replies, then turn error numbers and the Alert bit into
//! typed errors. Single-device operations live here, group ones in `group`.

use super::error::{BusError, HardwareErrorBits};
use super::exchange::One;
use super::timing::BusTiming;
use super::Transport;
use gonio_protocol::table::{addr, model_name};
use gonio_protocol::{encode, DecodeError, Decoder, EncodeError, Packet, StatusError};
use gonio_protocol::{FactoryResetOption, BROADCAST_ID};
use std::io;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::Instant;

/// The largest packet the client sends or accepts (wire bytes).
pub const MAX_PACKET: usize = 1024;

/// What the client has done, for the engine's event log. Monotonic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusCounters {
    /// Instructions issued by the API (a retried one counts once).
    pub transactions: u64,
    /// Extra attempts after a timeout, corrupted reply or device CRC Error.
    pub retries: u64,
    /// Attempts that ended without all replies.
    pub timeouts: u64,
    /// Packets whose CRC (or a Fast block's running CRC) did not match.
    pub crc_errors: u64,
    /// Other framing errors (bad length, reserved byte, ID).
    pub decode_errors: u64,
    /// Echoed instruction packets skipped (half-duplex adapters).
    pub echoes: u64,
    /// Status packets that were not the awaited reply (late, wrong ID or length), skipped.
    pub stale: u64,
    /// Replies carrying an error number.
    pub device_errors: u64,
    /// Replies carrying the Alert bit.
    pub alerts: u64,
    /// Fast Sync/Bulk Reads answered Instruction Error and redone as Sync/Bulk Read.
    pub fast_fallbacks: u64,
}

/// A device found by Ping.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct PingInfo {
    pub id: u8,
    pub model: u16,
    pub firmware: u8,
    /// The Alert bit was set: a hardware error is latched.
    pub alert: bool,
}

impl PingInfo {
    /// The product name, for models gonio knows.
    pub fn model_name(&self) -> Option<&'static str> {
        model_name(self.model)
    }
}

impl std::fmt::Display for PingInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = self.model_name().unwrap_or("unknown model");
        write!(
            f,
            "ID {:>3}  model {:>5} ({name})  firmware {}",
            self.id, self.model, self.firmware
        )?;
        if self.alert {
            f.write_str("  [ALERT: hardware error latched, REBOOT needed]")?;
        }
        Ok(())
    }
}

/// One status packet received.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Status {
    pub id: u8,
    pub error: StatusError,
    pub data: Vec<u8>,
}

/// A received packet, owned.
pub(super) enum Event {
    Status(Status),
    Fast(Vec<u8>),
    Echo,
    Bad(DecodeError),
}

/// Why one attempt failed.
pub(super) enum Fail {
    Timeout { missing: u8 },
    Corrupt { who: u8, error: DecodeError },
    Io(io::Error),
}

/// An async Dynamixel Protocol 2.0 client over a [`Transport`].
pub struct BusClient {
    pub(super) io: Box<dyn Transport>,
    pub(super) timing: BusTiming,
    decoder: Box<Decoder<MAX_PACKET>>,
    pub(super) tx: Vec<u8>,
    rx: Vec<u8>,
    rx_pos: usize,
    rx_len: usize,
    pub(super) counters: BusCounters,
    pub(super) fast_unsupported: bool,
    /// The transport's scheduling slack, added to every timeout.
    pub(super) slack: Duration,
}

pub(super) fn le(data: &[u8]) -> [u8; 4] {
    let mut b = [0u8; 4];
    let n = data.len().min(4);
    b[..n].copy_from_slice(&data[..n]);
    b
}

impl BusClient {
    /// A client speaking over `transport` with `timing`. Timeouts add the transport's
    /// scheduling slack, and use the adapter latency the transport measured when that is
    /// longer than `timing`'s (an FTDI latency timer left at 16 ms).
    pub fn new(transport: impl Transport + 'static, mut timing: BusTiming) -> Self {
        if let Some(l) = transport.adapter_latency() {
            timing.adapter_latency = timing.adapter_latency.max(l);
        }
        BusClient {
            slack: transport.timeout_slack(),
            io: Box::new(transport),
            timing,
            decoder: Box::new(Decoder::new()),
            tx: vec![0; MAX_PACKET],
            rx: vec![0; 512],
            rx_pos: 0,
            rx_len: 0,
            counters: BusCounters::default(),
            fast_unsupported: false,
        }
    }

    /// The timing in use.
    pub fn timing(&self) -> BusTiming {
        self.timing
    }

    /// Changes the timing (e.g. after writing Return Delay Time 0 to every device).
    pub fn set_timing(&mut self, timing: BusTiming) {
        self.timing = timing;
    }

    /// Changes the line rate of the open port (and the timing with it), e.g. to scan every
    /// baud rate on one port. Fails when the transport cannot (the in-process simulator).
    pub fn set_baud(&mut self, baud: u32) -> Result<(), BusError> {
        self.io.set_baud(baud)?;
        self.timing.baud = baud;
        Ok(())
    }

    /// Counters since creation.
    pub fn counters(&self) -> BusCounters {
        self.counters
    }

    pub(super) fn encoded(
        &mut self,
        what: &'static str,
        f: impl FnOnce(&mut [u8]) -> Result<usize, EncodeError>,
    ) -> Result<usize, BusError> {
        f(&mut self.tx).map_err(|source| BusError::Encode { what, source })
    }

    /// Flushes input, then sends the first `n` bytes of the transmit buffer.
    pub(super) async fn send(&mut self, n: usize) -> Result<(), BusError> {
        self.io.clear_input()?;
        self.decoder.clear();
        self.rx_pos = 0;
        self.rx_len = 0;
        self.io.write_all(&self.tx[..n]).await?;
        self.io.flush().await?;
        Ok(())
    }

    /// The next packet before `deadline` (`None` when it passes).
    pub(super) async fn next_event(&mut self, deadline: Instant) -> io::Result<Option<Event>> {
        loop {
            let mut input = &self.rx[self.rx_pos..self.rx_len];
            let before = input.len();
            let ev = self.decoder.feed(&mut input).map(|ev| match ev {
                Ok(Packet::Status(s)) => {
                    Event::Status(Status { id: s.id, error: s.error, data: s.params.to_vec() })
                }
                Ok(Packet::FastStatus(f)) => Event::Fast(f.bytes().to_vec()),
                Ok(Packet::Instruction(_)) => Event::Echo,
                Err(e) => Event::Bad(e),
            });
            self.rx_pos += before - input.len();
            match ev {
                Some(Event::Echo) => self.counters.echoes += 1,
                Some(Event::Bad(e)) => {
                    match e {
                        DecodeError::Crc { .. } | DecodeError::BlockCrc { .. } => {
                            self.counters.crc_errors += 1
                        }
                        _ => self.counters.decode_errors += 1,
                    }
                    return Ok(Some(Event::Bad(e)));
                }
                Some(ev) => return Ok(Some(ev)),
                None => {}
            }
            if self.rx_pos < self.rx_len {
                continue;
            }
            let read = tokio::time::timeout_at(deadline, self.io.read(&mut self.rx)).await;
            match read {
                Err(_) => return Ok(None),
                Ok(Err(e)) => return Err(e),
                Ok(Ok(0)) => {
                    return Err(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "bus transport closed",
                    ))
                }
                Ok(Ok(n)) => {
                    self.rx_pos = 0;
                    self.rx_len = n;
                }
            }
        }
    }

    /// Sends the `n` encoded bytes and waits for one status from `id` with `len` data bytes
    /// (or an error status), retrying as [`BusTiming`] says.
    pub(super) async fn transact_one(
        &mut self,
        what: &'static str,
        n: usize,
        id: u8,
        len: usize,
    ) -> Result<Status, BusError> {
        self.transact(what, One { n, id, len }).await
    }

    pub(super) async fn await_one(
        &mut self,
        deadline: Instant,
        id: u8,
        len: usize,
    ) -> Result<Status, Fail> {
        let mut corrupt = None;
        loop {
            match self.next_event(deadline).await.map_err(Fail::Io)? {
                None => {
                    return Err(match corrupt {
                        Some(error) => Fail::Corrupt { who: id, error },
                        None => Fail::Timeout { missing: id },
                    })
                }
                Some(Event::Status(s))
                    if s.id == id && (s.data.len() == len || s.error.error.is_some()) =>
                {
                    return Ok(s)
                }
                Some(Event::Bad(e @ DecodeError::Crc { id: bad, .. })) if bad == id => {
                    return Err(Fail::Corrupt { who: id, error: e });
                }
                Some(Event::Bad(e)) => corrupt = Some(e),
                Some(_) => self.counters.stale += 1,
            }
        }
    }

    /// Turns a status into `Ok(data)`, or the device's error / hardware alert.
    pub(super) async fn check(
        &mut self,
        what: &'static str,
        s: Status,
    ) -> Result<Vec<u8>, BusError> {
        if s.error.alert {
            self.counters.alerts += 1;
            let bits = self.hardware_error_status(s.id).await.unwrap_or_default();
            return Err(BusError::HardwareAlert { id: s.id, bits, error: s.error.error });
        }
        if let Some(error) = s.error.error {
            self.counters.device_errors += 1;
            return Err(BusError::Device { id: s.id, what, error });
        }
        Ok(s.data)
    }

    /// Reads Hardware Error Status (70) of `id`, whatever the Alert bit says.
    pub async fn hardware_error_status(&mut self, id: u8) -> Result<HardwareErrorBits, BusError> {
        let what = "read Hardware Error Status";
        let n = self.encoded(what, |b| encode::read(b, id, addr::HARDWARE_ERROR_STATUS, 1))?;
        let s = self.transact_one(what, n, id, 1).await?;
        match s.error.error {
            Some(error) => Err(BusError::Device { id, what, error }),
            None => Ok(HardwareErrorBits(s.data.first().copied().unwrap_or(0))),
        }
    }

    /// Ping one device.
    pub async fn ping(&mut self, id: u8) -> Result<PingInfo, BusError> {
        let n = self.encoded("ping", |b| encode::ping(b, id))?;
        let s = self.transact_one("ping", n, id, 3).await?;
        if let Some(error) = s.error.error {
            return Err(BusError::Device { id, what: "ping", error });
        }
        let d = le(&s.data); // length checked by `await_one`
        Ok(PingInfo {
            id,
            model: u16::from_le_bytes([d[0], d[1]]),
            firmware: d[2],
            alert: s.error.alert,
        })
    }

    /// Reads `len` bytes at `addr` of `id`.
    pub async fn read(&mut self, id: u8, addr: u16, len: u16) -> Result<Vec<u8>, BusError> {
        let n = self.encoded("read", |b| encode::read(b, id, addr, len))?;
        let s = self.transact_one("read", n, id, len as usize).await?;
        self.check("read", s).await
    }

    /// Reads `len` bytes at `addr` of `id` also while the device has a latched hardware error:
    /// the Alert bit only flags the latched error, the device still executed the read, so the
    /// data is returned with the flag (`true` = Alert set). Error numbers are still errors. For
    /// the position of a servo that shut down, before a REBOOT forgets its multi-turn count.
    pub async fn read_with_alert(
        &mut self,
        id: u8,
        addr: u16,
        len: u16,
    ) -> Result<(Vec<u8>, bool), BusError> {
        let n = self.encoded("read", |b| encode::read(b, id, addr, len))?;
        let s = self.transact_one("read", n, id, len as usize).await?;
        if let Some(error) = s.error.error {
            self.counters.device_errors += 1;
            return Err(BusError::Device { id, what: "read", error });
        }
        if s.error.alert {
            self.counters.alerts += 1;
        }
        Ok((s.data, s.error.alert))
    }

    pub async fn read_u8(&mut self, id: u8, addr: u16) -> Result<u8, BusError> {
        Ok(le(&self.read(id, addr, 1).await?)[0])
    }
    pub async fn read_u16(&mut self, id: u8, addr: u16) -> Result<u16, BusError> {
        let d = le(&self.read(id, addr, 2).await?);
        Ok(u16::from_le_bytes([d[0], d[1]]))
    }
    pub async fn read_u32(&mut self, id: u8, addr: u16) -> Result<u32, BusError> {
        Ok(u32::from_le_bytes(le(&self.read(id, addr, 4).await?)))
    }
    pub async fn read_i32(&mut self, id: u8, addr: u16) -> Result<i32, BusError> {
        Ok(i32::from_le_bytes(le(&self.read(id, addr, 4).await?)))
    }

    /// Sends an instruction that expects an empty status (or none, when broadcast).
    async fn command(&mut self, what: &'static str, id: u8, n: usize) -> Result<(), BusError> {
        if id == BROADCAST_ID {
            self.counters.transactions += 1;
            return self.send(n).await;
        }
        let s = self.transact_one(what, n, id, 0).await?;
        self.check(what, s).await.map(drop)
    }

    /// Writes `data` at `addr` of `id` (broadcast: no reply awaited).
    pub async fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), BusError> {
        let n = self.encoded("write", |b| encode::write(b, id, addr, data))?;
        self.command("write", id, n).await
    }

    pub async fn write_u8(&mut self, id: u8, addr: u16, v: u8) -> Result<(), BusError> {
        self.write(id, addr, &[v]).await
    }
    pub async fn write_u16(&mut self, id: u8, addr: u16, v: u16) -> Result<(), BusError> {
        self.write(id, addr, &v.to_le_bytes()).await
    }
    pub async fn write_u32(&mut self, id: u8, addr: u16, v: u32) -> Result<(), BusError> {
        self.write(id, addr, &v.to_le_bytes()).await
    }
    pub async fn write_i32(&mut self, id: u8, addr: u16, v: i32) -> Result<(), BusError> {
        self.write(id, addr, &v.to_le_bytes()).await
    }

    /// Reg Write: held by the device until [`BusClient::action`].
    pub async fn reg_write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), BusError> {
        let n = self.encoded("reg write", |b| encode::reg_write(b, id, addr, data))?;
        self.command("reg write", id, n).await
    }

    /// Action: perform registered writes (broadcast: all devices at once).
    pub async fn action(&mut self, id: u8) -> Result<(), BusError> {
        let n = self.encoded("action", |b| encode::action(b, id))?;
        self.command("action", id, n).await
    }

    /// REBOOT: clears a latched hardware error; RAM returns to defaults (torque off).
    /// The status is sent before the device restarts, so a reply with the Alert bit is fine.
    pub async fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        let n = self.encoded("reboot", |b| encode::reboot(b, id))?;
        if id == BROADCAST_ID {
            self.counters.transactions += 1;
            return self.send(n).await;
        }
        let s = self.transact_one("reboot", n, id, 0).await?;
        match s.error.error {
            Some(error) => Err(BusError::Device { id, what: "reboot", error }),
            None => Ok(()),
        }
    }

    /// Factory Reset (refused by the device while torque is on).
    pub async fn factory_reset(
        &mut self,
        id: u8,
        option: FactoryResetOption,
    ) -> Result<(), BusError> {
        let n = self.encoded("factory reset", |b| encode::factory_reset(b, id, option))?;
        self.command("factory reset", id, n).await
    }

    /// Clear: resets the multi-turn Present Position to within one turn.
    pub async fn clear_multi_turn(&mut self, id: u8) -> Result<(), BusError> {
        let n = self.encoded("clear", |b| encode::clear(b, id))?;
        self.command("clear", id, n).await
    }
}
