//! The MERL binary BRDF format (Matusik et al. 2003, DESIGN.md §7), read and write: header of
//! three little-endian i32 (90, 90, 180), then 3 × 1,458,000 little-endian f64 — all R, then
//! all G, then all B — in file units (f / SCALE). Binning and lookups are `table`'s.

use std::io::{Read, Write};
use std::path::Path;

use crate::table::{MeasuredTable, TableError, BINS, PHI_D_BINS, THETA_D_BINS, THETA_H_BINS};

/// Header of a MERL file: bins of θh, θd, φd.
pub const HEADER: [i32; 3] = [THETA_H_BINS as i32, THETA_D_BINS as i32, PHI_D_BINS as i32];
/// Size of every MERL file: 12 + 8 · 3 · 1,458,000 = 34,992,012 bytes.
pub const FILE_BYTES: u64 = 12 + 8 * 3 * BINS as u64;

impl MeasuredTable {
    /// Parses a whole MERL file held in memory; `origin` names it in errors.
    pub fn from_merl_bytes(bytes: &[u8], origin: &str) -> Result<Self, TableError> {
        let wrong_size = || TableError::WrongSize {
            origin: origin.to_string(),
            expected: FILE_BYTES,
            found: bytes.len() as u64,
        };
        if bytes.len() < 12 {
            return Err(wrong_size());
        }
        let mut found = [0i32; 3];
        for (i, f) in found.iter_mut().enumerate() {
            let mut b = [0u8; 4];
            b.copy_from_slice(&bytes[4 * i..4 * i + 4]);
            *f = i32::from_le_bytes(b);
        }
        if found != HEADER {
            return Err(TableError::BadHeader { origin: origin.to_string(), found });
        }
        if bytes.len() as u64 != FILE_BYTES {
            return Err(wrong_size());
        }
        let raw = bytes[12..]
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                f64::from_le_bytes(b)
            })
            .collect();
        Ok(Self { raw })
    }

    /// Reads a MERL table from a reader (the whole stream); `origin` names it in errors.
    pub fn read_merl(mut reader: impl Read, origin: &str) -> Result<Self, TableError> {
        let mut bytes = Vec::with_capacity(FILE_BYTES as usize);
        reader
            .read_to_end(&mut bytes)
            .map_err(|error| TableError::Io { path: origin.to_string(), error })?;
        Self::from_merl_bytes(&bytes, origin)
    }

    /// Reads a MERL `.binary` file.
    pub fn read_merl_path(path: impl AsRef<Path>) -> Result<Self, TableError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let bytes =
            std::fs::read(path).map_err(|error| TableError::Io { path: origin.clone(), error })?;
        Self::from_merl_bytes(&bytes, &origin)
    }

    /// Writes the table in MERL's format (exactly [`FILE_BYTES`] bytes).
    pub fn write_merl(&self, mut writer: impl Write) -> std::io::Result<()> {
        let mut head = [0u8; 12];
        for (i, h) in HEADER.iter().enumerate() {
            head[4 * i..4 * i + 4].copy_from_slice(&h.to_le_bytes());
        }
        writer.write_all(&head)?;
        let mut buf = Vec::with_capacity(8 * 8192);
        for chunk in self.raw.chunks(8192) {
            buf.clear();
            for v in chunk {
                buf.extend_from_slice(&v.to_le_bytes());
            }
            writer.write_all(&buf)?;
        }
        writer.flush()
    }

    /// Writes a MERL `.binary` file.
    pub fn write_merl_path(&self, path: impl AsRef<Path>) -> Result<(), TableError> {
        let path = path.as_ref();
        let io = |error| TableError::Io { path: path.display().to_string(), error };
        let file = std::fs::File::create(path).map_err(io)?;
        self.write_merl(std::io::BufWriter::new(file)).map_err(io)
    }
}
