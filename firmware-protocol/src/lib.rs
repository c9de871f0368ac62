//! gonio-protocol: the ROBOTIS Dynamixel Protocol 2.0 wire format for both sides of the bus —
//! CRC, byte stuffing, packet encoders, a byte-at-a-time decoder, control tables as data, unit
//! conversions and a device-side instruction handler. It knows nothing of tokio, files or time.
//!
//! `#![no_std]` without the default `std` feature; the codec never allocates.
//!
//! Host side: build packets with [`encode`], feed received bytes to a [`Decoder`], split Fast
//! Sync/Bulk Read replies with [`FastStatus::blocks`]. Device side: implement [`device::Device`]
//! over a [`device::Memory`] and answer each decoded instruction with [`device::handle`]; a bus
//! assembles Fast replies with [`FastReplyAssembler`].
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

pub mod crc;
pub mod decoder;
pub mod device;
pub mod encode;
pub mod error;
pub mod fast;
pub mod instruction;
pub mod length;
pub mod packet;
pub mod status;
pub mod stuffing;
pub mod table;
pub mod units;

pub use decoder::Decoder;
pub use error::{DecodeError, EncodeError, ParseError};
pub use fast::{FastBlock, FastReplyAssembler, FastStatus};
pub use instruction::{BackupOp, FactoryResetOption, Instruction};
pub use packet::{InstructionPacket, Packet, StatusPacket};
pub use status::{ErrorNumber, StatusError};

/// The four bytes that open every packet: `FF FF FD` and the reserved `00`.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The broadcast ID.
pub const BROADCAST_ID: u8 = 0xFE;
/// The largest ID a device may have.
pub const MAX_DEVICE_ID: u8 = 252;
/// Bytes of a packet that the Length field does not count (header, ID, Length).
pub const PREFIX_LEN: usize = 7;
/// The INST byte of a status packet.
pub const STATUS_INST: u8 = 0x55;
