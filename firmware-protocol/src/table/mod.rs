//! Control tables as data shared by the host client and the simulator: each field's address,
//! size, access, EEPROM/RAM area, default, range and unit; the known models; baud-rate codes.
//! Owns the layout; the values live in `device::Memory`, their meaning in the device models.

mod common;
pub mod light;
pub mod x_series;

use crate::status::ErrorNumber;
use core::fmt;

/// Whether the host may write a field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    R,
    /// Read and write.
    RW,
}

/// Where a field lives: EEPROM (kept over power cycles; writable only while unlocked, i.e.
/// torque off) or RAM (reset to its default on reboot).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Area {
    Eeprom,
    Ram,
}

/// The unit of a field's raw value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    /// A plain number, code or flag.
    None,
    /// Bit field.
    Bits,
    /// Position ticks, 4096 per revolution (0.088°).
    Tick,
    /// Velocity, 0.229 rpm.
    Rpm0229,
    /// Acceleration, 214.577 rev/min².
    RevPerMin2_214577,
    /// 2 µs.
    Us2,
    /// 20 ms.
    Ms20,
    /// Milliseconds.
    Ms,
    /// 0.1 V.
    Decivolt,
    /// °C.
    Celsius,
    /// Current, 2.69 mA.
    Ma269,
    /// Per mille of full scale (0–1000).
    PerMille,
}

impl Unit {
    /// A short unit symbol for tables and logs.
    pub const fn symbol(self) -> &'static str {
        match self {
            Unit::None => "",
            Unit::Bits => "bits",
            Unit::Tick => "tick (0.088°)",
            Unit::Rpm0229 => "0.229 rpm",
            Unit::RevPerMin2_214577 => "214.577 rev/min²",
            Unit::Us2 => "2 µs",
            Unit::Ms20 => "20 ms",
            Unit::Ms => "ms",
            Unit::Decivolt => "0.1 V",
            Unit::Celsius => "°C",
            Unit::Ma269 => "2.69 mA",
            Unit::PerMille => "‰",
        }
    }
}

/// One control-table field. Multi-byte values are little-endian; a field is signed when its
/// range goes below zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub addr: u16,
    pub size: u8,
    pub access: Access,
    pub area: Area,
    pub default: i64,
    pub min: i64,
    pub max: i64,
    pub unit: Unit,
}

impl Field {
    /// True when the raw value is two's-complement signed.
    pub const fn signed(&self) -> bool {
        self.min < 0
    }

    /// One past the field's last address.
    pub const fn end(&self) -> u16 {
        self.addr + self.size as u16
    }

    /// Decodes the field's value from exactly `size` little-endian bytes.
    pub fn decode(&self, bytes: &[u8]) -> i64 {
        let mut v: u64 = 0;
        for (i, &b) in bytes.iter().take(self.size as usize).enumerate() {
            v |= (b as u64) << (8 * i);
        }
        let bits = 8 * self.size as u32;
        if self.signed() && bits < 64 && v & (1 << (bits - 1)) != 0 {
            (v | (!0u64 << bits)) as i64
        } else {
            v as i64
        }
    }

    /// Encodes `value` into `size` little-endian bytes of `out`.
    pub fn encode(&self, value: i64, out: &mut [u8]) {
        for (i, slot) in out.iter_mut().take(self.size as usize).enumerate() {
            *slot = (value >> (8 * i)) as u8;
        }
    }
}

/// One table row as a `Field` (the tables list rows in the e-manual's column order).
#[allow(clippy::too_many_arguments)] // ok: a table row has nine columns
pub(crate) const fn row(
    name: &'static str,
    addr: u16,
    size: u8,
    access: Access,
    area: Area,
    default: i64,
    min: i64,
    max: i64,
    unit: Unit,
) -> Field {
    Field { name, addr, size, access, area, default, min, max, unit }
}

