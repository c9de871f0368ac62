//! The X-series (XM430-W350) position-control subset of the control table, per the reference,
//! shared by the XM430-W350, XM430-W210 and XL430-W250 models, and its Data Limit rules.
//! Owns the layout and rules; servo behaviour (motion, alerts) is the simulator's.

use super::{row as f, written_value, Access::*, Area::*, ControlTable, Field, Unit};
use crate::status::ErrorNumber;

pub use super::common::{
    BAUD_RATE, FIRMWARE_VERSION, HARDWARE_ERROR_STATUS, MODEL_NUMBER, REGISTERED_INSTRUCTION,
    RETURN_DELAY_TIME, STATUS_RETURN_LEVEL,
};

pub const ID: Field = f("ID", 7, 1, RW, Eeprom, 1, 0, 252, Unit::None);
pub const DRIVE_MODE: Field = f("Drive Mode", 10, 1, RW, Eeprom, 0, 0, 13, Unit::Bits);
pub const OPERATING_MODE: Field = f("Operating Mode", 11, 1, RW, Eeprom, 3, 0, 16, Unit::None);
pub const HOMING_OFFSET: Field =
    f("Homing Offset", 20, 4, RW, Eeprom, 0, -1_044_479, 1_044_479, Unit::Tick);
pub const MOVING_THRESHOLD: Field =
    f("Moving Threshold", 24, 4, RW, Eeprom, 10, 0, 1023, Unit::Rpm0229);
pub const TEMPERATURE_LIMIT: Field =
    f("Temperature Limit", 31, 1, RW, Eeprom, 80, 0, 100, Unit::Celsius);
pub const VELOCITY_LIMIT: Field =
    f("Velocity Limit", 44, 4, RW, Eeprom, 200, 0, 1023, Unit::Rpm0229);
pub const MAX_POSITION_LIMIT: Field =
    f("Max Position Limit", 48, 4, RW, Eeprom, 4095, 0, 4095, Unit::Tick);
pub const MIN_POSITION_LIMIT: Field =
    f("Min Position Limit", 52, 4, RW, Eeprom, 0, 0, 4095, Unit::Tick);
pub const SHUTDOWN: Field = f("Shutdown", 63, 1, RW, Eeprom, 0x34, 0, 255, Unit::Bits);
pub const TORQUE_ENABLE: Field = f("Torque Enable", 64, 1, RW, Ram, 0, 0, 1, Unit::None);
pub const LED: Field = f("LED", 65, 1, RW, Ram, 0, 0, 1, Unit::None);
pub const POSITION_P_GAIN: Field = f("Position P Gain", 84, 2, RW, Ram, 800, 0, 16383, Unit::None);
pub const BUS_WATCHDOG: Field = f("Bus Watchdog", 98, 1, RW, Ram, 0, 0, 127, Unit::Ms20);
pub const PROFILE_ACCELERATION: Field =
    f("Profile Acceleration", 108, 4, RW, Ram, 0, 0, 32767, Unit::RevPerMin2_214577);
pub const PROFILE_VELOCITY: Field =
    f("Profile Velocity", 112, 4, RW, Ram, 0, 0, 32767, Unit::Rpm0229);
pub const GOAL_POSITION: Field =
    f("Goal Position", 116, 4, RW, Ram, 0, -1_048_575, 1_048_575, Unit::Tick);
pub const REALTIME_TICK: Field = f("Realtime Tick", 120, 2, R, Ram, 0, 0, 32767, Unit::Ms);
pub const MOVING: Field = f("Moving", 122, 1, R, Ram, 0, 0, 1, Unit::None);
pub const MOVING_STATUS: Field = f("Moving Status", 123, 1, R, Ram, 0, 0, 255, Unit::Bits);
pub const PRESENT_CURRENT: Field =
    f("Present Current", 126, 2, R, Ram, 0, -32768, 32767, Unit::Ma269);
pub const PRESENT_VELOCITY: Field =
    f("Present Velocity", 128, 4, R, Ram, 0, -2_147_483_648, 2_147_483_647, Unit::Rpm0229);
pub const PRESENT_POSITION: Field =
    f("Present Position", 132, 4, R, Ram, 0, -2_147_483_648, 2_147_483_647, Unit::Tick);
pub const PRESENT_INPUT_VOLTAGE: Field =
    f("Present Input Voltage", 144, 2, R, Ram, 120, 0, 65535, Unit::Decivolt);
