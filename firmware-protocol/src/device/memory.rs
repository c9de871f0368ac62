//! A device's control-table memory: the bytes, laid out by a [`ControlTable`], with the checks
//! a Protocol 2.0 device applies to host reads and writes (Access, Data Length, Data Range,
//! the table's Data Limit rules), plus Reg Write storage, reboot/factory-reset defaults and
//! Control Table Backup. Device behaviour (motion, light) belongs to implementations of `Device`.

use crate::instruction::{BackupOp, FactoryResetOption};
use crate::status::ErrorNumber;
use crate::table::{addr, Access, Area, ControlTable, Field};

/// Bytes of memory every device has (addresses 0–255; a table may use fewer).
pub const MEMORY_SIZE: usize = 256;

/// Control-table memory of one device.
#[derive(Clone, Debug)]
pub struct Memory {
    table: &'static ControlTable,
    bytes: [u8; MEMORY_SIZE],
    registered: Option<(u16, u16)>,
    reg_data: [u8; MEMORY_SIZE],
    backup: Option<[u8; MEMORY_SIZE]>,
}

impl Memory {
    /// Memory at factory defaults for `table`, with ID `id`.
    pub fn new(table: &'static ControlTable, id: u8) -> Self {
        let mut m = Memory {
            table,
            bytes: [0; MEMORY_SIZE],
            registered: None,
            reg_data: [0; MEMORY_SIZE],
            backup: None,
        };
        m.load_defaults(|_| true);
        m.bytes[addr::ID as usize] = id;
        m
    }

    fn load_defaults(&mut self, keep: impl Fn(&Field) -> bool) {
        for f in self.table.fields {
            if keep(f) {
                let v = f.default;
                self.set(f, v);
            }
        }
        let model = self.table.model.to_le_bytes();
        self.bytes[..2].copy_from_slice(&model);
        self.bytes[addr::FIRMWARE_VERSION as usize] = self.table.firmware;
    }

