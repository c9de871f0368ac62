//! Fuzz target: arbitrary bytes into the decoder (first byte picks the chunk size), every
//! decoded instruction through the device handler, every Fast reply through the block splitter.
//! Run with `cargo +nightly fuzz run decoder` from firmware-protocol/ (not built in CI).
#![no_main]

use gonio_protocol::device::{handle, SimpleDevice};
use gonio_protocol::table::x_series;
use gonio_protocol::{Decoder, Packet};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&first, rest)) = data.split_first() else { return };
    let chunk = first as usize % 31 + 1;
    let mut dec = Decoder::<128>::new();
    let mut dev = SimpleDevice::new(&x_series::XM430_W350, 1);
    let mut out = [0u8; 300];
    for piece in rest.chunks(chunk) {
        let mut input = piece;
        while let Some(ev) = dec.feed(&mut input) {
            match ev {
                Ok(Packet::Instruction(p)) => {
                    let _ = handle(&mut dev, &p, &mut out);
                }
                Ok(Packet::FastStatus(f)) => {
                    for b in f.blocks(piece.iter().map(|&x| x as u16 % 9)) {
                        let _ = b;
                    }
                }
                _ => {}
            }
        }
        if first & 0x80 != 0 {
            dec.resync();
            while dec.poll().is_some() {}
        }
    }
});