pub const PRESENT_TEMPERATURE: Field =
    f("Present Temperature", 146, 1, R, Ram, 25, 0, 255, Unit::Celsius);

/// All fields in address order.
pub const FIELDS: [Field; 32] = [
    MODEL_NUMBER,
    FIRMWARE_VERSION,
    ID,
    BAUD_RATE,
    RETURN_DELAY_TIME,
    DRIVE_MODE,
    OPERATING_MODE,
    HOMING_OFFSET,
    MOVING_THRESHOLD,
    TEMPERATURE_LIMIT,
    VELOCITY_LIMIT,
    MAX_POSITION_LIMIT,
    MIN_POSITION_LIMIT,
    SHUTDOWN,
    TORQUE_ENABLE,
    LED,
    STATUS_RETURN_LEVEL,
    REGISTERED_INSTRUCTION,
    HARDWARE_ERROR_STATUS,
    POSITION_P_GAIN,
    BUS_WATCHDOG,
    PROFILE_ACCELERATION,
    PROFILE_VELOCITY,
    GOAL_POSITION,
    REALTIME_TICK,
    MOVING,
    MOVING_STATUS,
    PRESENT_CURRENT,
    PRESENT_VELOCITY,
    PRESENT_POSITION,
    PRESENT_INPUT_VOLTAGE,
    PRESENT_TEMPERATURE,
];

/// Operating Mode values: 0 current, 1 velocity, 3 position, 4 extended position, 5 current-based
/// position, 16 PWM.
pub const OPERATING_MODES: [u8; 6] = [0, 1, 3, 4, 5, 16];
/// Operating Mode 3: position control within Min/Max Position Limit.
pub const MODE_POSITION: u8 = 3;
/// Operating Mode 4: extended position (±256 revolutions, limits ignored).
pub const MODE_EXTENDED_POSITION: u8 = 4;

/// Hardware Error Status (70) bits.
pub mod hardware_error {
    pub const INPUT_VOLTAGE: u8 = 0x01;
    pub const OVERHEATING: u8 = 0x04;
    pub const ENCODER: u8 = 0x08;
    pub const ELECTRICAL_SHOCK: u8 = 0x10;
    pub const OVERLOAD: u8 = 0x20;
}

/// Moving Status (123) bits.
pub mod moving_status {
    pub const IN_POSITION: u8 = 0x01;
    pub const PROFILE_ONGOING: u8 = 0x02;
}

fn read(mem: &[u8], field: &Field) -> i64 {
    let a = field.addr as usize;
    mem.get(a..a + field.size as usize).map_or(0, |b| field.decode(b))
}

/// X-series rules: Operating Mode must be a supported mode (Data Range); in position mode a
/// Goal Position outside [Min, Max Position Limit] is a Data Limit error.
pub fn rules(mem: &[u8], addr: u16, data: &[u8]) -> Result<(), ErrorNumber> {
    let mode = match written_value(&OPERATING_MODE, addr, data) {
        Some(m) if !OPERATING_MODES.contains(&(m as u8)) => return Err(ErrorNumber::DataRange),
        Some(m) => m,
        None => read(mem, &OPERATING_MODE),
    };
    if let Some(goal) = written_value(&GOAL_POSITION, addr, data) {
        if mode == MODE_POSITION as i64 {
            let max = written_value(&MAX_POSITION_LIMIT, addr, data)
                .unwrap_or_else(|| read(mem, &MAX_POSITION_LIMIT));
            let min = written_value(&MIN_POSITION_LIMIT, addr, data)
                .unwrap_or_else(|| read(mem, &MIN_POSITION_LIMIT));
            if goal < min || goal > max {
                return Err(ErrorNumber::DataLimit);
            }
        }
    }
    Ok(())
}

const fn table(model: u16, name: &'static str) -> ControlTable {
    ControlTable {
        model,
        name,
        firmware: 38,
        fields: &FIELDS,
        extent: PRESENT_TEMPERATURE.addr + 1,
        lock: Some(TORQUE_ENABLE.addr),
        rules,
    }
}

/// XM430-W350 (model 1020).
pub const XM430_W350: ControlTable = table(1020, "XM430-W350");
/// XM430-W210 (model 1030), the golden vectors' device.
pub const XM430_W210: ControlTable = table(1030, "XM430-W210");
/// XL430-W250 (model 1060).
pub const XL430_W250: ControlTable = table(1060, "XL430-W250");
