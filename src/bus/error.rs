//! Typed errors of the bus client: timeouts, corrupted replies, device error numbers and
//! latched hardware alerts with their bits decoded. Owns only the error vocabulary; deciding
//! what to retry is `client`'s job.

use gonio_protocol::table::x_series::hardware_error as hw;
use gonio_protocol::{DecodeError, EncodeError, ErrorNumber};
use std::fmt;
use std::time::Duration;

/// The bits of Hardware Error Status (address 70).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct HardwareErrorBits(pub u8);

impl HardwareErrorBits {
    /// 0x20: the load exceeded the motor's capacity for a while.
    pub fn overload(self) -> bool {
        self.0 & hw::OVERLOAD != 0
    }
    /// 0x10: electrical shock on the circuit, or insufficient power.
    pub fn electrical_shock(self) -> bool {
        self.0 & hw::ELECTRICAL_SHOCK != 0
    }
    /// 0x08: the motor encoder is not working.
    pub fn encoder(self) -> bool {
        self.0 & hw::ENCODER != 0
    }
    /// 0x04: internal temperature above the Temperature Limit.
    pub fn overheating(self) -> bool {
        self.0 & hw::OVERHEATING != 0
    }
    /// 0x01: input voltage outside the configured range.
    pub fn input_voltage(self) -> bool {
        self.0 & hw::INPUT_VOLTAGE != 0
    }
}

impl fmt::Display for HardwareErrorBits {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names = [
            (self.overload(), "overload"),
            (self.electrical_shock(), "electrical shock"),
            (self.encoder(), "encoder"),
            (self.overheating(), "overheating"),
            (self.input_voltage(), "input voltage"),
        ];
        let mut first = true;
        for (_, name) in names.iter().filter(|n| n.0) {
            if !first {
                f.write_str(", ")?;
            }
            f.write_str(name)?;
            first = false;
        }
        let other = self.0
            & !(hw::OVERLOAD
                | hw::ELECTRICAL_SHOCK
                | hw::ENCODER
                | hw::OVERHEATING
                | hw::INPUT_VOLTAGE);
        if other != 0 {
            if !first {
                f.write_str(", ")?;
            }
            write!(f, "unknown bits {other:#04x}")?;
            first = false;
        }
        if first {
            f.write_str("no bits set (Hardware Error Status unreadable or already cleared)")?;
        }
        write!(f, " [{:#04x}]", self.0)
    }
}

/// What went wrong on the bus. A failed read never yields a value.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// No (complete) reply in time, after every retry.
    #[error("no reply from {who} to {what} within {timeout:?} (tried {attempts} times)")]
    Timeout { who: Who, what: &'static str, timeout: Duration, attempts: u32 },
    /// Replies arrived but were corrupted (CRC, framing, wrong shape), after every retry.
    #[error("corrupted reply from {who} to {what} (tried {attempts} times): {source}")]
    Corrupt { who: Who, what: &'static str, attempts: u32, source: DecodeError },
    /// The reply had the wrong length for the request (after every retry).
    #[error("reply from ID {id} to {what} has {got} data bytes, expected {expected}")]
    Shape { id: u8, what: &'static str, expected: usize, got: usize },
    /// The device answered with an error number.
    #[error("device {id} refused {what}: {error}")]
    Device { id: u8, what: &'static str, error: ErrorNumber },
    /// The device has a latched hardware error (Alert bit); only REBOOT clears it.
    #[error("device {id} reports a hardware error: {bits}{}; REBOOT it to recover", .error.map(|e| format!(" (and answered {e})")).unwrap_or_default())]
    HardwareAlert { id: u8, bits: HardwareErrorBits, error: Option<ErrorNumber> },
    /// The request cannot be encoded (too long for the packet buffer, bad lengths).
    #[error("cannot encode {what}: {source}")]
    Encode { what: &'static str, source: EncodeError },
    /// The request itself is invalid (e.g. an ID listed twice in a group read).
    #[error("invalid {what}: {reason}")]
    Request { what: &'static str, reason: String },
    /// The transport failed.
    #[error("bus I/O error: {0}")]
    Io(#[from] std::io::Error),
}

impl BusError {
    /// The device ID the error is about, when there is one.
    pub fn id(&self) -> Option<u8> {
        match self {
            BusError::Timeout { who: Who::Id(id), .. }
            | BusError::Corrupt { who: Who::Id(id), .. } => Some(*id),
            BusError::Shape { id, .. }
            | BusError::Device { id, .. }
            | BusError::HardwareAlert { id, .. } => Some(*id),
            _ => None,
        }
    }
}

/// Who a reply was expected from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Who {
    Id(u8),
    /// A group read (Sync/Bulk Read or a Fast variant): the ID whose reply was missing first.
    Group {
        missing: u8,
    },
}

impl Who {
    /// The ID named.
    pub fn id(self) -> u8 {
        match self {
            Who::Id(id) | Who::Group { missing: id } => id,
        }
    }
}

impl fmt::Display for Who {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Who::Id(id) => write!(f, "ID {id}"),
            Who::Group { missing } => write!(f, "ID {missing} (in a group read)"),
        }
    }
}
