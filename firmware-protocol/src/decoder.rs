//! The byte-at-a-time decoder: a state machine that finds headers, bounds Length by the
//! buffer size `N`, checks the CRC, unstuffs and yields [`Packet`]s. Usable on both sides of
//! the bus. Owns resynchronization: after any error it rescans the rejected bytes (minus the
//! first) for the next header, so a packet hidden behind garbage still comes out.
//!
//! It never panics and never allocates; it holds at most `N` bytes.

use crate::crc;
use crate::error::DecodeError;
use crate::fast::FastStatus;
use crate::packet::{InstructionPacket, Packet, StatusPacket};
use crate::status::StatusError;
use crate::stuffing::unstuff_in_place;
use crate::{BROADCAST_ID, MAX_DEVICE_ID, PREFIX_LEN, STATUS_INST};

/// Counters a decoder keeps (monotonic, wrapping).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Packets decoded successfully.
    pub packets: u32,
    /// Errors reported.
    pub errors: u32,
    /// Bytes skipped while looking for a header.
    pub skipped: u32,
}

/// A streaming decoder whose packets are at most `N` bytes on the wire (header to CRC).
/// `N` must be at least 11 (the smallest status packet).
///
/// ```
/// use gonio_protocol::{Decoder, Packet};
/// let mut dec = Decoder::<64>::new();
/// let mut input: &[u8] = &[0x00, 0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E];
/// match dec.feed(&mut input) {
///     Some(Ok(Packet::Instruction(p))) => assert_eq!((p.id, p.code), (1, 0x01)),
///     other => panic!("{other:?}"),
/// }
/// ```
pub struct Decoder<const N: usize> {
    buf: [u8; N],
    /// Start of the candidate packet in `buf`.
    start: usize,
    /// Bytes of the candidate processed so far (`buf[start..start + scan]`).
    scan: usize,
    /// End of stored bytes; `buf[start + scan..end]` await (re)processing.
    end: usize,
    /// Wire size of the candidate once its Length is known, else 0.
    need: usize,
    stats: DecoderStats,
}

impl<const N: usize> Default for Decoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Decoder<N> {
    /// A decoder with an empty buffer.
    pub const fn new() -> Self {
        Decoder {
            buf: [0; N],
            start: 0,
            scan: 0,
            end: 0,
            need: 0,
            stats: DecoderStats { packets: 0, errors: 0, skipped: 0 },
        }
    }

    /// The largest packet this decoder accepts, in wire bytes.
    pub const fn max_packet_len(&self) -> usize {
        N
    }

    /// Counters since creation.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Discards every stored byte (what "flush input" means for the decoder).
    pub fn clear(&mut self) {
        self.start = 0;
        self.scan = 0;
        self.end = 0;
        self.need = 0;
    }

    /// True when bytes of an unfinished candidate packet (or unprocessed bytes) are held.
    pub fn is_mid_packet(&self) -> bool {
        self.end > self.start
    }

    /// Gives up on the current candidate (e.g. after a reply timeout: its Length may have been
    /// garbage) and rescans its bytes after the first for a header. Call [`Decoder::poll`]
    /// afterwards to collect any packet found in them.
    pub fn resync(&mut self) {
        if self.end > self.start {
            self.drop_first();
        }
    }

