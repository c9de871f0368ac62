//! The device side of the bus: the [`Device`] trait a servo or light model implements over a
//! [`Memory`], and [`handle`], which answers one decoded instruction with the right status
//! reply (or none). Owns Protocol 2.0 device semantics; physics and timing are the model's.
//!
//! A device plugs in by owning a `Memory` and overriding the hooks it needs: refresh RAM in
//! `before_read`, react in `after_write` (start a move on Goal Position, …), `on_reboot`,
//! `on_factory_reset`, `on_clear`, and extra checks in `check_write`.

mod handler;
mod memory;

pub use handler::{crc_error_reply, handle, Reply};
pub use memory::{Memory, MEMORY_SIZE};

use crate::instruction::{BackupOp, FactoryResetOption};
use crate::status::ErrorNumber;

/// A Protocol 2.0 device as the handler sees it. Only `memory`/`memory_mut` are required.
pub trait Device {
    /// The control-table memory.
    fn memory(&self) -> &Memory;
    /// The control-table memory, mutable.
    fn memory_mut(&mut self) -> &mut Memory;

    /// Called just before `len` bytes at `addr` are served to the host: refresh RAM values
    /// (Present Position, Moving, …) here.
    fn before_read(&mut self, _addr: u16, _len: u16) {}

    /// Extra checks on a host write that passed the table's checks (return e.g.
    /// `ErrorNumber::DataLimit`). Nothing has been stored yet.
    fn check_write(&self, _addr: u16, _data: &[u8]) -> Result<(), ErrorNumber> {
        Ok(())
    }

    /// Called after a host write of `len` bytes at `addr` was stored (Write, Sync/Bulk Write,
    /// Action of a Reg Write): react here (Goal Position → start a move, Torque Enable, …).
    fn after_write(&mut self, _addr: u16, _len: u16) {}

    /// REBOOT, after its status reply was produced. Default: RAM to defaults.
    fn on_reboot(&mut self) {
        self.memory_mut().reset_ram();
    }

    /// Factory Reset, after its status reply was produced. Default: memory to defaults.
    fn on_factory_reset(&mut self, option: FactoryResetOption) {
        self.memory_mut().factory_reset(option);
    }

    /// Clear with `option` (01: reset the multi-turn Present Position to within one turn).
    /// Default: accepted, nothing to clear.
    fn on_clear(&mut self, _option: u8) -> Result<(), ErrorNumber> {
        Ok(())
    }

    /// Control Table Backup. Default: [`Memory::backup`].
    fn on_backup(&mut self, op: BackupOp) -> Result<(), ErrorNumber> {
        self.memory_mut().backup(op)
    }

    /// True while a hardware error is latched: every status carries the Alert bit.
    /// Default: Hardware Error Status (70) is non-zero.
    fn hardware_error(&self) -> bool {
        self.memory().hardware_error_status() != 0
    }
}

/// A device that is only its memory: answers every instruction by the table, no behaviour.
#[derive(Clone, Debug)]
pub struct SimpleDevice {
    pub memory: Memory,
}

impl SimpleDevice {
    /// A device of `table` at factory defaults with ID `id`.
    pub fn new(table: &'static crate::table::ControlTable, id: u8) -> Self {
        SimpleDevice { memory: Memory::new(table, id) }
    }
}

impl Device for SimpleDevice {
    fn memory(&self) -> &Memory {
        &self.memory
    }
    fn memory_mut(&mut self) -> &mut Memory {
        &mut self.memory
    }
}
