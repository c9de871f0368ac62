//! Byte stuffing of the packet body (INST through the last parameter): every `FF FF FD` in the
//! original bytes is followed by an extra `FD` on the wire, so the body never looks like a
//! header. Owns the rule both ways; framing (Length, CRC) belongs to `encode` and `decoder`.

use crate::error::EncodeError;

/// Streaming stuffer: tells, byte by byte, whether an extra `FD` must follow.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stuffer {
    prev: [u8; 2],
}

impl Stuffer {
    /// A stuffer at the start of a body.
    pub const fn new() -> Self {
        Stuffer { prev: [0, 0] }
    }

    /// Records `b` (an original byte); true when `b` completes `FF FF FD` and so must be
    /// followed by a stuffed `FD`.
    #[inline]
    pub fn push(&mut self, b: u8) -> bool {
        let hit = b == 0xFD && self.prev == [0xFF, 0xFF];
        self.prev = [self.prev[1], b];
        hit
    }
}

/// Length of `data` once stuffed.
pub fn stuffed_len(data: &[u8]) -> usize {
    let mut s = Stuffer::new();
    data.iter().map(|&b| if s.push(b) { 2 } else { 1 }).sum()
}

/// Stuffs `data` into `out`, returning the number of bytes written.
pub fn stuff(data: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    let needed = stuffed_len(data);
    if out.len() < needed {
        return Err(EncodeError::BufferTooSmall { needed, capacity: out.len() });
    }
    let mut s = Stuffer::new();
    let mut n = 0;
    for &b in data {
        out[n] = b;
        n += 1;
        if s.push(b) {
            out[n] = 0xFD;
            n += 1;
        }
    }
    Ok(n)
}

/// Removes stuffing in place and returns the unstuffed length: after original bytes
/// `FF FF FD`, a following `FD` is dropped. Lenient: a missing stuffed byte is not an error
/// (the CRC has already vouched for the bytes).
pub fn unstuff_in_place(buf: &mut [u8]) -> usize {
    let mut s = Stuffer::new();
    let (mut r, mut w) = (0, 0);
    while r < buf.len() {
        let b = buf[r];
        buf[w] = b;
        w += 1;
        r += 1;
        if s.push(b) && r < buf.len() && buf[r] == 0xFD {
            r += 1;
        }
    }
    w
}
