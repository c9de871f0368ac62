//! Typed errors of the codec: encoding into a caller buffer, decoding bytes from the bus and
//! parsing instruction parameters. Device-side error numbers (the status ERR byte) live in
//! `status`.

use thiserror::Error;

/// Why a packet could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum EncodeError {
    /// The caller's buffer is shorter than the packet.
    #[error("buffer too small: the packet needs {needed} bytes, the buffer holds {capacity}")]
    BufferTooSmall { needed: usize, capacity: usize },
    /// The body would exceed what the 16-bit Length field can count.
    #[error("packet too long: Length would be {len}, the field holds at most 65535")]
    TooLong { len: usize },
    /// A Sync Write entry's data is not the declared length.
    #[error("sync write entry for ID {id} has {got} data bytes, the header declares {expected}")]
    DataLength { id: u8, expected: usize, got: usize },
    /// A Fast reply was assembled with more or fewer block bytes than declared.
    #[error("fast reply blocks hold {got} bytes, {expected} were declared")]
    FastLayout { expected: usize, got: usize },
}

/// Why bytes from the bus were rejected. The decoder reports it and carries on with the next
/// header, so an error never ends a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// `FF FF FD` was followed by a reserved byte other than `00` (or the stuffing `FD`).
    #[error("reserved byte after the header is {0:#04x}, must be 0x00")]
    Reserved(u8),
    /// The ID byte is not 0–252 or 254 (broadcast).
    #[error("invalid packet ID {0:#04x} (valid: 0-252, 254)")]
    BadId(u8),
    /// The Length field is below what any packet needs.
    #[error("packet from ID {id}: Length {len} is below the minimum {min}")]
    LengthTooShort { id: u8, len: u16, min: u16 },
    /// The Length field exceeds the decoder's buffer bound.
    #[error("packet from ID {id}: Length {len} exceeds this decoder's bound of {max}")]
    TooLong { id: u8, len: u16, max: usize },
    /// The CRC in the packet does not match the bytes.
    #[error("CRC mismatch on packet from ID {id}: computed {computed:#06x}, packet carries {received:#06x}")]
    Crc { id: u8, computed: u16, received: u16 },
    /// A Fast Sync/Bulk Read block's running CRC does not match.
    #[error("fast reply block {index} (ID {id}): running CRC computed {computed:#06x}, block carries {received:#06x}")]
    BlockCrc { index: usize, id: u8, computed: u16, received: u16 },
    /// A Fast reply's size does not fit the block layout the request implies.
    #[error("fast reply carries {actual} block bytes, the request implies {expected}")]
    BlockLayout { expected: usize, actual: usize },
}

/// Why an instruction packet's parameters do not form a valid instruction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum ParseError {
    /// The INST byte names no Protocol 2.0 instruction.
    #[error("unknown instruction {0:#04x}")]
    UnknownInstruction(u8),
    /// The parameters have the wrong length or layout for the instruction.
    #[error("instruction {code:#04x}: {len} parameter bytes do not fit its layout")]
    BadParams { code: u8, len: usize },
    /// A fixed parameter (option byte or magic word) has the wrong value.
    #[error("instruction {code:#04x}: parameter value is not one the protocol defines")]
    BadValue { code: u8 },
}