    /// The layout of this memory.
    pub fn table(&self) -> &'static ControlTable {
        self.table
    }

    /// All bytes, for the device's own use (no checks).
    pub fn bytes(&self) -> &[u8; MEMORY_SIZE] {
        &self.bytes
    }

    /// All bytes, mutable, for the device's own use (no checks): e.g. refreshing RAM values.
    pub fn bytes_mut(&mut self) -> &mut [u8; MEMORY_SIZE] {
        &mut self.bytes
    }

    /// A field's value (sign-extended when the field is signed).
    pub fn get(&self, field: &Field) -> i64 {
        let a = field.addr as usize;
        self.bytes.get(a..a + field.size as usize).map_or(0, |b| field.decode(b))
    }

    /// Sets a field's value, bypassing all checks (device-internal updates).
    pub fn set(&mut self, field: &Field, value: i64) {
        let a = field.addr as usize;
        if let Some(b) = self.bytes.get_mut(a..a + field.size as usize) {
            field.encode(value, b);
        }
    }

    /// The byte at `a` (0 outside memory).
    pub fn byte(&self, a: u16) -> u8 {
        self.bytes.get(a as usize).copied().unwrap_or(0)
    }

    /// The device ID (address 7).
    pub fn id(&self) -> u8 {
        self.byte(addr::ID)
    }

    /// Status Return Level (68): 0 Ping only, 1 Ping + reads, 2 all. 2 if the table has none.
    pub fn status_return_level(&self) -> u8 {
        match self.table.field_starting(addr::STATUS_RETURN_LEVEL) {
            Some(_) => self.byte(addr::STATUS_RETURN_LEVEL),
            None => 2,
        }
    }

    /// Return Delay Time (9) in microseconds (2 µs units).
    pub fn return_delay_us(&self) -> u32 {
        self.byte(addr::RETURN_DELAY_TIME) as u32 * 2
    }

    /// Hardware Error Status (70), 0 if the table has none.
    pub fn hardware_error_status(&self) -> u8 {
        match self.table.field_starting(addr::HARDWARE_ERROR_STATUS) {
            Some(_) => self.byte(addr::HARDWARE_ERROR_STATUS),
            None => 0,
        }
    }

    /// True while EEPROM is locked (the table's lock byte, Torque Enable on servos, is set).
    pub fn eeprom_locked(&self) -> bool {
        self.table.lock.is_some_and(|a| self.byte(a) != 0)
    }

    /// Checks a host read of `len` bytes at `addr` and returns the bytes. Undefined bytes inside
    /// the table's extent read as 0 (like reserved areas); past the extent is an Access Error.
    pub fn check_read(&self, a: u16, len: u16) -> Result<&[u8], ErrorNumber> {
        if len == 0 {
            return Err(ErrorNumber::DataLength);
        }
        let end = a as usize + len as usize;
        if end > self.table.extent as usize {
            return Err(ErrorNumber::Access);
        }
        Ok(&self.bytes[a as usize..end])
    }

    /// Checks a host write of `data` at `a` against the table: every byte must belong to a
    /// writable field (else Access Error), EEPROM fields only while unlocked (Access Error),
    /// fields written whole (Data Length Error), values within each field's range (Data Range
    /// Error), then the model's rules (e.g. Data Limit).
    pub fn check_write(&self, a: u16, data: &[u8]) -> Result<(), ErrorNumber> {
        if data.is_empty() {
            return Err(ErrorNumber::DataLength);
        }
        let end = a as usize + data.len();
        if end > self.table.extent as usize {
            return Err(ErrorNumber::Access);
        }
        let locked = self.eeprom_locked();
        let mut at = a as usize;
        while at < end {
            let Some(f) = self.table.field_at(at as u16) else {
                return Err(ErrorNumber::Access);
            };
            if f.access == Access::R || (f.area == Area::Eeprom && locked) {
                return Err(ErrorNumber::Access);
            }
            if f.addr as usize != at || f.end() as usize > end {
                return Err(ErrorNumber::DataLength);
            }
            let off = at - a as usize;
            let v = f.decode(&data[off..off + f.size as usize]);
            if v < f.min || v > f.max {
                return Err(ErrorNumber::DataRange);
            }
            at = f.end() as usize;
        }
        (self.table.rules)(&self.bytes, a, data)
    }

    /// Stores a write that passed [`Memory::check_write`] (out-of-memory bytes are dropped).
    pub fn store(&mut self, a: u16, data: &[u8]) {
        let start = (a as usize).min(MEMORY_SIZE);
        let end = (start + data.len()).min(MEMORY_SIZE);
        self.bytes[start..end].copy_from_slice(&data[..end - start]);
    }

    /// Holds a Reg Write until Action and sets Registered Instruction (69).
    pub fn register(&mut self, a: u16, data: &[u8]) {
        let n = data.len().min(MEMORY_SIZE);
        self.reg_data[..n].copy_from_slice(&data[..n]);
        self.registered = Some((a, n as u16));
        self.set_registered_flag(1);
    }

    fn set_registered_flag(&mut self, v: u8) {
        if self.table.field_starting(addr::REGISTERED_INSTRUCTION).is_some() {
            self.bytes[addr::REGISTERED_INSTRUCTION as usize] = v;
        }
    }

    /// Takes the registered write (for Action), clearing Registered Instruction.
    pub fn take_registered(&mut self) -> Option<(u16, &[u8])> {
        let (a, n) = self.registered.take()?;
        self.set_registered_flag(0);
        Some((a, &self.reg_data[..n as usize]))
    }

    /// Reboot: RAM back to defaults (torque off, alerts cleared), a pending Reg Write dropped.
    pub fn reset_ram(&mut self) {
        for f in self.table.fields {
            if f.area == Area::Ram {
                self.set(f, f.default);
            }
        }
        self.registered = None;
    }

    /// Factory Reset: EEPROM and RAM to defaults, keeping the ID (and baud) as the option says.
    pub fn factory_reset(&mut self, option: FactoryResetOption) {
        let (id, baud) = (self.byte(addr::ID), self.byte(addr::BAUD_RATE));
        self.load_defaults(|_| true);
        self.registered = None;
        match option {
            FactoryResetOption::All => {}
            FactoryResetOption::ExceptId => self.bytes[addr::ID as usize] = id,
            FactoryResetOption::ExceptIdAndBaud => {
                self.bytes[addr::ID as usize] = id;
                self.bytes[addr::BAUD_RATE as usize] = baud;
            }
        }
    }

    /// Control Table Backup: store the memory, or restore it (Result Fail when nothing was
    /// stored; Access Error while EEPROM is locked).
    pub fn backup(&mut self, op: BackupOp) -> Result<(), ErrorNumber> {
        match op {
            BackupOp::Store => self.backup = Some(self.bytes),
            BackupOp::Restore => {
                if self.eeprom_locked() {
                    return Err(ErrorNumber::Access);
                }
                self.bytes = self.backup.ok_or(ErrorNumber::ResultFail)?;
            }
        }
        Ok(())
    }
}