/// Model-specific write rules beyond each field's range (e.g. Data Limit for a Goal Position
/// outside the position limits): `(memory, addr, data)` of a write that already passed the
/// per-field checks.
pub type WriteRules = fn(&[u8], u16, &[u8]) -> Result<(), ErrorNumber>;

/// A device model's control table.
#[derive(Clone, Copy, Debug)]
pub struct ControlTable {
    pub model: u16,
    pub name: &'static str,
    /// Firmware version a new device reports.
    pub firmware: u8,
    pub fields: &'static [Field],
    /// One past the last readable address.
    pub extent: u16,
    /// EEPROM is locked while this byte is non-zero (Torque Enable on a servo).
    pub lock: Option<u16>,
    pub rules: WriteRules,
}

impl ControlTable {
    /// The field containing `addr`.
    pub fn field_at(&self, addr: u16) -> Option<&'static Field> {
        self.fields.iter().find(|f| f.addr <= addr && addr < f.end())
    }

    /// The field starting at `addr`.
    pub fn field_starting(&self, addr: u16) -> Option<&'static Field> {
        self.fields.iter().find(|f| f.addr == addr)
    }

    /// The field named `name` (the e-manual's name, e.g. "Goal Position").
    pub fn field(&self, name: &str) -> Option<&'static Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

impl fmt::Display for ControlTable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} (model {} = {:#06x})", self.name, self.model, self.model)?;
        for x in self.fields {
            let acc = if x.access == Access::RW { "RW" } else { "R" };
            let area = if x.area == Area::Eeprom { "EEPROM" } else { "RAM" };
            writeln!(
                f,
                "{:>4} {:<26} {} {:<2} {:<6} default {:>6} range {}..={} {}",
                x.addr,
                x.name,
                x.size,
                acc,
                area,
                x.default,
                x.min,
                x.max,
                x.unit.symbol()
            )?;
        }
        Ok(())
    }
}

/// Addresses both gonio tables share (the handler relies on them).
pub mod addr {
    pub const MODEL_NUMBER: u16 = 0;
    pub const FIRMWARE_VERSION: u16 = 6;
    pub const ID: u16 = 7;
    pub const BAUD_RATE: u16 = 8;
    pub const RETURN_DELAY_TIME: u16 = 9;
    pub const STATUS_RETURN_LEVEL: u16 = 68;
    pub const REGISTERED_INSTRUCTION: u16 = 69;
    pub const HARDWARE_ERROR_STATUS: u16 = 70;
}

/// Every table this crate knows.
pub const TABLES: [&ControlTable; 4] =
    [&x_series::XM430_W350, &x_series::XM430_W210, &x_series::XL430_W250, &light::LIGHT_CONTROLLER];

/// The table for a model number.
pub fn table_for_model(model: u16) -> Option<&'static ControlTable> {
    TABLES.iter().copied().find(|t| t.model == model)
}

/// The product name for a model number, for the ones gonio knows.
pub fn model_name(model: u16) -> Option<&'static str> {
    table_for_model(model).map(|t| t.name)
}

/// Baud rate of a Baud Rate (8) code: 0 = 9600, 1 = 57600, 2 = 115200, 3 = 1M, 4 = 2M,
/// 5 = 3M, 6 = 4M, 7 = 4.5M.
pub const fn baud_rate(code: u8) -> Option<u32> {
    Some(match code {
        0 => 9_600,
        1 => 57_600,
        2 => 115_200,
        3 => 1_000_000,
        4 => 2_000_000,
        5 => 3_000_000,
        6 => 4_000_000,
        7 => 4_500_000,
        _ => return None,
    })
}

/// The Baud Rate (8) code for a baud rate.
pub fn baud_code(baud: u32) -> Option<u8> {
    (0..=7).find(|&c| baud_rate(c) == Some(baud))
}

/// Returns the value a write of `data` at `addr` gives `field`, if it writes the whole field.
pub fn written_value(field: &Field, addr: u16, data: &[u8]) -> Option<i64> {
    let start = field.addr.checked_sub(addr)? as usize;
    data.get(start..start + field.size as usize).map(|b| field.decode(b))
}
