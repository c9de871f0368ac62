//! The one half-duplex bus of the simulated rig: every device hears each decoded instruction
//! (if it listens at the line's baud), replies go out in the protocol's order — Sync/Bulk Read
//! in request order, broadcast Ping by ID — each after its device's Return Delay Time and its
//! transmission time (10 bits a byte), with the configured faults applied to status packets.
//! The line runs at the host's rate (a host at another rate than a device's is not heard).
//! Pure and synchronous: timing is computed, not slept; the byte streams are `link`'s.

use gonio_protocol::device::{crc_error_reply, handle, Device, Reply};
use gonio_protocol::length::{fast_block_len, fast_status_len};
use gonio_protocol::{FastReplyAssembler, InstructionPacket, BROADCAST_ID};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::faults::{FaultSpec, SimStats};
use crate::light::Light;
use crate::servo::Servo;

/// A device on the bus.
#[derive(Clone, Debug)]
pub enum SimDevice {
    Servo(Box<Servo>),
    Light(Box<Light>),
}

impl SimDevice {
    pub(crate) fn dev(&mut self) -> &mut dyn Device {
        match self {
            SimDevice::Servo(s) => s.as_mut(),
            SimDevice::Light(l) => l.as_mut(),
        }
    }

    fn mem(&self) -> &gonio_protocol::device::Memory {
        match self {
            SimDevice::Servo(s) => s.memory(),
            SimDevice::Light(l) => l.memory(),
        }
    }

    /// The device's current ID (the host may change it).
    pub fn id(&self) -> u8 {
        self.mem().id()
    }

    fn set_now(&mut self, t: f64, addressed: bool) {
        match self {
            SimDevice::Servo(s) if addressed => s.note_instruction(t),
            SimDevice::Servo(s) => s.set_now(t),
            SimDevice::Light(l) => l.set_now(t),
        }
    }
}

/// Bytes to deliver to the host at rig time `at` (when their last byte has arrived).
#[derive(Clone, Debug, PartialEq)]
pub struct Outgoing {
    pub at: f64,
    pub bytes: Vec<u8>,
    /// Held back by a `late` fault (delivered on its own, not in line).
    pub late: bool,
}

/// Largest status packet a device can produce (a read of the whole table, stuffed) and more.
const REPLY_BUF: usize = 1024;

/// The bus: devices, fault injection, counters and the line's timeline.
#[derive(Debug)]
pub struct Bus {
    pub devices: Vec<SimDevice>,
    faults: FaultSpec,
    rng: ChaCha8Rng,
    pub stats: SimStats,
    byte_s: f64,
    line_baud: u32,
    /// The line rate's Baud Rate register value (`None`: not a Dynamixel rate, nobody hears).
    baud_code: Option<u8>,
    /// Rig time until which the line is busy with replies already scheduled.
    pub busy_until: f64,
}

