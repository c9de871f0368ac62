//! The gonio light controller's control table (model 0x6A10 = 27152, our own number): a small
//! Protocol 2.0 device that switches and dims the rig's LED. Owns the layout; how the light
//! behaves (warm-up, temperature) is the simulator's or the firmware's business.
//!
//! | addr | field | size | access | area | default | range | unit |
//! |---|---|---|---|---|---|---|---|
//! | 0 | Model Number | 2 | R | EEPROM | 0x6A10 | | |
//! | 6 | Firmware Version | 1 | R | EEPROM | 1 | | |
//! | 7 | ID | 1 | RW | EEPROM | 10 | 0–252 | |
//! | 8 | Baud Rate | 1 | RW | EEPROM | 1 (57600) | 0–7 | code |
//! | 9 | Return Delay Time | 1 | RW | EEPROM | 250 | 0–254 | 2 µs |
//! | 24 | Warm-up Time | 2 | RW | EEPROM | 50 | 0–10000 | ms |
//! | 31 | Temperature Limit | 1 | RW | EEPROM | 70 | 0–100 | °C |
//! | 63 | Shutdown | 1 | RW | EEPROM | 0x04 | bits | overheating switches the LED off |
//! | 64 | LED On | 1 | RW | RAM | 0 | 0–1 | locks EEPROM while 1 |
//! | 66 | Intensity | 2 | RW | RAM | 1000 | 0–1000 | ‰ of full output |
//! | 68 | Status Return Level | 1 | RW | RAM | 2 | 0–2 | |
//! | 69 | Registered Instruction | 1 | R | RAM | 0 | | |
//! | 70 | Hardware Error Status | 1 | R | RAM | 0 | bits (0x04 overheating) | |
//! | 72 | Ready | 1 | R | RAM | 0 | 0–1 | 1 = on and warmed up: output stable |
//! | 74 | Present Intensity | 2 | R | RAM | 0 | 0–1000 | ‰ actually emitted |
//! | 76 | Present Temperature | 1 | R | RAM | 25 | | °C |
//!
//! The shared addresses (ID 7, Baud 8, Return Delay 9, Status Return Level 68, Registered
//! Instruction 69, Hardware Error Status 70) match the X series so one handler serves both.

use super::{row as f, Access::*, Area::*, ControlTable, Field, Unit};
use crate::status::ErrorNumber;

pub use super::common::{
    BAUD_RATE, FIRMWARE_VERSION, HARDWARE_ERROR_STATUS, MODEL_NUMBER, REGISTERED_INSTRUCTION,
    RETURN_DELAY_TIME, STATUS_RETURN_LEVEL,
};

/// The light controller's model number.
pub const MODEL: u16 = 0x6A10;

pub const ID: Field = f("ID", 7, 1, RW, Eeprom, 10, 0, 252, Unit::None);
pub const WARM_UP_TIME: Field = f("Warm-up Time", 24, 2, RW, Eeprom, 50, 0, 10_000, Unit::Ms);
pub const TEMPERATURE_LIMIT: Field =
    f("Temperature Limit", 31, 1, RW, Eeprom, 70, 0, 100, Unit::Celsius);
pub const SHUTDOWN: Field = f("Shutdown", 63, 1, RW, Eeprom, 0x04, 0, 255, Unit::Bits);
pub const LED_ON: Field = f("LED On", 64, 1, RW, Ram, 0, 0, 1, Unit::None);
pub const INTENSITY: Field = f("Intensity", 66, 2, RW, Ram, 1000, 0, 1000, Unit::PerMille);
pub const READY: Field = f("Ready", 72, 1, R, Ram, 0, 0, 1, Unit::None);
pub const PRESENT_INTENSITY: Field =
    f("Present Intensity", 74, 2, R, Ram, 0, 0, 1000, Unit::PerMille);
pub const PRESENT_TEMPERATURE: Field =
    f("Present Temperature", 76, 1, R, Ram, 25, 0, 255, Unit::Celsius);

/// All fields in address order.
pub const FIELDS: [Field; 16] = [
    MODEL_NUMBER,
    FIRMWARE_VERSION,
    ID,
    BAUD_RATE,
    RETURN_DELAY_TIME,
    WARM_UP_TIME,
    TEMPERATURE_LIMIT,
    SHUTDOWN,
    LED_ON,
    INTENSITY,
    STATUS_RETURN_LEVEL,
    REGISTERED_INSTRUCTION,
    HARDWARE_ERROR_STATUS,
    READY,
    PRESENT_INTENSITY,
    PRESENT_TEMPERATURE,
];

/// Hardware Error Status bit: the LED driver overheated (the LED is switched off).
pub const ERROR_OVERHEATING: u8 = 0x04;

/// The light has no rules beyond each field's range.
pub fn rules(_mem: &[u8], _addr: u16, _data: &[u8]) -> Result<(), ErrorNumber> {
    Ok(())
}

/// The gonio light controller.
pub const LIGHT_CONTROLLER: ControlTable = ControlTable {
    model: MODEL,
    name: "gonio light controller",
    firmware: 1,
    fields: &FIELDS,
    extent: PRESENT_TEMPERATURE.addr + 1,
    lock: Some(LED_ON.addr),
    rules,
};
