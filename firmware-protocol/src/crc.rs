//! CRC-16/UMTS as Protocol 2.0 uses it: polynomial 0x8005, init 0, not reflected, no final
//! XOR, stored low byte first. Table-driven (one 512-byte table built at compile time).
//! Owns only the checksum; where it is applied is the encoder's and decoder's business.

/// The 256-entry lookup table for polynomial 0x8005 (MSB first).
const TABLE: [u16; 256] = build_table();

const fn build_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x8005 } else { crc << 1 };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

/// Continues a CRC over more bytes: `update(update(0, a), b) == crc16(a ++ b)`.
#[inline]
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        let i = ((crc >> 8) as u8 ^ b) as usize;
        crc = (crc << 8) ^ TABLE[i];
    }
    crc
}

/// CRC-16/UMTS of `data` (init 0). `crc16(b"123456789") == 0xFEE8`.
#[inline]
pub fn crc16(data: &[u8]) -> u16 {
    update(0, data)
}
