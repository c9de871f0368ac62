//! Packet sizes on the wire as `const fn`s — header, ID, Length, INST, [ERR,] parameters, CRC,
//! before byte stuffing (which can only add) — and how long bytes take at a baud rate (10 bits
//! each: start, 8 data, stop). The one place these sums live: the host's timeouts and the
//! simulator's wire timing use them. Owns arithmetic only, no encoding.

use crate::PREFIX_LEN;

/// Bytes of the CRC that closes every packet.
pub const CRC_LEN: usize = 2;
/// Bit times per byte on the line: start, 8 data, stop.
pub const BITS_PER_BYTE: u32 = 10;

/// An instruction packet with `params` parameter bytes: header, ID, Length, INST, CRC.
pub const fn instruction_len(params: usize) -> usize {
    PREFIX_LEN + 1 + params + CRC_LEN
}

/// A status packet with `data` parameter bytes: header, ID, Length, INST, ERR, CRC.
pub const fn status_len(data: usize) -> usize {
    PREFIX_LEN + 2 + data + CRC_LEN
}

/// Ping: no parameters.
pub const fn ping_len() -> usize {
    instruction_len(0)
}

/// Read or Write of `data` bytes: address (2) and length (2) or the data.
pub const fn read_len() -> usize {
    instruction_len(4)
}

/// Write of `data` bytes at one address.
pub const fn write_len(data: usize) -> usize {
    instruction_len(2 + data)
}

/// Sync Read from `ids` devices: address, length, one ID each.
pub const fn sync_read_len(ids: usize) -> usize {
    instruction_len(4 + ids)
}

/// Sync Write of `data` bytes to each of `ids` devices: address, length, (ID, data) each.
pub const fn sync_write_len(ids: usize, data: usize) -> usize {
    instruction_len(4 + ids * (1 + data))
}

/// One device's block in a Fast Sync/Bulk Read reply: ERR, ID, data, CRC.
pub const fn fast_block_len(data: usize) -> usize {
    2 + data + CRC_LEN
}

/// A Fast Sync/Bulk Read reply whose blocks total `block_bytes` (Σ [`fast_block_len`]):
/// header, ID, Length, INST, blocks (the last block's CRC is the packet's).
pub const fn fast_status_len(block_bytes: usize) -> usize {
    PREFIX_LEN + 1 + block_bytes
}

/// Seconds one byte takes on the line at `baud` (∞ at 0 baud).
pub const fn byte_time_s(baud: u32) -> f64 {
    BITS_PER_BYTE as f64 / baud as f64
}

/// Nanoseconds `bytes` take on the line at `baud`, rounded up (a 0 baud counts as 1).
pub const fn wire_time_ns(bytes: usize, baud: u32) -> u64 {
    let baud = if baud == 0 { 1 } else { baud as u128 };
    let bits = bytes as u128 * BITS_PER_BYTE as u128;
    (bits * 1_000_000_000).div_ceil(baud) as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode;

    /// Every size against what the encoders produce (no stuffing in these packets).
    #[test]
    fn sizes_match_the_encoders() {
        let mut b = [0u8; 256];
        assert_eq!(encode::ping(&mut b, 1).unwrap(), ping_len());
        assert_eq!(encode::read(&mut b, 1, 132, 4).unwrap(), read_len());
        assert_eq!(encode::write(&mut b, 1, 116, &[1, 2, 3, 4]).unwrap(), write_len(4));
        assert_eq!(encode::sync_read(&mut b, 132, 4, &[1, 2, 3]).unwrap(), sync_read_len(3));
        let e: [(u8, &[u8]); 3] = [(1, &[1, 2, 3, 4]), (2, &[5, 6, 7, 8]), (3, &[9, 10, 11, 12])];
        assert_eq!(encode::sync_write(&mut b, 116, 4, &e).unwrap(), sync_write_len(3, 4));
        let st = crate::StatusError::OK;
        assert_eq!(encode::status(&mut b, 1, st, &[0x20, 0x03, 38]).unwrap(), status_len(3));
        // e-Manual: Ping's status is 14 bytes, a Read of 4 bytes 15, an instruction 10 + params.
        assert_eq!((status_len(3), status_len(4), read_len()), (14, 15, 14));
    }

    #[test]
    fn fast_reply_size_matches_the_assembler() {
        let mut b = [0u8; 64];
        let blocks = 3 * fast_block_len(4);
        let mut asm = crate::FastReplyAssembler::new(&mut b, blocks).unwrap();
        for id in 1..=3 {
            asm.push(crate::StatusError::OK, id, &[0, 0, 0, 0]).unwrap();
        }
        assert_eq!(asm.finish().unwrap(), fast_status_len(blocks));
    }

    #[test]
    fn wire_time_is_ten_bits_a_byte_rounded_up() {
        assert_eq!(wire_time_ns(100, 1_000_000), 1_000_000);
        assert_eq!(wire_time_ns(1, 57_600), 173_612); // 10 / 57600 s = 173 611.1 ns
        assert_eq!(byte_time_s(1_000_000), 1e-5);
    }
}
