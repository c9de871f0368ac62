//! Property tests (case count from PROPTEST_CASES, 256 by default): stuffing inverts and hides
//! headers; encode → decode round trips for arbitrary instruction and status packets whose
//! parameters are full of `FF FF FD` runs; valid packets interleaved with noise all come out in
//! order; arbitrary bytes never panic the decoder, the parser, the Fast splitter or a device.

use crate::common;
use common::{owned, Owned};
use gonio_protocol::device::{handle, SimpleDevice};
use gonio_protocol::encode::{self, PacketWriter};
use gonio_protocol::stuffing::{stuff, stuffed_len, unstuff_in_place};
use gonio_protocol::table::x_series;
use gonio_protocol::{Decoder, Instruction, Packet, StatusError};
use proptest::prelude::*;

/// Bytes biased toward the ones that matter to framing.
fn wire_byte() -> impl Strategy<Value = u8> {
    prop_oneof![3 => Just(0xFF), 2 => Just(0xFD), 1 => Just(0x00), 1 => Just(0x55), 3 => any::<u8>()]
}

fn bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(wire_byte(), 0..max)
}

fn any_id() -> impl Strategy<Value = u8> {
    prop_oneof![0u8..=252, Just(0xFE)]
}

/// An arbitrary well-formed packet: (wire bytes, expected decode).
fn packet() -> impl Strategy<Value = (Vec<u8>, Owned)> {
    let instr = (any_id(), any::<u8>().prop_filter("not status", |c| *c != 0x55), bytes(40))
        .prop_map(|(id, code, params)| {
            let mut b = vec![0u8; 200];
            let mut w = PacketWriter::new(&mut b, id);
            w.push(code);
            w.extend(&params);
            let n = w.finish().unwrap();
            b.truncate(n);
            (b, Owned::Instruction { id, code, params })
        });
    let status = (0u8..=252, any::<u8>(), bytes(40)).prop_map(|(id, err, params)| {
        let mut b = vec![0u8; 200];
        let n = encode::status(&mut b, id, StatusError::from_byte(err), &params).unwrap();
        b.truncate(n);
        (b, Owned::Status { id, err: StatusError::from_byte(err).to_byte(), params })
    });
    prop_oneof![instr, status]
}

/// Typed instructions with data full of framing bytes, for parse/encode round trips.
fn typed() -> impl Strategy<Value = (u8, Vec<u8>)> {
    let write = (any_id(), any::<u16>(), bytes(30).prop_filter("non-empty", |d| !d.is_empty()))
        .prop_map(|(id, a, d)| {
            let mut b = vec![0u8; 128];
            let n = encode::write(&mut b, id, a, &d).unwrap();
            b.truncate(n);
            (id, b)
        });
    let sync_write = (any::<u16>(), 1u16..6, prop::collection::vec((any_id(), bytes(6)), 1..5))
        .prop_map(|(a, len, ents)| {
            let ents: Vec<(u8, Vec<u8>)> = ents
                .into_iter()
                .map(|(id, mut d)| {
                    d.resize(len as usize, 0xFF);
                    (id, d)
                })
                .collect();
            let refs: Vec<(u8, &[u8])> = ents.iter().map(|(i, d)| (*i, &d[..])).collect();
            let mut b = vec![0u8; 256];
            let n = encode::sync_write(&mut b, a, len, &refs).unwrap();
            b.truncate(n);
            (0xFE, b)
        });
    let bulk_write =
        prop::collection::vec((any_id(), any::<u16>(), bytes(8)), 1..4).prop_map(|ents| {
            let ents: Vec<(u8, u16, Vec<u8>)> = ents
                .into_iter()
                .map(|(i, a, mut d)| {
                    d.push(0xFD);
                    (i, a, d)
                })
                .collect();
            let refs: Vec<(u8, u16, &[u8])> =
                ents.iter().map(|(i, a, d)| (*i, *a, &d[..])).collect();
            let mut b = vec![0u8; 256];
            let n = encode::bulk_write(&mut b, &refs).unwrap();
            b.truncate(n);
            (0xFE, b)
        });
    let reads = (any::<u16>(), any::<u16>(), prop::collection::vec(wire_byte(), 1..8)).prop_map(
        |(a, l, ids)| {
            let mut b = vec![0u8; 128];
            let n = encode::fast_sync_read(&mut b, a, l, &ids).unwrap();
            b.truncate(n);
            (0xFE, b)
        },
    );
    prop_oneof![write, sync_write, bulk_write, reads]
}

