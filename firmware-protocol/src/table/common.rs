//! The fields every device on the rig's bus has at the same address with the same meaning
//! (the X series' layout, which the light controller follows so one handler serves both).
//! Owns those rows only; each device's table re-exports them beside its own fields (`ID` is
//! not here: its factory default differs per device).

use super::{row as f, Access::*, Area::*, Field, Unit};

pub const MODEL_NUMBER: Field = f("Model Number", 0, 2, R, Eeprom, 0, 0, 65535, Unit::None);
pub const FIRMWARE_VERSION: Field = f("Firmware Version", 6, 1, R, Eeprom, 0, 0, 255, Unit::None);
pub const BAUD_RATE: Field = f("Baud Rate", 8, 1, RW, Eeprom, 1, 0, 7, Unit::None);
pub const RETURN_DELAY_TIME: Field =
    f("Return Delay Time", 9, 1, RW, Eeprom, 250, 0, 254, Unit::Us2);
pub const STATUS_RETURN_LEVEL: Field =
    f("Status Return Level", 68, 1, RW, Ram, 2, 0, 2, Unit::None);
pub const REGISTERED_INSTRUCTION: Field =
    f("Registered Instruction", 69, 1, R, Ram, 0, 0, 1, Unit::None);
pub const HARDWARE_ERROR_STATUS: Field =
    f("Hardware Error Status", 70, 1, R, Ram, 0, 0, 255, Unit::Bits);
