//! Packet encoders into a caller-provided buffer: a streaming [`PacketWriter`] (stuffs as it
//! writes, then sets Length and CRC) and one function per instruction of the reference plus
//! status packets. Owns framing on the way out; parsing belongs to `decoder`/`instruction`.
//!
//! Every function returns the number of bytes written, or [`EncodeError::BufferTooSmall`]
//! naming the size the packet needs.

use crate::crc;
use crate::error::EncodeError;
use crate::instruction::{code, BackupOp, FactoryResetOption, BACKUP_MAGIC, CLEAR_MAGIC};
use crate::status::StatusError;
use crate::stuffing::Stuffer;
use crate::{BROADCAST_ID, HEADER, PREFIX_LEN, STATUS_INST};

/// Writes one packet: header and ID on creation, body bytes (stuffed unless created with
/// [`PacketWriter::unstuffed`]) with `push`/`extend`, Length and CRC on `finish`. Errors latch:
/// the writer keeps counting so the final error names the full size needed.
pub struct PacketWriter<'b> {
    buf: &'b mut [u8],
    pos: usize,
    stuffer: Option<Stuffer>,
}

impl<'b> PacketWriter<'b> {
    /// Starts a stuffed packet to/from `id`.
    pub fn new(buf: &'b mut [u8], id: u8) -> Self {
        Self::start(buf, id, Some(Stuffer::new()))
    }

    /// Starts a packet whose body is not stuffed (Fast Sync/Bulk Read replies).
    pub fn unstuffed(buf: &'b mut [u8], id: u8) -> Self {
        Self::start(buf, id, None)
    }

    fn start(buf: &'b mut [u8], id: u8, stuffer: Option<Stuffer>) -> Self {
        let mut w = PacketWriter { buf, pos: 0, stuffer: None };
        for b in HEADER {
            w.raw(b);
        }
        w.raw(id);
        w.raw(0);
        w.raw(0);
        w.stuffer = stuffer;
        w
    }

    #[inline]
    fn raw(&mut self, b: u8) {
        if let Some(slot) = self.buf.get_mut(self.pos) {
            *slot = b;
        }
        self.pos += 1;
    }

    /// Appends one body byte.
    #[inline]
    pub fn push(&mut self, b: u8) {
        self.raw(b);
        if let Some(s) = self.stuffer.as_mut() {
            if s.push(b) {
                self.raw(0xFD);
            }
        }
    }

    /// Appends body bytes.
    pub fn extend(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.push(b);
        }
    }

    /// Appends a little-endian u16.
    pub fn u16(&mut self, v: u16) {
        self.extend(&v.to_le_bytes());
    }

    /// Bytes written so far (header included), counting past the buffer's end.
    pub fn len(&self) -> usize {
        self.pos
    }

    /// True before any byte is written (never, in practice: the header is written on creation).
    pub fn is_empty(&self) -> bool {
        self.pos == 0
    }

    /// Sets Length, appends the CRC and returns the packet's total size.
    pub fn finish(self) -> Result<usize, EncodeError> {
        let total = self.pos + 2;
        let len = total - PREFIX_LEN;
        if len > u16::MAX as usize {
            return Err(EncodeError::TooLong { len });
        }
        if total > self.buf.len() {
            return Err(EncodeError::BufferTooSmall { needed: total, capacity: self.buf.len() });
        }
        self.buf[5..7].copy_from_slice(&(len as u16).to_le_bytes());
        let c = crc::crc16(&self.buf[..self.pos]);
        self.buf[self.pos..total].copy_from_slice(&c.to_le_bytes());
        Ok(total)
    }
}

fn simple(buf: &mut [u8], id: u8, inst: u8, params: &[u8]) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, id);
    w.push(inst);
    w.extend(params);
    w.finish()
}

/// Ping (0x01). `id` may be [`BROADCAST_ID`].
pub fn ping(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    simple(buf, id, code::PING, &[])
}

/// Read (0x02) `len` bytes from `addr`.
pub fn read(buf: &mut [u8], id: u8, addr: u16, len: u16) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, id);
    w.push(code::READ);
    w.u16(addr);
    w.u16(len);
    w.finish()
}

fn addr_data(
    buf: &mut [u8],
    id: u8,
    inst: u8,
    addr: u16,
    data: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, id);
    w.push(inst);
    w.u16(addr);
    w.extend(data);
    w.finish()
}

/// Write (0x03) `data` at `addr`.
pub fn write(buf: &mut [u8], id: u8, addr: u16, data: &[u8]) -> Result<usize, EncodeError> {
    addr_data(buf, id, code::WRITE, addr, data)
}

