//! The instruction handler: addressing and broadcast rules, Status Return Level, the error
//! numbers, and what each instruction does to a [`Device`]. Produces the bytes of one reply
//! into a caller buffer; when and in what order replies go out is the bus's business.

use super::Device;
use crate::encode;
use crate::error::{EncodeError, ParseError};
use crate::instruction::{code, Instruction};
use crate::packet::InstructionPacket;
use crate::status::{ErrorNumber, StatusError};
use crate::BROADCAST_ID;

/// What the device sends back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reply {
    /// Nothing (not addressed, broadcast without a reply, or Status Return Level).
    None,
    /// A status packet of `len` bytes in the output buffer. `order` is the device's position
    /// in a Sync/Bulk Read request: it must wait until the devices before it have replied.
    /// A broadcast Ping reply has `order: None` (real devices stagger these by ID).
    Status { len: usize, order: Option<usize> },
    /// A Fast Sync/Bulk Read block `ERR, ID, data…` (no CRC) of `len` bytes in the output
    /// buffer, at position `index` of the request; feed it to a
    /// [`FastReplyAssembler`](crate::FastReplyAssembler) in index order.
    FastBlock { len: usize, index: usize },
}

fn is_read(inst: u8) -> bool {
    matches!(
        inst,
        code::READ
            | code::SYNC_READ
            | code::FAST_SYNC_READ
            | code::BULK_READ
            | code::FAST_BULK_READ
    )
}

/// Status Return Level rule: 0 → Ping only, 1 → Ping and reads, 2 → everything.
fn srl_allows(srl: u8, inst: u8) -> bool {
    inst == code::PING || srl >= 2 || (srl == 1 && is_read(inst))
}

fn status<D: Device + ?Sized>(
    dev: &D,
    id: u8,
    err: Option<ErrorNumber>,
    params: &[u8],
    order: Option<usize>,
    out: &mut [u8],
) -> Result<Reply, EncodeError> {
    let e = StatusError { alert: dev.hardware_error(), error: err };
    let len = encode::status(out, id, e, params)?;
    Ok(Reply::Status { len, order })
}

/// Checks, stores and reports a host write.
fn do_write<D: Device + ?Sized>(dev: &mut D, addr: u16, data: &[u8]) -> Result<(), ErrorNumber> {
    dev.memory().check_write(addr, data)?;
    dev.check_write(addr, data)?;
    dev.memory_mut().store(addr, data);
    dev.after_write(addr, data.len() as u16);
    Ok(())
}

/// A Fast reply block into `out`: `ERR, ID, data` (zeros on error, so framing holds).
fn fast_block<D: Device + ?Sized>(
    dev: &mut D,
    addr: u16,
    len: u16,
    index: usize,
    out: &mut [u8],
) -> Result<Reply, EncodeError> {
    let n = 2 + len as usize;
    if out.len() < n {
        return Err(EncodeError::BufferTooSmall { needed: n, capacity: out.len() });
    }
    dev.before_read(addr, len);
    let id = dev.memory().id();
    let (err, data) = match dev.memory().check_read(addr, len) {
        Ok(d) => (None, Some(d)),
        Err(e) => (Some(e), None),
    };
    out[0] = StatusError { alert: dev.hardware_error(), error: err }.to_byte();
    out[1] = id;
    match data {
        Some(d) => out[2..n].copy_from_slice(d),
        None => out[2..n].fill(0),
    }
    Ok(Reply::FastBlock { len: n, index })
}

fn read_reply<D: Device + ?Sized>(
    dev: &mut D,
    addr: u16,
    len: u16,
    order: Option<usize>,
    out: &mut [u8],
) -> Result<Reply, EncodeError> {
    dev.before_read(addr, len);
    let id = dev.memory().id();
    let m = dev.memory();
    let (err, data): (_, &[u8]) = match m.check_read(addr, len) {
        Ok(d) => (None, d),
        Err(e) => (Some(e), &[]),
    };
    let e = StatusError { alert: dev.hardware_error(), error: err };
    let n = encode::status(out, id, e, data)?;
    Ok(Reply::Status { len: n, order })
}

