//! The status packet's ERR byte as a type: the Alert flag (bit 7, a latched hardware error —
//! read Hardware Error Status, address 70) and the error number in bits 0–6. Owns their
//! meaning and Display; the device handler decides which to send.

use core::fmt;

/// The error number of a status packet (bits 0–6 of ERR).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorNumber {
    /// 1: the instruction failed to process.
    ResultFail,
    /// 2: undefined instruction, or Action without Reg Write.
    Instruction,
    /// 3: the packet's CRC did not match.
    Crc,
    /// 4: the value written is outside the field's range.
    DataRange,
    /// 5: the data is shorter or longer than the field(s) require.
    DataLength,
    /// 6: the value written is outside a configured limit (e.g. position limits).
    DataLimit,
    /// 7: read-only or undefined address, or EEPROM written with torque on.
    Access,
    /// A number the protocol does not define (8–127).
    Unknown(u8),
}

impl ErrorNumber {
    /// The number as sent in bits 0–6.
    pub const fn code(self) -> u8 {
        match self {
            ErrorNumber::ResultFail => 1,
            ErrorNumber::Instruction => 2,
            ErrorNumber::Crc => 3,
            ErrorNumber::DataRange => 4,
            ErrorNumber::DataLength => 5,
            ErrorNumber::DataLimit => 6,
            ErrorNumber::Access => 7,
            ErrorNumber::Unknown(n) => n & 0x7F,
        }
    }

    /// The number for bits 0–6 of `code`; `None` for 0 (no error).
    pub const fn from_code(code: u8) -> Option<Self> {
        Some(match code & 0x7F {
            0 => return None,
            1 => ErrorNumber::ResultFail,
            2 => ErrorNumber::Instruction,
            3 => ErrorNumber::Crc,
            4 => ErrorNumber::DataRange,
            5 => ErrorNumber::DataLength,
            6 => ErrorNumber::DataLimit,
            7 => ErrorNumber::Access,
            n => ErrorNumber::Unknown(n),
        })
    }

    /// The e-manual's name for the error.
    pub const fn name(self) -> &'static str {
        match self {
            ErrorNumber::ResultFail => "Result Fail",
            ErrorNumber::Instruction => "Instruction Error",
            ErrorNumber::Crc => "CRC Error",
            ErrorNumber::DataRange => "Data Range Error",
            ErrorNumber::DataLength => "Data Length Error",
            ErrorNumber::DataLimit => "Data Limit Error",
            ErrorNumber::Access => "Access Error",
            ErrorNumber::Unknown(_) => "unknown error",
        }
    }

    const fn meaning(self) -> &'static str {
        match self {
            ErrorNumber::ResultFail => "the device failed to process the instruction",
            ErrorNumber::Instruction => "undefined instruction, or Action without Reg Write",
            ErrorNumber::Crc => "the instruction's CRC did not match",
            ErrorNumber::DataRange => "the value is outside the field's range",
            ErrorNumber::DataLength => "the data length does not fit the field(s)",
            ErrorNumber::DataLimit => "the value is outside a configured limit",
            ErrorNumber::Access => {
                "read-only or undefined address, or EEPROM write with torque enabled"
            }
            ErrorNumber::Unknown(_) => "not defined by Protocol 2.0",
        }
    }
}

impl fmt::Display for ErrorNumber {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}): {}", self.name(), self.code(), self.meaning())
    }
}

/// The ERR byte of a status packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct StatusError {
    /// Bit 7: a hardware error is latched (Hardware Error Status is non-zero).
    pub alert: bool,
    /// Bits 0–6, `None` when the instruction succeeded.
    pub error: Option<ErrorNumber>,
}

impl StatusError {
    /// No alert, no error.
    pub const OK: StatusError = StatusError { alert: false, error: None };

    /// A status error without the alert flag.
    pub const fn new(error: ErrorNumber) -> Self {
        StatusError { alert: false, error: Some(error) }
    }

    /// Decodes the ERR byte.
    pub const fn from_byte(b: u8) -> Self {
        StatusError { alert: b & 0x80 != 0, error: ErrorNumber::from_code(b) }
    }

    /// Encodes the ERR byte.
    pub const fn to_byte(self) -> u8 {
        let n = match self.error {
            Some(e) => e.code(),
            None => 0,
        };
        n | if self.alert { 0x80 } else { 0 }
    }

    /// True when neither the alert flag nor an error number is set.
    pub const fn is_ok(self) -> bool {
        !self.alert && self.error.is_none()
    }

    /// The same error with the alert flag set as given.
    pub const fn with_alert(self, alert: bool) -> Self {
        StatusError { alert, error: self.error }
    }
}

impl fmt::Display for StatusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.error {
            Some(e) => write!(f, "{e}")?,
            None => f.write_str("OK")?,
        }
        if self.alert {
            f.write_str(" [alert: hardware error latched, read Hardware Error Status (70)]")?;
        }
        Ok(())
    }
}
