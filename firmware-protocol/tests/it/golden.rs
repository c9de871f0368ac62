//! Every golden vector of the reference (shared/reference/dynamixel.md), both ways: our
//! encoder gives exactly the bytes, and our decoder gives back the fields. Includes the two
//! vectors the e-manual prints wrong (Backup restore, Fast Bulk Read), the stuffed Write and the
//! CRC check value.

use crate::common;
use common::{decode_one, hex, Owned};
use gonio_protocol::instruction::code;
use gonio_protocol::{crc, encode, BackupOp, FactoryResetOption, Instruction, StatusError};
use gonio_protocol::{Decoder, FastReplyAssembler, Packet};

fn enc(f: impl FnOnce(&mut [u8]) -> Result<usize, gonio_protocol::EncodeError>) -> Vec<u8> {
    let mut buf = [0u8; 256];
    let n = f(&mut buf).expect("encode");
    buf[..n].to_vec()
}

fn inst(id: u8, code: u8, params: &str) -> Owned {
    Owned::Instruction { id, code, params: hex(params) }
}

fn stat(id: u8, params: &str) -> Owned {
    Owned::Status { id, err: 0, params: hex(params) }
}

/// Encodes with `f`, compares with `wire`, decodes `wire`, compares with `fields`, and checks
/// that the parsed instruction re-encodes to the same bytes.
fn both_ways(
    name: &str,
    f: impl FnOnce(&mut [u8]) -> Result<usize, gonio_protocol::EncodeError>,
    wire: &str,
    fields: Owned,
) {
    let want = hex(wire);
    assert_eq!(enc(f), want, "{name}: encoded bytes");
    let got = decode_one(&want);
    assert_eq!(got, fields, "{name}: decoded fields");
    if let Owned::Instruction { id, code, params } = &got {
        let i = Instruction::parse(*code, params).expect("parse");
        assert_eq!(enc(|b| i.encode(*id, b)), want, "{name}: parsed instruction re-encodes");
    }
}

#[test]
fn crc_check_value() {
    assert_eq!(crc::crc16(b"123456789"), 0xFEE8);
    // Running form equals one pass.
    assert_eq!(crc::update(crc::crc16(b"1234"), b"56789"), 0xFEE8);
}

#[test]
fn ping_vectors() {
    both_ways("ping 1", |b| encode::ping(b, 1), "H 01 03 00 01 19 4E", inst(1, code::PING, ""));
    both_ways("ping bcast", |b| encode::ping(b, 0xFE), "H FE 03 00 01 31 42", inst(0xFE, 1, ""));
    both_ways(
        "ping status 1",
        |b| encode::status(b, 1, StatusError::OK, &[0x06, 0x04, 0x26]),
        "H 01 07 00 55 00 06 04 26 65 5D",
        stat(1, "06 04 26"),
    );
    both_ways(
        "ping status 2",
        |b| encode::status(b, 2, StatusError::OK, &[0x06, 0x04, 0x26]),
        "H 02 07 00 55 00 06 04 26 6F 6D",
        stat(2, "06 04 26"),
    );
}

#[test]
fn read_write_vectors() {
    both_ways(
        "read",
        |b| encode::read(b, 1, 132, 4),
        "H 01 07 00 02 84 00 04 00 1D 15",
        inst(1, code::READ, "84 00 04 00"),
    );
    both_ways(
        "read status",
        |b| encode::status(b, 1, StatusError::OK, &166u32.to_le_bytes()),
        "H 01 08 00 55 00 A6 00 00 00 8C C0",
        stat(1, "A6 00 00 00"),
    );
    both_ways(
        "write",
        |b| encode::write(b, 1, 116, &512u32.to_le_bytes()),
        "H 01 09 00 03 74 00 00 02 00 00 CA 89",
        inst(1, code::WRITE, "74 00 00 02 00 00"),
    );
    both_ways(
        "empty ok",
        |b| encode::status(b, 1, StatusError::OK, &[]),
        "H 01 04 00 55 00 A1 0C",
        stat(1, ""),
    );
    both_ways(
        "reg write",
        |b| encode::reg_write(b, 1, 104, &200u32.to_le_bytes()),
        "H 01 09 00 04 68 00 C8 00 00 00 AE 8E",
        inst(1, code::REG_WRITE, "68 00 C8 00 00 00"),
    );
    both_ways(
        "stuffed write",
        |b| encode::write(b, 1, 224, &[0xFF, 0xFF, 0xFD]),
        "H 01 09 00 03 E0 00 FF FF FD FD 5B 65",
        inst(1, code::WRITE, "E0 00 FF FF FD"),
    );
}