/// Answers one instruction packet addressed to anyone on the bus. Returns the reply this
/// device sends (if any) in `out`. The only error is an `out` too small for the reply.
pub fn handle<D: Device + ?Sized>(
    dev: &mut D,
    pkt: &InstructionPacket<'_>,
    out: &mut [u8],
) -> Result<Reply, EncodeError> {
    let me = dev.memory().id();
    let bcast = pkt.id == BROADCAST_ID;
    if !bcast && pkt.id != me {
        return Ok(Reply::None);
    }
    let srl = dev.memory().status_return_level();
    let answer = !bcast && srl_allows(srl, pkt.code);
    let inst = match pkt.instruction() {
        Ok(i) => i,
        Err(e) => {
            if !answer {
                return Ok(Reply::None);
            }
            let n = match e {
                ParseError::UnknownInstruction(_) => ErrorNumber::Instruction,
                ParseError::BadParams { .. } => ErrorNumber::DataLength,
                ParseError::BadValue { .. } => ErrorNumber::DataRange,
            };
            return status(dev, me, Some(n), &[], None, out);
        }
    };
    let done = |dev: &D, r: Result<(), ErrorNumber>, out: &mut [u8]| {
        if answer {
            status(dev, me, r.err(), &[], None, out)
        } else {
            Ok(Reply::None)
        }
    };
    match inst {
        Instruction::Ping => {
            let m = dev.memory();
            let model = m.table().model.to_le_bytes();
            let fw = m.byte(crate::table::addr::FIRMWARE_VERSION);
            status(dev, me, None, &[model[0], model[1], fw], None, out)
        }
        Instruction::Read { addr, len } => {
            if !answer {
                return Ok(Reply::None);
            }
            read_reply(dev, addr, len, None, out)
        }
        Instruction::Write { addr, data } => {
            let r = do_write(dev, addr, data);
            done(dev, r, out)
        }
        Instruction::RegWrite { addr, data } => {
            let r = dev.memory().check_write(addr, data).and_then(|()| dev.check_write(addr, data));
            if r.is_ok() {
                dev.memory_mut().register(addr, data);
            }
            done(dev, r, out)
        }
        Instruction::Action => {
            let mut buf = [0u8; super::MEMORY_SIZE];
            let r = match dev.memory_mut().take_registered() {
                None => Err(ErrorNumber::Instruction),
                Some((addr, data)) => {
                    let n = data.len();
                    buf[..n].copy_from_slice(data);
                    do_write(dev, addr, &buf[..n])
                }
            };
            done(dev, r, out)
        }
        Instruction::FactoryReset(option) => {
            if bcast {
                return Ok(Reply::None);
            }
            let locked = dev.memory().eeprom_locked();
            let r = if locked { Err(ErrorNumber::Access) } else { Ok(()) };
            let reply = done(dev, r, out)?;
            if !locked {
                dev.on_factory_reset(option);
            }
            Ok(reply)
        }
        Instruction::Reboot => {
            let reply = done(dev, Ok(()), out)?;
            dev.on_reboot();
            Ok(reply)
        }
        Instruction::Clear { option } => {
            let r = dev.on_clear(option);
            done(dev, r, out)
        }
        Instruction::ControlTableBackup(op) => {
            let r = dev.on_backup(op);
            done(dev, r, out)
        }
        Instruction::SyncRead { addr, len, ids } => match ids.iter().position(|&i| i == me) {
            Some(k) if bcast && srl >= 1 => read_reply(dev, addr, len, Some(k), out),
            _ => Ok(Reply::None),
        },
        Instruction::FastSyncRead { addr, len, ids } => match ids.iter().position(|&i| i == me) {
            Some(k) if bcast && srl >= 1 => fast_block(dev, addr, len, k, out),
            _ => Ok(Reply::None),
        },
        Instruction::BulkRead(b) => match b.entries().enumerate().find(|(_, e)| e.0 == me) {
            Some((k, (_, addr, len))) if bcast && srl >= 1 => {
                read_reply(dev, addr, len, Some(k), out)
            }
            _ => Ok(Reply::None),
        },
        Instruction::FastBulkRead(b) => match b.entries().enumerate().find(|(_, e)| e.0 == me) {
            Some((k, (_, addr, len))) if bcast && srl >= 1 => fast_block(dev, addr, len, k, out),
            _ => Ok(Reply::None),
        },
        Instruction::SyncWrite(s) => {
            if let Some(data) = s.data_for(me) {
                // Group writes never reply; a failed one leaves memory untouched.
                let _ = do_write(dev, s.addr, data);
            }
            Ok(Reply::None)
        }
        Instruction::BulkWrite(b) => {
            if let Some((_, addr, data)) = b.entries().find(|e| e.0 == me) {
                let _ = do_write(dev, addr, data);
            }
            Ok(Reply::None)
        }
    }
}

/// The reply to an instruction addressed to `id` that arrived with a bad CRC: a CRC Error
/// status if it was addressed to this device (not broadcast) and Status Return Level is 2.
/// Whether a bus model sends it is the bus model's choice.
pub fn crc_error_reply<D: Device + ?Sized>(
    dev: &D,
    id: u8,
    out: &mut [u8],
) -> Result<Reply, EncodeError> {
    let me = dev.memory().id();
    if id != me || dev.memory().status_return_level() < 2 {
        return Ok(Reply::None);
    }
    status(dev, me, Some(ErrorNumber::Crc), &[], None, out)
}