fn decode_stream(s: &[u8], chunk: usize) -> Vec<Owned> {
    let mut dec = Decoder::<256>::new();
    let mut out = Vec::new();
    for piece in s.chunks(chunk) {
        let mut input = piece;
        while let Some(ev) = dec.feed(&mut input) {
            out.push(owned(ev));
        }
    }
    // End of stream = a reply timeout: give up on partial candidates until idle.
    while dec.is_mid_packet() {
        dec.resync();
        while let Some(ev) = dec.poll() {
            out.push(owned(ev));
        }
    }
    out
}

proptest! {
    #[test]
    fn stuffing_inverts_and_hides_headers(data in bytes(64)) {
        let mut out = vec![0u8; stuffed_len(&data)];
        let n = stuff(&data, &mut out).unwrap();
        prop_assert_eq!(n, out.len());
        for w in out.windows(4) {
            prop_assert!(!(w[..3] == [0xFF, 0xFF, 0xFD] && w[3] != 0xFD), "header in {:02X?}", out);
        }
        let m = unstuff_in_place(&mut out);
        prop_assert_eq!(&out[..m], &data[..]);
    }

    #[test]
    fn packets_round_trip((wire, want) in packet(), chunk in 1usize..16) {
        prop_assert_eq!(decode_stream(&wire, chunk), vec![want]);
    }

    #[test]
    fn typed_instructions_round_trip((id, wire) in typed()) {
        let mut dec = Decoder::<256>::new();
        let mut input = &wire[..];
        let Some(Ok(Packet::Instruction(p))) = dec.feed(&mut input) else {
            return Err(TestCaseError::fail("no instruction"));
        };
        let inst = p.instruction().map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut b = [0u8; 256];
        let n = inst.encode(id, &mut b).unwrap();
        prop_assert_eq!(&b[..n], &wire[..]);
    }

    #[test]
    fn packets_in_noise_all_come_out(
        parts in prop::collection::vec((bytes(24), packet()), 1..6),
        tail in bytes(24),
        chunk in 1usize..32,
    ) {
        let mut stream = Vec::new();
        let mut want = Vec::new();
        for (noise, (wire, p)) in &parts {
            stream.extend(noise);
            stream.extend(wire);
            want.push(p.clone());
        }
        stream.extend(&tail);
        let got: Vec<Owned> =
            decode_stream(&stream, chunk).into_iter().filter(|e| !matches!(e, Owned::Error(_))).collect();
        // Every sent packet comes out, in order (noise could only add a packet by a CRC fluke).
        let mut it = got.iter();
        for w in &want {
            prop_assert!(it.any(|g| g == w), "missing {:?} in {:?}", w, got);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(
        s in prop::collection::vec(wire_byte(), 0..600),
        chunk in 1usize..64,
        resync_every in 0usize..5,
    ) {
        let mut dec = Decoder::<128>::new();
        let mut dev = SimpleDevice::new(&x_series::XM430_W350, 1);
        let mut out = [0u8; 300];
        for (k, piece) in s.chunks(chunk).enumerate() {
            let mut input = piece;
            while let Some(ev) = dec.feed(&mut input) {
                match ev {
                    Ok(Packet::Instruction(p)) => {
                        let _ = handle(&mut dev, &p, &mut out);
                    }
                    Ok(Packet::FastStatus(f)) => {
                        for b in f.blocks(piece.iter().map(|&x| x as u16 % 7)) { let _ = b; }
                        for b in f.sync_blocks(4, 3) { let _ = b; }
                    }
                    _ => {}
                }
            }
            if resync_every > 0 && k % resync_every == 0 {
                dec.resync();
                while dec.poll().is_some() {}
            }
        }
    }

    #[test]
    fn parser_and_handler_never_panic(id in any_id(), code in any::<u8>(), params in bytes(40)) {
        let _ = Instruction::parse(code, &params);
        let mut dev = SimpleDevice::new(&x_series::XM430_W350, 1);
        let p = gonio_protocol::InstructionPacket { id, code, params: &params };
        let mut out = [0u8; 300];
        let _ = handle(&mut dev, &p, &mut out);
        let mut tiny = [0u8; 5];
        let _ = handle(&mut dev, &p, &mut tiny);
    }

    #[test]
    fn encoders_report_short_buffers(len in 0usize..20, data in bytes(16)) {
        let mut b = vec![0u8; len];
        match encode::write(&mut b, 1, 116, &data) {
            Ok(n) => prop_assert!(n <= len),
            Err(gonio_protocol::EncodeError::BufferTooSmall { needed, capacity }) => {
                prop_assert_eq!(capacity, len);
                let body: Vec<u8> = [0x03, 0x74, 0x00].iter().chain(&data).copied().collect();
                prop_assert_eq!(needed, 7 + stuffed_len(&body) + 2);
            }
            Err(e) => return Err(TestCaseError::fail(e.to_string())),
        }
    }
}
