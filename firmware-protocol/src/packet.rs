//! Decoded packets as borrowed views into the decoder's buffer: instruction packets (host to
//! device), status packets (device to host) and Fast Sync/Bulk Read replies (one packet from
//! 0xFE holding per-device blocks). Owns only the shapes; producing them is `decoder`'s job.

use crate::error::ParseError;
use crate::fast::FastStatus;
use crate::instruction::Instruction;
use crate::status::StatusError;

/// One decoded packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packet<'a> {
    /// An instruction (INST != 0x55): what a device receives, or a half-duplex echo on the host.
    Instruction(InstructionPacket<'a>),
    /// A status packet from one device.
    Status(StatusPacket<'a>),
    /// A Fast Sync/Bulk Read reply (status from ID 0xFE); split it with [`FastStatus::blocks`].
    FastStatus(FastStatus<'a>),
}

impl Packet<'_> {
    /// The packet's ID field.
    pub fn id(&self) -> u8 {
        match self {
            Packet::Instruction(p) => p.id,
            Packet::Status(p) => p.id,
            Packet::FastStatus(_) => crate::BROADCAST_ID,
        }
    }
}

/// An instruction packet: ID, INST code and unstuffed parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InstructionPacket<'a> {
    pub id: u8,
    pub code: u8,
    pub params: &'a [u8],
}

impl<'a> InstructionPacket<'a> {
    /// Parses the parameters into a typed [`Instruction`].
    pub fn instruction(&self) -> Result<Instruction<'a>, ParseError> {
        Instruction::parse(self.code, self.params)
    }
}

/// A status packet: ID, ERR byte and unstuffed parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StatusPacket<'a> {
    pub id: u8,
    pub error: StatusError,
    pub params: &'a [u8],
}
