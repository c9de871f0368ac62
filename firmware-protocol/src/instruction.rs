//! Instructions as typed, borrowed views of a packet's parameters: the INST codes, parsing
//! parameters into an [`Instruction`] (no allocation; group entries are iterated in place) and
//! encoding one back. Owns parameter layouts; framing is `encode`'s and `decoder`'s.

use crate::encode::{self, PacketWriter};
use crate::error::{EncodeError, ParseError};
use crate::BROADCAST_ID;

/// INST codes of Protocol 2.0.
pub mod code {
    pub const PING: u8 = 0x01;
    pub const READ: u8 = 0x02;
    pub const WRITE: u8 = 0x03;
    pub const REG_WRITE: u8 = 0x04;
    pub const ACTION: u8 = 0x05;
    pub const FACTORY_RESET: u8 = 0x06;
    pub const REBOOT: u8 = 0x08;
    pub const CLEAR: u8 = 0x10;
    pub const BACKUP: u8 = 0x20;
    pub const STATUS: u8 = 0x55;
    pub const SYNC_READ: u8 = 0x82;
    pub const SYNC_WRITE: u8 = 0x83;
    pub const FAST_SYNC_READ: u8 = 0x8A;
    pub const BULK_READ: u8 = 0x92;
    pub const BULK_WRITE: u8 = 0x93;
    pub const FAST_BULK_READ: u8 = 0x9A;
}

/// The magic word after Clear's option byte.
pub const CLEAR_MAGIC: [u8; 4] = [0x44, 0x58, 0x4C, 0x22];
/// The magic word after Control Table Backup's operation byte ("CTRL").
pub const BACKUP_MAGIC: [u8; 4] = [0x43, 0x54, 0x52, 0x4C];

/// What Factory Reset resets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum FactoryResetOption {
    /// `FF`: everything, ID and baud rate included.
    All = 0xFF,
    /// `01`: everything but the ID.
    ExceptId = 0x01,
    /// `02`: everything but the ID and the baud rate.
    ExceptIdAndBaud = 0x02,
}

/// Control Table Backup operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum BackupOp {
    /// `01`: store the control table.
    Store = 0x01,
    /// `02`: restore the stored control table.
    Restore = 0x02,
}

/// Sync Write parameters: `len` bytes at `addr` for each `(id, data)` entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncWrite<'a> {
    pub addr: u16,
    pub len: u16,
    raw: &'a [u8],
}

impl<'a> SyncWrite<'a> {
    /// The `(id, data)` entries in packet order.
    pub fn entries(&self) -> impl Iterator<Item = (u8, &'a [u8])> + 'a {
        self.raw.chunks_exact(self.len as usize + 1).map(|c| (c[0], &c[1..]))
    }
    /// The data for `id`, if the packet has an entry for it.
    pub fn data_for(&self, id: u8) -> Option<&'a [u8]> {
        self.entries().find(|e| e.0 == id).map(|e| e.1)
    }
}

/// Bulk Read / Fast Bulk Read parameters: `(id, addr, len)` entries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkRead<'a> {
    raw: &'a [u8],
}

impl<'a> BulkRead<'a> {
    /// The `(id, addr, len)` entries in request (= reply) order.
    pub fn entries(&self) -> impl Iterator<Item = (u8, u16, u16)> + 'a {
        self.raw
            .chunks_exact(5)
            .map(|c| (c[0], u16::from_le_bytes([c[1], c[2]]), u16::from_le_bytes([c[3], c[4]])))
    }
    /// Number of entries.
    pub fn count(&self) -> usize {
        self.raw.len() / 5
    }
}

/// Bulk Write parameters: `(id, addr, data)` entries of their own lengths.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkWrite<'a> {
    raw: &'a [u8],
}

impl<'a> BulkWrite<'a> {
    /// The `(id, addr, data)` entries in packet order.
    pub fn entries(&self) -> BulkWriteIter<'a> {
        BulkWriteIter { rest: self.raw }
    }
}

/// Iterator over Bulk Write entries (validated at parse time).
#[derive(Clone, Debug)]
pub struct BulkWriteIter<'a> {
    rest: &'a [u8],
}