impl Bus {
    /// A bus at `baud` (bits/s; `baud_code` its Baud Rate register value) over `devices`.
    pub fn new(
        devices: Vec<SimDevice>,
        baud: u32,
        baud_code: u8,
        faults: FaultSpec,
        seed: u64,
    ) -> Self {
        let mut bus = Bus {
            devices,
            faults: FaultSpec::default(),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0xFA17_5EED),
            stats: SimStats::default(),
            byte_s: gonio_protocol::length::byte_time_s(baud),
            line_baud: baud,
            baud_code: Some(baud_code),
            busy_until: 0.0,
        };
        bus.set_faults(faults);
        bus
    }

    /// Seconds one byte takes on the line (10 bits: start, 8 data, stop).
    pub fn byte_time(&self) -> f64 {
        self.byte_s
    }

    /// The line rate (bits/s) the host talks at.
    pub fn line_baud(&self) -> u32 {
        self.line_baud
    }

    /// The host now talks at `baud`: bytes take 10 / baud s, and only devices whose Baud Rate
    /// register holds that rate hear them (as on a real bus, where the others see noise).
    pub fn set_line_baud(&mut self, baud: u32) {
        if baud == self.line_baud || baud == 0 {
            return;
        }
        self.line_baud = baud;
        self.byte_s = gonio_protocol::length::byte_time_s(baud);
        self.baud_code = gonio_protocol::table::baud_code(baud);
    }

    /// The faults in force.
    pub fn faults(&self) -> &FaultSpec {
        &self.faults
    }

    /// Replaces the faults; an overload is armed on its axis counting moves from now.
    pub fn set_faults(&mut self, faults: FaultSpec) {
        for d in &mut self.devices {
            if let SimDevice::Servo(s) = d {
                let n = faults
                    .overload
                    .as_ref()
                    .filter(|o| crate::faults::same_axis(&o.axis, &s.axis().name));
                s.arm_overload(n.map(|o| o.after_moves));
            }
        }
        self.faults = faults;
    }

    /// Counters, including overloads latched by the servos.
    pub fn stats(&self) -> SimStats {
        let mut s = self.stats;
        s.overloads = self
            .devices
            .iter()
            .map(|d| if let SimDevice::Servo(s) = d { s.overloads } else { 0 })
            .sum();
        s
    }

    /// True when device `k` listens at the line's baud (Baud Rate register, address 8).
    fn listening(&self, k: usize) -> bool {
        Some(self.devices[k].mem().byte(gonio_protocol::table::addr::BAUD_RATE)) == self.baud_code
    }

    /// An instruction whose last byte was on the line at `t_end`: every listening device
    /// handles it; returns the replies in wire order with delivery times.
    pub fn instruction(&mut self, pkt: &InstructionPacket<'_>, t_end: f64) -> Vec<Outgoing> {
        self.stats.instructions += 1;
        let bcast = pkt.id == BROADCAST_ID;
        let mut replies: Vec<(usize, f64, Vec<u8>)> = Vec::new();
        let mut blocks: Vec<(usize, f64, Vec<u8>)> = Vec::new();
        let mut buf = [0u8; REPLY_BUF];
        for k in 0..self.devices.len() {
            if !self.listening(k) {
                continue;
            }
            let d = &mut self.devices[k];
            let id = d.id();
            d.set_now(t_end, bcast || pkt.id == id);
            let delay = d.mem().return_delay_us() as f64 * 1e-6;
            match handle(d.dev(), pkt, &mut buf) {
                Ok(Reply::Status { len, order }) => {
                    replies.push((order.unwrap_or(id as usize), delay, buf[..len].to_vec()))
                }
                Ok(Reply::FastBlock { len, index }) => {
                    blocks.push((index, delay, buf[..len].to_vec()))
                }
                Ok(Reply::None) | Err(_) => {}
            }
        }
        replies.sort_by_key(|r| r.0);
        if !blocks.is_empty() {
            blocks.sort_by_key(|b| b.0);
            if let Some(fast) = assemble_fast(pkt, &blocks) {
                replies.push((0, blocks[0].1, fast));
            }
        }
        self.schedule(t_end, replies)
    }

    /// A packet that arrived with a bad CRC for `id`: the addressed device answers CRC Error.
    pub fn crc_error(&mut self, id: u8, t_end: f64) -> Vec<Outgoing> {
        self.stats.bad_packets += 1;
        let mut buf = [0u8; REPLY_BUF];
        let mut replies = Vec::new();
        for k in 0..self.devices.len() {
            if !self.listening(k) {
                continue;
            }
            let d = &mut self.devices[k];
            d.set_now(t_end, false);
            let delay = d.mem().return_delay_us() as f64 * 1e-6;
            if let Ok(Reply::Status { len, .. }) = crc_error_reply(d.dev(), id, &mut buf) {
                replies.push((0, delay, buf[..len].to_vec()));
            }
        }
        self.schedule(t_end, replies)
    }

    /// Lays replies on the line one after another and applies the faults to each.
    fn schedule(&mut self, t_end: f64, replies: Vec<(usize, f64, Vec<u8>)>) -> Vec<Outgoing> {
        let mut out = Vec::with_capacity(replies.len());
        let mut t = t_end;
        for (_, delay, bytes) in replies {
            self.stats.replies += 1;
            let at = t + delay + bytes.len() as f64 * self.byte_s;
            t = at;
            if let Some(o) = self.inject(at, bytes) {
                out.push(o);
            }
        }
        self.busy_until = self.busy_until.max(t);
        out
    }

    /// One status packet through the fault injector: flipped, dropped, truncated, late or intact.
    fn inject(&mut self, at: f64, mut bytes: Vec<u8>) -> Option<Outgoing> {
        let f = &self.faults;
        let (flip, drop, trunc, late) = (f.flip, f.drop, f.truncate, f.late);
        if flip + drop + trunc + late <= 0.0 || bytes.len() < 2 {
            return Some(Outgoing { at, bytes, late: false });
        }
        let u: f64 = self.rng.random();
        if u < flip {
            let i = self.rng.random_range(0..bytes.len());
            bytes[i] ^= 1 << self.rng.random_range(0..8u32);
            self.stats.flipped += 1;
        } else if u < flip + drop {
            self.stats.dropped += 1;
            return None;
        } else if u < flip + drop + trunc {
            let keep = self.rng.random_range(1..bytes.len());
            bytes.truncate(keep);
            self.stats.truncated += 1;
        } else if u < flip + drop + trunc + late {
            self.stats.late += 1;
            return Some(Outgoing { at: at + self.faults.late_ms * 1e-3, bytes, late: true });
        }
        Some(Outgoing { at, bytes, late: false })
    }
}

/// The single Fast Sync/Bulk Read reply from the devices' blocks (none if one is missing).
fn assemble_fast(pkt: &InstructionPacket<'_>, blocks: &[(usize, f64, Vec<u8>)]) -> Option<Vec<u8>> {
    let inst = pkt.instruction().ok()?;
    let block_bytes = blocks.iter().map(|b| fast_block_len(b.2.len().saturating_sub(2))).sum();
    let mut buf = vec![0u8; fast_status_len(block_bytes)];
    let mut asm = FastReplyAssembler::for_request(&mut buf, &inst).ok()??;
    for (_, _, b) in blocks {
        asm.push_block(b).ok()?;
    }
    let n = asm.finish().ok()?;
    buf.truncate(n);
    Some(buf)
}