/// Reg Write (0x04): a write held until Action.
pub fn reg_write(buf: &mut [u8], id: u8, addr: u16, data: &[u8]) -> Result<usize, EncodeError> {
    addr_data(buf, id, code::REG_WRITE, addr, data)
}

/// Action (0x05): perform the registered write.
pub fn action(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    simple(buf, id, code::ACTION, &[])
}

/// Factory Reset (0x06).
pub fn factory_reset(
    buf: &mut [u8],
    id: u8,
    option: FactoryResetOption,
) -> Result<usize, EncodeError> {
    simple(buf, id, code::FACTORY_RESET, &[option as u8])
}

/// Reboot (0x08).
pub fn reboot(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    simple(buf, id, code::REBOOT, &[])
}

/// Clear (0x10) with option `01` (reset the multi-turn Present Position) and the magic word.
pub fn clear(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, id);
    w.push(code::CLEAR);
    w.push(0x01);
    w.extend(&CLEAR_MAGIC);
    w.finish()
}

/// Control Table Backup (0x20): store or restore, with the magic word.
pub fn backup(buf: &mut [u8], id: u8, op: BackupOp) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, id);
    w.push(code::BACKUP);
    w.push(op as u8);
    w.extend(&BACKUP_MAGIC);
    w.finish()
}

fn group_read(
    buf: &mut [u8],
    inst: u8,
    addr: u16,
    len: u16,
    ids: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, BROADCAST_ID);
    w.push(inst);
    w.u16(addr);
    w.u16(len);
    w.extend(ids);
    w.finish()
}

/// Sync Read (0x82): `len` bytes at `addr` from each of `ids`, replies in that order.
pub fn sync_read(buf: &mut [u8], addr: u16, len: u16, ids: &[u8]) -> Result<usize, EncodeError> {
    group_read(buf, code::SYNC_READ, addr, len, ids)
}

/// Fast Sync Read (0x8A): as Sync Read, answered by one packet from ID 0xFE.
pub fn fast_sync_read(
    buf: &mut [u8],
    addr: u16,
    len: u16,
    ids: &[u8],
) -> Result<usize, EncodeError> {
    group_read(buf, code::FAST_SYNC_READ, addr, len, ids)
}

/// Sync Write (0x83): the same `len` bytes at `addr` of each device, `(id, data)` entries.
pub fn sync_write(
    buf: &mut [u8],
    addr: u16,
    len: u16,
    entries: &[(u8, &[u8])],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, BROADCAST_ID);
    w.push(code::SYNC_WRITE);
    w.u16(addr);
    w.u16(len);
    for &(id, data) in entries {
        if data.len() != len as usize {
            return Err(EncodeError::DataLength { id, expected: len as usize, got: data.len() });
        }
        w.push(id);
        w.extend(data);
    }
    w.finish()
}

fn bulk_read_with(
    buf: &mut [u8],
    inst: u8,
    entries: &[(u8, u16, u16)],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, BROADCAST_ID);
    w.push(inst);
    for &(id, addr, len) in entries {
        w.push(id);
        w.u16(addr);
        w.u16(len);
    }
    w.finish()
}

/// Bulk Read (0x92): `(id, addr, len)` entries, replies in that order.
pub fn bulk_read(buf: &mut [u8], entries: &[(u8, u16, u16)]) -> Result<usize, EncodeError> {
    bulk_read_with(buf, code::BULK_READ, entries)
}

/// Fast Bulk Read (0x9A): as Bulk Read, answered by one packet from ID 0xFE.
pub fn fast_bulk_read(buf: &mut [u8], entries: &[(u8, u16, u16)]) -> Result<usize, EncodeError> {
    bulk_read_with(buf, code::FAST_BULK_READ, entries)
}

/// Bulk Write (0x93): `(id, addr, data)` entries, each with its own address and length.
pub fn bulk_write(buf: &mut [u8], entries: &[(u8, u16, &[u8])]) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, BROADCAST_ID);
    w.push(code::BULK_WRITE);
    for &(id, addr, data) in entries {
        let len =
            u16::try_from(data.len()).map_err(|_| EncodeError::TooLong { len: data.len() })?;
        w.push(id);
        w.u16(addr);
        w.u16(len);
        w.extend(data);
    }
    w.finish()
}

/// A status packet (INST 0x55) from `id` with the ERR byte and parameters.
pub fn status(
    buf: &mut [u8],
    id: u8,
    error: StatusError,
    params: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::new(buf, id);
    w.push(STATUS_INST);
    w.push(error.to_byte());
    w.extend(params);
    w.finish()
}
