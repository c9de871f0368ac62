//! The RGL/Mitsuba tensor file container (Mitsuba 3 `src/core/tensor.cpp` and
//! `src/python/python/tensor_io.py`; RGL `powitacq_rgb.inl`, class `Tensor`): `tensor_file\0`,
//! version 1.0 (two bytes), a u32 field count, then per field a u16 name length, the name, a
//! u16 rank, a u8 dtype, a u64 byte offset and rank × u64 shape; every field's data 8-byte
//! aligned, little-endian. Owns the bytes only: which fields a `.bsdf` holds is `rgl`'s.

use std::collections::BTreeMap;

/// The 12 bytes every tensor file starts with.
pub const MAGIC: &[u8; 12] = b"tensor_file\0";

/// Element types, numbered as Mitsuba's `Struct::Type` (`tensor_io.py`'s `dtype_map`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    UInt8 = 1,
    Int8 = 2,
    UInt16 = 3,
    Int16 = 4,
    UInt32 = 5,
    Int32 = 6,
    UInt64 = 7,
    Int64 = 8,
    Float16 = 9,
    Float32 = 10,
    Float64 = 11,
}

impl Dtype {
    fn from_code(code: u8) -> Option<Self> {
        use Dtype::*;
        Some(match code {
            1 => UInt8,
            2 => Int8,
            3 => UInt16,
            4 => Int16,
            5 => UInt32,
            6 => Int32,
            7 => UInt64,
            8 => Int64,
            9 => Float16,
            10 => Float32,
            11 => Float64,
            _ => return None,
        })
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        use Dtype::*;
        match self {
            UInt8 | Int8 => 1,
            UInt16 | Int16 | Float16 => 2,
            UInt32 | Int32 | Float32 => 4,
            UInt64 | Int64 | Float64 => 8,
        }
    }
}

/// One field: its type, shape and raw little-endian bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub dtype: Dtype,
    pub shape: Vec<u64>,
    pub bytes: Vec<u8>,
    /// Where its data started in the file it was read from (0 for a field built in memory).
    pub offset: u64,
}

impl Field {
    /// An f32 field of `shape` (row-major, last index fastest).
    pub fn f32(shape: &[u64], values: &[f32]) -> Self {
        let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        Field { dtype: Dtype::Float32, shape: shape.to_vec(), bytes, offset: 0 }
    }

    /// A u8 field of `shape`.
    pub fn u8(shape: &[u64], values: &[u8]) -> Self {
        Field { dtype: Dtype::UInt8, shape: shape.to_vec(), bytes: values.to_vec(), offset: 0 }
    }

    /// The values of an f32 field.
    pub fn as_f32(&self) -> Vec<f32> {
        self.bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    }

    /// Number of elements (the product of the shape).
    pub fn len(&self) -> u64 {
        self.shape.iter().product()
    }

    /// True when the field has no element.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A malformed tensor file: what was expected at which byte offset.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("byte {offset}: {what}")]
pub struct TensorError {
    pub offset: u64,
    pub what: String,
}

fn err(offset: usize, what: impl Into<String>) -> TensorError {
    TensorError { offset: offset as u64, what: what.into() }
}

/// Fields by name, in the order they are written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TensorFile {
    pub fields: Vec<(String, Field)>,
}

/// A cursor over the header that names the offset of what it could not read.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], TensorError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or_else(|| {
            err(
                self.at,
                format!(
                    "expected {what} ({n} bytes) but the file ends after {} bytes (truncated?)",
                    self.bytes.len()
                ),
            )
        })?;
        let bytes: &'a [u8] = self.bytes;
        let s = &bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self, what: &str) -> Result<u8, TensorError> {
        Ok(self.take(1, what)?[0])
    }
    fn u16(&mut self, what: &str) -> Result<u16, TensorError> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self, what: &str) -> Result<u32, TensorError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self, what: &str) -> Result<u64, TensorError> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
}