#[test]
fn control_vectors() {
    both_ways("action", |b| encode::action(b, 1), "H 01 03 00 05 02 CE", inst(1, 5, ""));
    both_ways(
        "factory reset",
        |b| encode::factory_reset(b, 1, FactoryResetOption::ExceptId),
        "H 01 04 00 06 01 A1 E6",
        inst(1, code::FACTORY_RESET, "01"),
    );
    both_ways("reboot", |b| encode::reboot(b, 1), "H 01 03 00 08 2F 4E", inst(1, 8, ""));
    both_ways(
        "clear",
        |b| encode::clear(b, 1),
        "H 01 08 00 10 01 44 58 4C 22 B1 DC",
        inst(1, code::CLEAR, "01 44 58 4C 22"),
    );
    both_ways(
        "backup store",
        |b| encode::backup(b, 1, BackupOp::Store),
        "H 01 08 00 20 01 43 54 52 4C 16 F5",
        inst(1, code::BACKUP, "01 43 54 52 4C"),
    );
    // Corrected vector: the e-manual prints `92 F5`.
    both_ways(
        "backup restore",
        |b| encode::backup(b, 1, BackupOp::Restore),
        "H 01 08 00 20 02 43 54 52 4C 9E F5",
        inst(1, code::BACKUP, "02 43 54 52 4C"),
    );
    let misprint = hex("H 01 08 00 20 02 43 54 52 4C 92 F5");
    assert!(matches!(decode_one(&misprint), Owned::Error(gonio_protocol::DecodeError::Crc { .. })));
}

#[test]
fn group_vectors() {
    both_ways(
        "sync read",
        |b| encode::sync_read(b, 132, 4, &[1, 2]),
        "H FE 09 00 82 84 00 04 00 01 02 CE FA",
        inst(0xFE, code::SYNC_READ, "84 00 04 00 01 02"),
    );
    both_ways(
        "sync read status 2",
        |b| encode::status(b, 2, StatusError::OK, &2079u32.to_le_bytes()),
        "H 02 08 00 55 00 1F 08 00 00 BA BE",
        stat(2, "1F 08 00 00"),
    );
    both_ways(
        "sync write",
        |b| {
            encode::sync_write(b, 116, 4, &[(1, &150u32.to_le_bytes()), (2, &170u32.to_le_bytes())])
        },
        "H FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",
        inst(0xFE, code::SYNC_WRITE, "74 00 04 00 01 96 00 00 00 02 AA 00 00 00"),
    );
    both_ways(
        "bulk read",
        |b| encode::bulk_read(b, &[(1, 144, 2), (2, 146, 1)]),
        "H FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05",
        inst(0xFE, code::BULK_READ, "01 90 00 02 00 02 92 00 01 00"),
    );
    both_ways(
        "bulk read status 1",
        |b| encode::status(b, 1, StatusError::OK, &119u16.to_le_bytes()),
        "H 01 06 00 55 00 77 00 C3 69",
        stat(1, "77 00"),
    );
    both_ways(
        "bulk read status 2",
        |b| encode::status(b, 2, StatusError::OK, &[36]),
        "H 02 05 00 55 00 24 8B A9",
        stat(2, "24"),
    );
    both_ways(
        "bulk write",
        |b| encode::bulk_write(b, &[(1, 32, &160u16.to_le_bytes()), (2, 31, &[80])]),
        "H FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68",
        inst(0xFE, code::BULK_WRITE, "01 20 00 02 00 A0 00 02 1F 00 01 00 50"),
    );
    both_ways(
        "fast sync read",
        |b| encode::fast_sync_read(b, 132, 4, &[3, 7, 4]),
        "H FE 0A 00 8A 84 00 04 00 03 07 04 20 F2",
        inst(0xFE, code::FAST_SYNC_READ, "84 00 04 00 03 07 04"),
    );
    // Corrected vector: the e-manual prints `20 F2`.
    both_ways(
        "fast bulk read",
        |b| encode::fast_bulk_read(b, &[(3, 132, 4), (7, 124, 2), (4, 146, 1)]),
        "H FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00 DA 2D",
        inst(0xFE, code::FAST_BULK_READ, "03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00"),
    );
    let misprint = hex("H FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00 20 F2");
    assert!(matches!(decode_one(&misprint), Owned::Error(gonio_protocol::DecodeError::Crc { .. })));
}

