//! Fast Sync Read / Fast Bulk Read replies: one status packet from 0xFE holding, per device
//! in request order, `ERR, ID, data…, CRC` where each CRC is the running CRC of the packet from
//! its first header byte through that block. Owns splitting a reply into checked blocks (host)
//! and assembling one from devices' blocks (bus / simulator). Not stuffed.

use crate::crc;
use crate::error::{DecodeError, EncodeError};
use crate::instruction::Instruction;
use crate::length::fast_block_len;
use crate::status::StatusError;
use crate::{BROADCAST_ID, HEADER, PREFIX_LEN, STATUS_INST};

/// Offset of the first block in a Fast reply (after header, ID, Length, INST).
const FIRST_BLOCK: usize = PREFIX_LEN + 1;

/// A Fast Sync/Bulk Read reply whose packet CRC has been checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastStatus<'a> {
    packet: &'a [u8],
}

/// One device's block of a Fast reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastBlock<'a> {
    pub id: u8,
    pub error: StatusError,
    pub data: &'a [u8],
}

impl<'a> FastStatus<'a> {
    /// Wraps a whole CRC-checked packet (header through CRC).
    pub(crate) fn new(packet: &'a [u8]) -> Self {
        FastStatus { packet }
    }

    /// Checks a whole received Fast reply (header, ID 0xFE, INST 0x55, Length, packet CRC), for
    /// callers that kept the bytes of a packet the decoder produced.
    pub fn parse(packet: &'a [u8]) -> Result<Self, DecodeError> {
        if packet.len() < FIRST_BLOCK + 2 || packet[..4] != HEADER {
            return Err(DecodeError::BlockLayout {
                expected: FIRST_BLOCK + 2,
                actual: packet.len(),
            });
        }
        if packet[4] != BROADCAST_ID || packet[7] != STATUS_INST {
            return Err(DecodeError::BadId(packet[4]));
        }
        let len = u16::from_le_bytes([packet[5], packet[6]]);
        if PREFIX_LEN + len as usize != packet.len() {
            return Err(DecodeError::BlockLayout {
                expected: PREFIX_LEN + len as usize,
                actual: packet.len(),
            });
        }
        let n = packet.len();
        let computed = crc::crc16(&packet[..n - 2]);
        let received = u16::from_le_bytes([packet[n - 2], packet[n - 1]]);
        if computed != received {
            return Err(DecodeError::Crc { id: BROADCAST_ID, computed, received });
        }
        Ok(FastStatus { packet })
    }

    /// The whole packet as received.
    pub fn bytes(&self) -> &'a [u8] {
        self.packet
    }

    /// Bytes of blocks (ERR through the last CRC).
    pub fn block_bytes(&self) -> usize {
        self.packet.len().saturating_sub(FIRST_BLOCK)
    }

    /// Splits the reply into blocks whose data lengths are `lens` (request order: the Fast Sync
    /// Read length for each ID, or each Fast Bulk Read entry's length). Every running CRC is
    /// checked; the sizes must add up to the packet exactly, else the first item is
    /// [`DecodeError::BlockLayout`].
    pub fn blocks<I>(&self, lens: I) -> FastBlocks<'a, I::IntoIter>
    where
        I: IntoIterator<Item = u16>,
        I::IntoIter: Clone,
    {
        let lens = lens.into_iter();
        let expected: usize = lens.clone().map(|l| fast_block_len(l as usize)).sum();
        let layout_ok = expected == self.block_bytes();
        FastBlocks {
            packet: self.packet,
            lens,
            pos: FIRST_BLOCK,
            crc: crc::crc16(&self.packet[..FIRST_BLOCK.min(self.packet.len())]),
            index: 0,
            layout: if layout_ok { None } else { Some((expected, self.block_bytes())) },
            done: false,
        }
    }

    /// Blocks of a Fast Sync Read of `len` bytes from `count` devices.
    pub fn sync_blocks(&self, len: u16, count: usize) -> FastBlocks<'a, core::iter::RepeatN<u16>> {
        self.blocks(core::iter::repeat_n(len, count))
    }
}

/// Iterator over checked Fast reply blocks; yields an error once and stops after one.
#[derive(Clone, Debug)]
pub struct FastBlocks<'a, I> {
    packet: &'a [u8],
    lens: I,
    pos: usize,
    crc: u16,
    index: usize,
    layout: Option<(usize, usize)>,
    done: bool,
}