impl TensorFile {
    /// The field called `name`.
    pub fn get(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|(n, _)| n == name).map(|(_, f)| f)
    }

    /// Adds (or replaces) a field.
    pub fn insert(&mut self, name: &str, field: Field) {
        match self.fields.iter_mut().find(|(n, _)| n == name) {
            Some(slot) => slot.1 = field,
            None => self.fields.push((name.to_string(), field)),
        }
    }

    /// The file's bytes: header, then each field's data at the next multiple of 8.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut head = Vec::new();
        head.extend_from_slice(MAGIC);
        head.extend_from_slice(&[1, 0]);
        head.extend_from_slice(&(self.fields.len() as u32).to_le_bytes());
        let mut offset_slots = Vec::new();
        for (name, f) in &self.fields {
            head.extend_from_slice(&(name.len() as u16).to_le_bytes());
            head.extend_from_slice(name.as_bytes());
            head.extend_from_slice(&(f.shape.len() as u16).to_le_bytes());
            head.push(f.dtype as u8);
            offset_slots.push(head.len());
            head.extend_from_slice(&0u64.to_le_bytes());
            for s in &f.shape {
                head.extend_from_slice(&s.to_le_bytes());
            }
        }
        let mut out = head;
        for ((_, f), slot) in self.fields.iter().zip(offset_slots) {
            let pos = out.len().div_ceil(8) * 8;
            out.resize(pos, 0);
            out[slot..slot + 8].copy_from_slice(&(pos as u64).to_le_bytes());
            out.extend_from_slice(&f.bytes);
        }
        out
    }

    /// Parses a tensor file. Every problem names the byte offset where the reader stood and
    /// what it expected there; nothing past the header is trusted (offsets and shapes are
    /// checked against the file's length before any allocation).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, TensorError> {
        let mut r = Reader { bytes, at: 0 };
        let magic = r.take(12, "the magic `tensor_file\\0`")?;
        if magic != MAGIC {
            return Err(err(0, "expected the magic `tensor_file\\0`: not a tensor file"));
        }
        let version = r.take(2, "the version (2 bytes)")?;
        if version != [1, 0] {
            return Err(err(
                12,
                format!("expected version 1.0, found {}.{}", version[0], version[1]),
            ));
        }
        let n = r.u32("the field count (u32)")?;
        let mut fields = Vec::new();
        let mut seen = BTreeMap::new();
        for k in 0..n {
            let start = r.at;
            let name_len = r.u16(&format!("field {k}'s name length (u16)"))? as usize;
            let name = r.take(name_len, &format!("field {k}'s name"))?;
            let name = std::str::from_utf8(name)
                .map_err(|_| err(start + 2, format!("field {k}'s name is not UTF-8")))?
                .to_string();
            let ndim = r.u16(&format!("field `{name}`'s rank (u16)"))?;
            let dt_at = r.at;
            let code = r.u8(&format!("field `{name}`'s dtype (u8)"))?;
            let dtype = Dtype::from_code(code).ok_or_else(|| {
                err(dt_at, format!("field `{name}`: unknown dtype {code} (expected 1..=11)"))
            })?;
            let offset = r.u64(&format!("field `{name}`'s data offset (u64)"))?;
            let mut shape = Vec::with_capacity(usize::from(ndim).min(16));
            for j in 0..ndim {
                shape.push(r.u64(&format!("field `{name}`'s size along axis {j} (u64)"))?);
            }
            let len = shape
                .iter()
                .try_fold(dtype.size() as u64, |a, &s| a.checked_mul(s))
                .ok_or_else(|| err(start, format!("field `{name}`: shape {shape:?} overflows")))?;
            let end = offset.checked_add(len).filter(|&e| e <= bytes.len() as u64);
            let Some(end) = end else {
                return Err(err(
                    offset as usize,
                    format!(
                        "field `{name}` ({len} bytes of {dtype:?}, shape {shape:?}) should end at \
                         byte {} but the file has {} bytes (truncated?)",
                        offset.saturating_add(len),
                        bytes.len()
                    ),
                ));
            };
            if seen.insert(name.clone(), ()).is_some() {
                return Err(err(start, format!("field `{name}` appears twice")));
            }
            let data = bytes[offset as usize..end as usize].to_vec();
            fields.push((name, Field { dtype, shape, bytes: data, offset }));
        }
        Ok(TensorFile { fields })
    }

    /// Checks that field `name` exists with `dtype` and rank `ndim`; the error says what was
    /// found (and at which offset its data stands).
    pub fn expect(&self, name: &str, dtype: Dtype, ndim: usize) -> Result<&Field, TensorError> {
        let f = self.get(name).ok_or_else(|| err(0, format!("no field `{name}`")))?;
        if f.dtype != dtype {
            return Err(err(
                f.offset as usize,
                format!("field `{name}` is {:?}; expected {dtype:?}", f.dtype),
            ));
        }
        if f.shape.len() != ndim {
            return Err(err(
                f.offset as usize,
                format!("field `{name}` has shape {:?}; expected {ndim} axes", f.shape),
            ));
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_bit_exact_and_aligned() {
        let mut t = TensorFile::default();
        t.insert("description", Field::u8(&[3], b"abc"));
        t.insert("x", Field::f32(&[2, 2], &[1.0, f32::MIN_POSITIVE, -0.0, 1e30]));
        let bytes = t.to_bytes();
        let back = TensorFile::from_bytes(&bytes).unwrap();
        for (name, f) in &back.fields {
            assert_eq!(f.offset % 8, 0, "{name} aligned");
            assert_eq!(f.bytes, t.get(name).unwrap().bytes);
        }
        assert_eq!(back.get("x").unwrap().as_f32()[1].to_bits(), f32::MIN_POSITIVE.to_bits());
    }

    #[test]
    fn every_truncation_is_an_error_with_an_offset() {
        let mut t = TensorFile::default();
        t.insert("x", Field::f32(&[4], &[1.0, 2.0, 3.0, 4.0]));
        let bytes = t.to_bytes();
        for n in 0..bytes.len() {
            let e = TensorFile::from_bytes(&bytes[..n]).unwrap_err();
            assert!(e.offset <= n as u64 + 16, "{n}: {e}");
        }
    }
}