impl<'a> Iterator for BulkWriteIter<'a> {
    type Item = (u8, u16, &'a [u8]);
    fn next(&mut self) -> Option<Self::Item> {
        let r = self.rest;
        if r.len() < 5 {
            return None;
        }
        let len = u16::from_le_bytes([r[3], r[4]]) as usize;
        let data = r.get(5..5 + len)?;
        self.rest = &r[5 + len..];
        Some((r[0], u16::from_le_bytes([r[1], r[2]]), data))
    }
}

/// A parsed instruction, borrowing the packet's (unstuffed) parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Instruction<'a> {
    Ping,
    Read {
        addr: u16,
        len: u16,
    },
    Write {
        addr: u16,
        data: &'a [u8],
    },
    RegWrite {
        addr: u16,
        data: &'a [u8],
    },
    Action,
    FactoryReset(FactoryResetOption),
    Reboot,
    /// Clear with its option byte (01: reset multi-turn position).
    Clear {
        option: u8,
    },
    ControlTableBackup(BackupOp),
    SyncRead {
        addr: u16,
        len: u16,
        ids: &'a [u8],
    },
    FastSyncRead {
        addr: u16,
        len: u16,
        ids: &'a [u8],
    },
    SyncWrite(SyncWrite<'a>),
    BulkRead(BulkRead<'a>),
    FastBulkRead(BulkRead<'a>),
    BulkWrite(BulkWrite<'a>),
}

fn le16(p: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([p[at], p[at + 1]])
}

impl<'a> Instruction<'a> {
    /// Parses the parameters of an instruction packet with INST `code`.
    pub fn parse(inst: u8, p: &'a [u8]) -> Result<Self, ParseError> {
        let bad = ParseError::BadParams { code: inst, len: p.len() };
        let exact = |n: usize| if p.len() == n { Ok(()) } else { Err(bad) };
        Ok(match inst {
            code::PING => {
                exact(0)?;
                Instruction::Ping
            }
            code::READ => {
                exact(4)?;
                Instruction::Read { addr: le16(p, 0), len: le16(p, 2) }
            }
            code::WRITE | code::REG_WRITE => {
                if p.len() < 3 {
                    return Err(bad);
                }
                let (addr, data) = (le16(p, 0), &p[2..]);
                if inst == code::WRITE {
                    Instruction::Write { addr, data }
                } else {
                    Instruction::RegWrite { addr, data }
                }
            }
            code::ACTION => {
                exact(0)?;
                Instruction::Action
            }
            code::FACTORY_RESET => {
                exact(1)?;
                Instruction::FactoryReset(match p[0] {
                    0xFF => FactoryResetOption::All,
                    0x01 => FactoryResetOption::ExceptId,
                    0x02 => FactoryResetOption::ExceptIdAndBaud,
                    _ => return Err(ParseError::BadValue { code: inst }),
                })
            }
            code::REBOOT => {
                exact(0)?;
                Instruction::Reboot
            }
            code::CLEAR => {
                exact(5)?;
                if p[1..] != CLEAR_MAGIC {
                    return Err(ParseError::BadValue { code: inst });
                }
                Instruction::Clear { option: p[0] }
            }
            code::BACKUP => {
                exact(5)?;
                let op = match p[0] {
                    0x01 => BackupOp::Store,
                    0x02 => BackupOp::Restore,
                    _ => return Err(ParseError::BadValue { code: inst }),
                };
                if p[1..] != BACKUP_MAGIC {
                    return Err(ParseError::BadValue { code: inst });
                }
                Instruction::ControlTableBackup(op)
            }
            code::SYNC_READ | code::FAST_SYNC_READ => {
                if p.len() < 5 {
                    return Err(bad);
                }
                let (addr, len, ids) = (le16(p, 0), le16(p, 2), &p[4..]);
                if inst == code::SYNC_READ {
                    Instruction::SyncRead { addr, len, ids }
                } else {
                    Instruction::FastSyncRead { addr, len, ids }
                }
            }
            code::SYNC_WRITE => {
                if p.len() < 4 {
                    return Err(bad);
                }
                let (addr, len, raw) = (le16(p, 0), le16(p, 2), &p[4..]);
                if len == 0 || raw.is_empty() || raw.len() % (len as usize + 1) != 0 {
                    return Err(bad);
                }
                Instruction::SyncWrite(SyncWrite { addr, len, raw })
            }
            code::BULK_READ | code::FAST_BULK_READ => {
                if p.is_empty() || p.len() % 5 != 0 {
                    return Err(bad);
                }
                let b = BulkRead { raw: p };
                if inst == code::BULK_READ {
                    Instruction::BulkRead(b)
                } else {
                    Instruction::FastBulkRead(b)
                }
            }
            code::BULK_WRITE => {
                let mut rest = p;
                if rest.is_empty() {
                    return Err(bad);
                }
                while !rest.is_empty() {
                    if rest.len() < 5 {
                        return Err(bad);
                    }
                    let len = le16(rest, 3) as usize;
                    if len == 0 || rest.len() < 5 + len {
                        return Err(bad);
                    }
                    rest = &rest[5 + len..];
                }
                Instruction::BulkWrite(BulkWrite { raw: p })
            }
            other => return Err(ParseError::UnknownInstruction(other)),
        })
    }

    /// The INST code of this instruction.
    pub fn code(&self) -> u8 {
        match self {
            Instruction::Ping => code::PING,
            Instruction::Read { .. } => code::READ,
            Instruction::Write { .. } => code::WRITE,
            Instruction::RegWrite { .. } => code::REG_WRITE,
            Instruction::Action => code::ACTION,
            Instruction::FactoryReset(_) => code::FACTORY_RESET,
            Instruction::Reboot => code::REBOOT,
            Instruction::Clear { .. } => code::CLEAR,
            Instruction::ControlTableBackup(_) => code::BACKUP,
            Instruction::SyncRead { .. } => code::SYNC_READ,
            Instruction::FastSyncRead { .. } => code::FAST_SYNC_READ,
            Instruction::SyncWrite(_) => code::SYNC_WRITE,
            Instruction::BulkRead(_) => code::BULK_READ,
            Instruction::FastBulkRead(_) => code::FAST_BULK_READ,
            Instruction::BulkWrite(_) => code::BULK_WRITE,
        }
    }

    /// True for the instructions that produce replies to a broadcast (Ping and the group reads).
    pub fn replies_to_broadcast(&self) -> bool {
        matches!(
            self,
            Instruction::Ping
                | Instruction::SyncRead { .. }
                | Instruction::FastSyncRead { .. }
                | Instruction::BulkRead(_)
                | Instruction::FastBulkRead(_)
        )
    }

    /// Encodes this instruction to `id` into `buf`. Group instructions always go to the
    /// broadcast ID, whatever `id` says.
    pub fn encode(&self, id: u8, buf: &mut [u8]) -> Result<usize, EncodeError> {
        let group = |buf: &mut [u8], inst: u8, head: &[u8], raw: &[u8]| {
            let mut w = PacketWriter::new(buf, BROADCAST_ID);
            w.push(inst);
            w.extend(head);
            w.extend(raw);
            w.finish()
        };
        match *self {
            Instruction::Ping => encode::ping(buf, id),
            Instruction::Read { addr, len } => encode::read(buf, id, addr, len),
            Instruction::Write { addr, data } => encode::write(buf, id, addr, data),
            Instruction::RegWrite { addr, data } => encode::reg_write(buf, id, addr, data),
            Instruction::Action => encode::action(buf, id),
            Instruction::FactoryReset(o) => encode::factory_reset(buf, id, o),
            Instruction::Reboot => encode::reboot(buf, id),
            Instruction::Clear { option } => {
                let mut w = PacketWriter::new(buf, id);
                w.push(code::CLEAR);
                w.push(option);
                w.extend(&CLEAR_MAGIC);
                w.finish()
            }
            Instruction::ControlTableBackup(op) => encode::backup(buf, id, op),
            Instruction::SyncRead { addr, len, ids } => encode::sync_read(buf, addr, len, ids),
            Instruction::FastSyncRead { addr, len, ids } => {
                encode::fast_sync_read(buf, addr, len, ids)
            }
            Instruction::SyncWrite(s) => {
                let mut head = [0u8; 4];
                head[..2].copy_from_slice(&s.addr.to_le_bytes());
                head[2..].copy_from_slice(&s.len.to_le_bytes());
                group(buf, code::SYNC_WRITE, &head, s.raw)
            }
            Instruction::BulkRead(b) => group(buf, code::BULK_READ, &[], b.raw),
            Instruction::FastBulkRead(b) => group(buf, code::FAST_BULK_READ, &[], b.raw),
            Instruction::BulkWrite(b) => group(buf, code::BULK_WRITE, &[], b.raw),
        }
    }
}