/// Decodes `wire` as a Fast reply and returns `(id, err, data)` per block.
fn fast_blocks(wire: &[u8], lens: &[u16]) -> Vec<(u8, u8, Vec<u8>)> {
    let mut dec = Decoder::<256>::new();
    let mut input = wire;
    let Some(Ok(Packet::FastStatus(f))) = dec.feed(&mut input) else { panic!("no fast status") };
    f.blocks(lens.iter().copied())
        .map(|b| b.map(|b| (b.id, b.error.to_byte(), b.data.to_vec())))
        .collect::<Result<_, _>>()
        .expect("blocks")
}

#[test]
fn fast_sync_read_status_vector() {
    let wire = hex(
        "H FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E",
    );
    let mut buf = [0u8; 64];
    let mut asm = FastReplyAssembler::new(&mut buf, 3 * 8).unwrap();
    for (id, v) in [(3u8, 166u32), (7, 2079), (4, 1023)] {
        asm.push(StatusError::OK, id, &v.to_le_bytes()).unwrap();
    }
    let n = asm.finish().unwrap();
    assert_eq!(buf[..n], wire[..]);
    let got = fast_blocks(&wire, &[4, 4, 4]);
    let parsed = gonio_protocol::FastStatus::parse(&wire).expect("parse kept bytes");
    assert_eq!(parsed.sync_blocks(4, 3).filter(|b| b.is_ok()).count(), 3);
    let mut bad = wire.clone();
    bad[10] ^= 4;
    assert!(gonio_protocol::FastStatus::parse(&bad).is_err());
    assert!(gonio_protocol::FastStatus::parse(&wire[..9]).is_err());
    let want: Vec<_> = [(3u8, 166u32), (7, 2079), (4, 1023)]
        .iter()
        .map(|&(i, v)| (i, 0, v.to_le_bytes().to_vec()))
        .collect();
    assert_eq!(got, want);
}

#[test]
fn fast_bulk_read_status_vector() {
    let wire = hex("H FE 14 00 55 00 03 A6 00 00 00 67 A4 00 07 A5 01 24 74 00 04 1F D9 C1");
    let blocks: [(u8, &[u8]); 3] = [(3, &[0xA6, 0, 0, 0]), (7, &[0xA5, 0x01]), (4, &[0x1F])];
    let mut buf = [0u8; 64];
    let mut asm = FastReplyAssembler::new(&mut buf, 8 + 6 + 5).unwrap();
    for (id, d) in blocks {
        asm.push(StatusError::OK, id, d).unwrap();
    }
    let n = asm.finish().unwrap();
    assert_eq!(buf[..n], wire[..]);
    let got = fast_blocks(&wire, &[4, 2, 1]);
    let want: Vec<_> = blocks.iter().map(|&(i, d)| (i, 0, d.to_vec())).collect();
    assert_eq!(got, want);
}

#[test]
fn fast_block_crc_corruption_is_caught_per_block() {
    // Flip a data bit of the middle block and fix the packet CRC so only the running CRC of
    // block 1 can see it.
    let mut wire = hex(
        "H FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E",
    );
    wire[16] ^= 0x01;
    let n = wire.len();
    let c = crc::crc16(&wire[..n - 2]).to_le_bytes();
    wire[n - 2..].copy_from_slice(&c);
    let mut dec = Decoder::<256>::new();
    let mut input = &wire[..];
    let Some(Ok(Packet::FastStatus(f))) = dec.feed(&mut input) else { panic!("no fast status") };
    let r: Vec<_> = f.sync_blocks(4, 3).collect();
    assert!(r[0].is_ok());
    assert!(matches!(r[1], Err(gonio_protocol::DecodeError::BlockCrc { index: 1, id: 7, .. })));
    assert_eq!(r.len(), 2, "iteration stops at the first bad block");
    // A wrong length for the request is a layout error, not a silent misparse.
    assert!(matches!(
        f.sync_blocks(2, 3).next(),
        Some(Err(gonio_protocol::DecodeError::BlockLayout { .. }))
    ));
}