impl<'a, I: Iterator<Item = u16>> Iterator for FastBlocks<'a, I> {
    type Item = Result<FastBlock<'a>, DecodeError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if let Some((expected, actual)) = self.layout.take() {
            self.done = true;
            return Some(Err(DecodeError::BlockLayout { expected, actual }));
        }
        let len = self.lens.next()? as usize;
        let (p, at) = (self.packet, self.pos);
        let end = at + 2 + len;
        let (Some(body), Some(tail)) = (p.get(at..end), p.get(end..end + 2)) else {
            self.done = true;
            return Some(Err(DecodeError::BlockLayout { expected: end + 2, actual: p.len() }));
        };
        // Running CRC: previous state continued over this block's ERR, ID and data.
        let computed = crc::update(self.crc, body);
        let received = u16::from_le_bytes([tail[0], tail[1]]);
        let index = self.index;
        self.index += 1;
        if computed != received {
            self.done = true;
            return Some(Err(DecodeError::BlockCrc { index, id: body[1], computed, received }));
        }
        self.crc = crc::update(computed, tail);
        self.pos = end + 2;
        Some(Ok(FastBlock {
            id: body[1],
            error: StatusError::from_byte(body[0]),
            data: &body[2..],
        }))
    }
}

/// Block bytes (ERR, ID, data, CRC for each device) of a Fast Sync Read reply.
pub fn fast_sync_block_bytes(count: usize, len: u16) -> usize {
    count * fast_block_len(len as usize)
}

/// Builds a Fast reply into a caller buffer: the bus knows from the request how many block
/// bytes will come, so Length is set first and each block's running CRC is written as the
/// block is pushed (in request order).
pub struct FastReplyAssembler<'b> {
    buf: &'b mut [u8],
    pos: usize,
    end: usize,
    crc: u16,
}

impl<'b> FastReplyAssembler<'b> {
    /// Starts a reply whose blocks total `block_bytes` (Σ over devices of 4 + data length).
    pub fn new(buf: &'b mut [u8], block_bytes: usize) -> Result<Self, EncodeError> {
        let len = 1 + block_bytes;
        if len > u16::MAX as usize {
            return Err(EncodeError::TooLong { len });
        }
        let end = PREFIX_LEN + len;
        if buf.len() < end {
            return Err(EncodeError::BufferTooSmall { needed: end, capacity: buf.len() });
        }
        buf[..4].copy_from_slice(&HEADER);
        buf[4] = BROADCAST_ID;
        buf[5..7].copy_from_slice(&(len as u16).to_le_bytes());
        buf[7] = STATUS_INST;
        let crc = crc::crc16(&buf[..FIRST_BLOCK]);
        Ok(FastReplyAssembler { buf, pos: FIRST_BLOCK, end, crc })
    }

    /// Starts the reply to a Fast Sync Read or Fast Bulk Read instruction (all listed devices
    /// answering). Other instructions have no Fast reply: `Ok(None)`.
    pub fn for_request(
        buf: &'b mut [u8],
        inst: &Instruction<'_>,
    ) -> Result<Option<Self>, EncodeError> {
        let bytes = match inst {
            Instruction::FastSyncRead { len, ids, .. } => fast_sync_block_bytes(ids.len(), *len),
            Instruction::FastBulkRead(b) => b.entries().map(|e| fast_block_len(e.2 as usize)).sum(),
            _ => return Ok(None),
        };
        Self::new(buf, bytes).map(Some)
    }

    /// Appends one device's block from its parts.
    pub fn push(&mut self, error: StatusError, id: u8, data: &[u8]) -> Result<(), EncodeError> {
        let need = self.pos + 4 + data.len();
        if need > self.end {
            return Err(EncodeError::FastLayout {
                expected: self.end - FIRST_BLOCK,
                got: need - FIRST_BLOCK,
            });
        }
        self.buf[self.pos] = error.to_byte();
        self.buf[self.pos + 1] = id;
        self.buf[self.pos + 2..self.pos + 2 + data.len()].copy_from_slice(data);
        let body_end = self.pos + 2 + data.len();
        self.crc = crc::update(self.crc, &self.buf[self.pos..body_end]);
        self.buf[body_end..body_end + 2].copy_from_slice(&self.crc.to_le_bytes());
        self.crc = crc::update(self.crc, &self.buf[body_end..body_end + 2]);
        self.pos = body_end + 2;
        Ok(())
    }

    /// Appends a block as a device handler produced it: `ERR, ID, data…` (no CRC).
    pub fn push_block(&mut self, block: &[u8]) -> Result<(), EncodeError> {
        match block {
            [err, id, data @ ..] => self.push(StatusError::from_byte(*err), *id, data),
            _ => Err(EncodeError::FastLayout { expected: 2, got: block.len() }),
        }
    }

    /// Finishes the reply; all declared block bytes must have been pushed. Returns its size.
    pub fn finish(self) -> Result<usize, EncodeError> {
        if self.pos != self.end {
            return Err(EncodeError::FastLayout {
                expected: self.end - FIRST_BLOCK,
                got: self.pos - FIRST_BLOCK,
            });
        }
        Ok(self.end)
    }
}
