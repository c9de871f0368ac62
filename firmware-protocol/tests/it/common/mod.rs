//! Shared test helpers: hex parsing of the reference's notation (`H` = `FF FF FD 00`) and
//! decoding a whole byte string into owned packets.
#![allow(dead_code)]

use gonio_protocol::{DecodeError, Decoder, Packet};

/// Parses the reference's notation: hex bytes separated by spaces, `H` = `FF FF FD 00`.
pub fn hex(s: &str) -> Vec<u8> {
    let mut v = Vec::new();
    for tok in s.split_whitespace() {
        if tok == "H" {
            v.extend_from_slice(&[0xFF, 0xFF, 0xFD, 0x00]);
        } else {
            v.push(u8::from_str_radix(tok, 16).expect("test vector hex"));
        }
    }
    v
}

/// An owned copy of a decoded packet, for comparing streams.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Owned {
    Instruction { id: u8, code: u8, params: Vec<u8> },
    Status { id: u8, err: u8, params: Vec<u8> },
    Fast { bytes: Vec<u8> },
    Error(DecodeError),
}

pub fn owned(ev: Result<Packet<'_>, DecodeError>) -> Owned {
    match ev {
        Ok(Packet::Instruction(p)) => {
            Owned::Instruction { id: p.id, code: p.code, params: p.params.to_vec() }
        }
        Ok(Packet::Status(p)) => {
            Owned::Status { id: p.id, err: p.error.to_byte(), params: p.params.to_vec() }
        }
        Ok(Packet::FastStatus(f)) => Owned::Fast { bytes: f.bytes().to_vec() },
        Err(e) => Owned::Error(e),
    }
}

/// Feeds `bytes` to a fresh decoder, in chunks of `chunk` bytes, and collects every event.
pub fn decode_all<const N: usize>(bytes: &[u8], chunk: usize) -> Vec<Owned> {
    let mut dec = Decoder::<N>::new();
    let mut out = Vec::new();
    for piece in bytes.chunks(chunk.max(1)) {
        let mut input = piece;
        while let Some(ev) = dec.feed(&mut input) {
            out.push(owned(ev));
        }
    }
    out
}

/// Decodes a byte string that must hold exactly one valid packet.
pub fn decode_one(bytes: &[u8]) -> Owned {
    let evs = decode_all::<1024>(bytes, bytes.len());
    assert_eq!(evs.len(), 1, "expected one packet from {bytes:02X?}, got {evs:?}");
    evs.into_iter().next().unwrap()
}