    /// Processes buffered bytes only (after [`Decoder::resync`] or an error), without input.
    pub fn poll(&mut self) -> Option<Result<Packet<'_>, DecodeError>> {
        let mut empty: &[u8] = &[];
        self.feed(&mut empty)
    }

    /// Consumes bytes from the front of `input` one at a time until a packet or an error comes
    /// out (returned) or `input` is exhausted (`None`). Call again with the rest of `input`
    /// until it returns `None`: one call may consume no input when rescanned bytes held a packet.
    pub fn feed(&mut self, input: &mut &[u8]) -> Option<Result<Packet<'_>, DecodeError>> {
        loop {
            // Fast path inside a packet body: copy all but its last byte in one go (the last
            // byte goes through `step`, which completes the packet).
            if self.need > 0 && self.start + self.scan == self.end && self.scan + 1 < self.need {
                let take = (self.need - self.scan - 1).min(input.len());
                if take > 0 {
                    if self.end + take > N {
                        self.compact();
                    }
                    let (head, rest) = input.split_at(take);
                    self.buf[self.end..self.end + take].copy_from_slice(head);
                    self.end += take;
                    self.scan += take;
                    *input = rest;
                }
            }
            if self.start + self.scan >= self.end {
                let (&b, rest) = input.split_first()?;
                if self.end >= N {
                    self.compact();
                }
                if self.end >= N {
                    // Unreachable while candidates are bounded by N; recover rather than panic.
                    self.clear();
                }
                self.buf[self.end] = b;
                self.end += 1;
                *input = rest;
            }
            match self.step() {
                Step::More => {}
                Step::Error(e) => {
                    self.stats.errors = self.stats.errors.wrapping_add(1);
                    return Some(Err(e));
                }
                Step::Done => {
                    let (s, n) = (self.start, self.need);
                    self.start += n;
                    self.scan = 0;
                    self.need = 0;
                    if self.start == self.end {
                        // Only indices move: the packet's bytes stay put until the next call.
                        self.start = 0;
                        self.end = 0;
                    }
                    self.stats.packets = self.stats.packets.wrapping_add(1);
                    return Some(Ok(self.finish_packet(s, n)));
                }
            }
        }
    }

    fn compact(&mut self) {
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
    }

    /// Drops the candidate's first byte; the rest is rescanned.
    fn drop_first(&mut self) {
        self.start += 1;
        self.scan = 0;
        self.need = 0;
        if self.start >= self.end {
            self.start = 0;
            self.end = 0;
        }
    }

    fn skip(&mut self) {
        self.stats.skipped = self.stats.skipped.wrapping_add(1);
        self.drop_first();
    }

    fn fail(&mut self, e: DecodeError) -> Step {
        self.drop_first();
        Step::Error(e)
    }

    /// Processes the byte at `start + scan`.
    fn step(&mut self) -> Step {
        let b = self.buf[self.start + self.scan];
        match self.scan {
            0 | 1 => {
                if b == 0xFF {
                    self.scan += 1;
                } else {
                    self.skip();
                }
            }
            2 => {
                if b == 0xFD {
                    self.scan += 1;
                } else {
                    self.skip();
                }
            }
            3 => match b {
                0x00 => self.scan += 1,
                0xFD => self.skip(), // stuffed data, not a header
                other => return self.fail(DecodeError::Reserved(other)),
            },
            4 => {
                if b > MAX_DEVICE_ID && b != BROADCAST_ID {
                    return self.fail(DecodeError::BadId(b));
                }
                self.scan += 1;
            }
            5 => self.scan += 1,
            6 => {
                let id = self.buf[self.start + 4];
                let len = u16::from_le_bytes([self.buf[self.start + 5], b]);
                if len < 3 {
                    return self.fail(DecodeError::LengthTooShort { id, len, min: 3 });
                }
                if PREFIX_LEN + len as usize > N {
                    return self.fail(DecodeError::TooLong { id, len, max: N });
                }
                self.need = PREFIX_LEN + len as usize;
                self.scan += 1;
            }
            _ => {
                self.scan += 1;
                if self.scan == self.need {
                    return self.check();
                }
            }
        }
        Step::More
    }

    /// The candidate is complete: check CRC and the status minimum length.
    fn check(&mut self) -> Step {
        let pkt = &self.buf[self.start..self.start + self.need];
        let id = pkt[4];
        let n = pkt.len();
        let received = u16::from_le_bytes([pkt[n - 2], pkt[n - 1]]);
        let computed = crc::crc16(&pkt[..n - 2]);
        if computed != received {
            return self.fail(DecodeError::Crc { id, computed, received });
        }
        let inst = pkt[PREFIX_LEN];
        let len = (n - PREFIX_LEN) as u16;
        if inst == STATUS_INST && len < 4 {
            return self.fail(DecodeError::LengthTooShort { id, len, min: 4 });
        }
        Step::Done
    }

    fn finish_packet(&mut self, s: usize, n: usize) -> Packet<'_> {
        let id = self.buf[s + 4];
        let inst = self.buf[s + PREFIX_LEN];
        if inst == STATUS_INST && id == BROADCAST_ID {
            return Packet::FastStatus(FastStatus::new(&self.buf[s..s + n]));
        }
        let body = &mut self.buf[s + PREFIX_LEN..s + n - 2];
        let m = unstuff_in_place(body);
        let body = &self.buf[s + PREFIX_LEN..s + PREFIX_LEN + m];
        if inst == STATUS_INST {
            Packet::Status(StatusPacket {
                id,
                error: StatusError::from_byte(body[1]),
                params: &body[2..],
            })
        } else {
            Packet::Instruction(InstructionPacket { id, code: inst, params: &body[1..] })
        }
    }
}

enum Step {
    More,
    Done,
    Error(DecodeError),
}
