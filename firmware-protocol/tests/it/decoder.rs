//! Decoder behaviour on hand-made streams: resynchronization after garbage, each typed
//! rejection (CRC, reserved byte, ID, length bounds) followed by the next packet, a packet
//! hidden inside a rejected candidate, timeouts (`resync`), and chunking independence.

use crate::common;
use common::{decode_all, hex, Owned};
use gonio_protocol::{DecodeError, Decoder};

const PING: &str = "H 01 03 00 01 19 4E";
const STATUS: &str = "H 01 08 00 55 00 A6 00 00 00 8C C0";

fn ok_packets(evs: &[Owned]) -> Vec<Owned> {
    evs.iter().filter(|e| !matches!(e, Owned::Error(_))).cloned().collect()
}

fn ping1() -> Owned {
    Owned::Instruction { id: 1, code: 1, params: vec![] }
}

fn status1() -> Owned {
    Owned::Status { id: 1, err: 0, params: vec![0xA6, 0, 0, 0] }
}

#[test]
fn garbage_before_between_and_after() {
    let mut s = hex("00 13 FF FE FF FF 55");
    s.extend(hex(PING));
    s.extend(hex("FF FF FF"));
    s.extend(hex(STATUS));
    s.extend(hex("FD FD"));
    for chunk in [1, 2, 3, 7, 100] {
        let evs = decode_all::<64>(&s, chunk);
        assert_eq!(evs, vec![ping1(), status1()], "chunk {chunk}");
    }
}

#[test]
fn bad_crc_is_reported_and_the_next_packet_comes_out() {
    let mut bad = hex(STATUS);
    bad[9] ^= 0x40; // a data bit
    let mut s = bad.clone();
    s.extend(hex(PING));
    let evs = decode_all::<64>(&s, 1);
    assert!(matches!(evs[0], Owned::Error(DecodeError::Crc { id: 1, .. })), "{evs:?}");
    assert_eq!(ok_packets(&evs), vec![ping1()]);
}

#[test]
fn reserved_id_and_length_errors() {
    type Check = fn(&Owned) -> bool;
    let cases: [(&str, Check); 4] = [
        ("FF FF FD 01", |e| matches!(e, Owned::Error(DecodeError::Reserved(1)))),
        ("H FD 03 00", |e| matches!(e, Owned::Error(DecodeError::BadId(0xFD)))),
        ("H 01 02 00", |e| matches!(e, Owned::Error(DecodeError::LengthTooShort { len: 2, .. }))),
        ("H 01 F0 00", |e| {
            matches!(e, Owned::Error(DecodeError::TooLong { len: 0xF0, max: 64, .. }))
        }),
    ];
    for (prefix, is_err) in cases {
        let mut s = hex(prefix);
        s.extend(hex(PING));
        let evs = decode_all::<64>(&s, 1);
        assert!(is_err(&evs[0]), "{prefix}: {evs:?}");
        assert_eq!(ok_packets(&evs), vec![ping1()], "{prefix}");
    }
    // A status needs INST and ERR: Length 3 with INST 0x55 is too short.
    let mut w = hex("H 01 03 00 55");
    let c = gonio_protocol::crc::crc16(&w).to_le_bytes();
    w.extend(c);
    assert!(matches!(
        decode_all::<64>(&w, 1)[..],
        [Owned::Error(DecodeError::LengthTooShort { len: 3, min: 4, .. })]
    ));
}

#[test]
fn stuffed_header_lookalike_is_not_a_header() {
    // `FF FF FD FD` is stuffed data: skipped silently, no error.
    let mut s = hex("FF FF FD FD 00");
    s.extend(hex(PING));
    assert_eq!(decode_all::<64>(&s, 1), vec![ping1()]);
}

#[test]
fn packet_inside_a_rejected_candidate_is_recovered() {
    // A false header claiming 20 bytes swallows a whole ping; its CRC fails, the rescan finds
    // the ping inside it.
    let mut s = hex("H 05 14 00");
    s.extend(hex(PING));
    s.extend(hex("00 00 00 00 00 00 00 00 00 00"));
    s.extend(hex(STATUS));
    let evs = decode_all::<64>(&s, 1);
    assert!(matches!(evs[0], Owned::Error(DecodeError::Crc { id: 5, .. })), "{evs:?}");
    assert_eq!(ok_packets(&evs), vec![ping1(), status1()]);
}

#[test]
fn resync_after_timeout_recovers_a_trapped_packet() {
    // The false candidate waits for 20 bytes that never come; a reply timeout calls resync.
    let mut s = hex("H 05 14 00");
    s.extend(hex(PING));
    let mut dec = Decoder::<64>::new();
    let mut input = &s[..];
    assert!(dec.feed(&mut input).is_none());
    assert!(dec.is_mid_packet());
    dec.resync();
    let mut got = Vec::new();
    while let Some(ev) = dec.poll() {
        got.push(common::owned(ev));
    }
    assert_eq!(got, vec![ping1()]);
    assert!(!dec.is_mid_packet());
}

#[test]
fn clear_discards_partial_input() {
    let s = hex(PING);
    let mut dec = Decoder::<64>::new();
    let mut input = &s[..6];
    assert!(dec.feed(&mut input).is_none());
    dec.clear();
    let mut input = &s[..];
    let evs: Vec<_> = core::iter::from_fn(|| dec.feed(&mut input).map(common::owned)).collect();
    assert_eq!(evs, vec![ping1()]);
    assert_eq!(dec.stats().packets, 1);
}

#[test]
fn echo_then_reply_both_come_out_in_order() {
    let mut s = hex("H 01 07 00 02 84 00 04 00 1D 15");
    s.extend(hex(STATUS));
    let evs = decode_all::<64>(&s, 3);
    assert_eq!(
        evs,
        vec![Owned::Instruction { id: 1, code: 2, params: hex("84 00 04 00") }, status1()]
    );
}

#[test]
fn largest_packet_fits_exactly() {
    let data = [0x11u8; 64 - 12];
    let mut buf = [0u8; 64];
    let n = gonio_protocol::encode::write(&mut buf, 1, 0, &data).unwrap();
    assert_eq!(n, 64);
    assert_eq!(ok_packets(&decode_all::<64>(&buf, 5)).len(), 1);
    assert!(matches!(decode_all::<63>(&buf, 5)[0], Owned::Error(DecodeError::TooLong { .. })));
}
