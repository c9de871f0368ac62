//! Codec throughput (criterion): encode and decode of a Sync Write of three Goal Positions, and
//! of a stream of Sync Read status packets (4-byte Present Position from IDs 1–3). Each
//! benchmark reports bytes/s; packets/s = packets per iteration / time per iteration. At 1 Mbps
//! a byte takes 10 µs on the wire, the yardstick for the ratio in the report.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gonio_protocol::{encode, Decoder, Instruction, Packet, StatusError};
use std::hint::black_box;

const STREAM_PACKETS: usize = 300;

fn sync_write_packet(buf: &mut [u8], goals: [u32; 3]) -> usize {
    let g: [[u8; 4]; 3] = goals.map(u32::to_le_bytes);
    encode::sync_write(buf, 116, 4, &[(1, &g[0]), (2, &g[1]), (3, &g[2])]).unwrap_or(0)
}

fn status_stream() -> Vec<u8> {
    let mut s = Vec::new();
    let mut buf = [0u8; 32];
    for k in 0..STREAM_PACKETS {
        let id = (k % 3) as u8 + 1;
        let pos = (k as u32 * 977) % 4096;
        let n = encode::status(&mut buf, id, StatusError::OK, &pos.to_le_bytes()).unwrap_or(0);
        s.extend_from_slice(&buf[..n]);
    }
    s
}

fn bench(c: &mut Criterion) {
    let mut buf = [0u8; 64];
    let n = sync_write_packet(&mut buf, [1000, 2000, 3000]);
    let sw = buf[..n].to_vec();

    let mut g = c.benchmark_group("sync_write_3_goals");
    g.throughput(Throughput::Bytes(sw.len() as u64));
    g.bench_function("encode", |b| {
        let mut out = [0u8; 64];
        b.iter(|| sync_write_packet(&mut out, black_box([1000, 2000, 3000])))
    });
    let mut dec = Decoder::<256>::new();
    g.bench_function("decode", |b| {
        b.iter(|| {
            let mut input = black_box(&sw[..]);
            let mut sum = 0u32;
            while let Some(ev) = dec.feed(&mut input) {
                if let Ok(Packet::Instruction(p)) = ev {
                    if let Ok(Instruction::SyncWrite(s)) = p.instruction() {
                        for (id, d) in s.entries() {
                            sum += id as u32 + u32::from_le_bytes([d[0], d[1], d[2], d[3]]);
                        }
                    }
                }
            }
            sum
        })
    });
    g.finish();

    let stream = status_stream();
    let mut g = c.benchmark_group("sync_read_status_stream_300");
    g.throughput(Throughput::Bytes(stream.len() as u64));
    g.bench_function("encode", |b| {
        let mut out = vec![0u8; stream.len()];
        b.iter(|| {
            let mut at = 0;
            for k in 0..STREAM_PACKETS {
                let pos = black_box(k as u32);
                let id = (k % 3) as u8 + 1;
                at += encode::status(&mut out[at..], id, StatusError::OK, &pos.to_le_bytes())
                    .unwrap_or(0);
            }
            at
        })
    });
    let mut dec = Decoder::<256>::new();
    g.bench_function("decode", |b| {
        b.iter(|| {
            let mut input = black_box(&stream[..]);
            let mut sum = 0u64;
            while let Some(ev) = dec.feed(&mut input) {
                if let Ok(Packet::Status(s)) = ev {
                    let p = s.params;
                    sum += u32::from_le_bytes([p[0], p[1], p[2], p[3]]) as u64;
                }
            }
            sum
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
