//! A capture-like loop on the in-process simulator under a paused clock: per cycle a Sync Write
//! of three goals, Sync Read polling (every 5 ms) until every axis is still, and one frame.
//! Prints wall time against the rig time it simulates (DESIGN.md §8).
//!
//! `cargo run --release -p gonio-sim --example capture_loop [CYCLES [POLL_MS]]` (default 1000
//! cycles, polling every 5, 10 and 20 ms).

use std::time::{Duration, Instant};

use gonio_protocol::{encode, Decoder, Packet};
use gonio_sim::{RigSpec, SimPort, SimRig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const GOAL: u16 = 116;
const MOVING: u16 = 122;
const TORQUE: u16 = 64;

struct Host {
    port: SimPort,
    dec: Decoder<1024>,
    buf: Vec<u8>,
}

impl Host {
    async fn send(&mut self, n: usize) {
        self.port.write_all(&self.buf[..n]).await.expect("in-process port");
    }

    /// Waits for `n` status packets (or 50 ms) and returns their first parameter bytes.
    async fn statuses(&mut self, n: usize) -> Vec<Vec<u8>> {
        let mut got = Vec::new();
        let mut b = [0u8; 512];
        while got.len() < n {
            let Ok(Ok(k)) =
                tokio::time::timeout(Duration::from_millis(50), self.port.read(&mut b)).await
            else {
                break;
            };
            let mut input: &[u8] = &b[..k];
            while let Some(ev) = self.dec.feed(&mut input) {
                if let Ok(Packet::Status(s)) = ev {
                    got.push(s.params.to_vec());
                }
            }
        }
        got
    }

    async fn write(&mut self, id: u8, addr: u16, data: &[u8]) {
        let n = encode::write(&mut self.buf, id, addr, data).expect("buffer");
        self.send(n).await;
        self.statuses(1).await;
    }
}

/// Runs `cycles` capture cycles polling every `poll_ms`; returns the rig seconds they took.
pub async fn capture(cycles: usize, poll_ms: u64) -> f64 {
    let sim = SimRig::start(RigSpec::default_rig()).expect("default rig");
    let mut host = Host { port: sim.connect(), dec: Decoder::new(), buf: vec![0u8; 512] };
    // The default config's profiles: 30°/s, 60°/s² at the arms (×3 at the motor), 60/120 turntable.
    for (id, pv, pa) in [(1u8, 66u32, 8u32), (2, 66, 8), (3, 44, 6)] {
        host.write(id, 9, &[0]).await; // Return Delay Time 0
        host.write(id, 108, &pa.to_le_bytes()).await;
        host.write(id, 112, &pv.to_le_bytes()).await;
        host.write(id, TORQUE, &[1]).await;
    }
    host.write(10, 64, &[1]).await; // light on
    let cam = sim.camera();
    let t0 = sim.rig_time_s();
    for k in 0..cycles {
        // An in-plane grid: θi steps of 5° over −60…60, θo 10…70, φo 0 / 180.
        let ti = -60.0 + 5.0 * (k % 25) as f64;
        let to = 10.0 + 5.0 * ((k / 25) % 13) as f64;
        let po = if (k / 325) % 2 == 0 { 180.0 } else { 0.0 };
        let per_deg = 4096.0 / 360.0;
        let goals = [
            (1u8, (ti * per_deg * 3.0).round() as i32),
            (2, (1024.0 + to * per_deg * 3.0).round() as i32),
            (3, (po * per_deg).round() as i32),
        ];
        let data: Vec<(u8, [u8; 4])> = goals.iter().map(|&(id, g)| (id, g.to_le_bytes())).collect();
        let entries: Vec<(u8, &[u8])> = data.iter().map(|(id, d)| (*id, &d[..])).collect();
        let n = encode::sync_write(&mut host.buf, GOAL, 4, &entries).expect("buffer");
        host.send(n).await;
        loop {
            tokio::time::sleep(Duration::from_millis(poll_ms)).await;
            let n = encode::sync_read(&mut host.buf, MOVING, 14, &[1, 2, 3]).expect("buffer");
            host.send(n).await;
            let st = host.statuses(3).await;
            if st.len() == 3 && st.iter().all(|p| p.first() == Some(&0)) {
                break;
            }
        }
        cam.expose(10_000).await.expect("frame");
    }
    sim.rig_time_s() - t0
}

fn main() {
    let mut args = std::env::args().skip(1);
    let cycles: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(1000);
    let polls: Vec<u64> = match args.next().and_then(|a| a.parse().ok()) {
        Some(p) => vec![p],
        None => vec![5, 10, 20],
    };
    println!("| cycles | poll every (ms) | rig time (s) | wall time (s) | rig/wall |");
    println!("|---|---|---|---|---|");
    for poll_ms in polls {
        // The in-process bus needs only timers (no I/O driver: no epoll per idle turn).
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .start_paused(true)
            .build()
            .expect("runtime");
        let wall = Instant::now();
        let rig_s = rt.block_on(capture(cycles, poll_ms));
        let wall_s = wall.elapsed().as_secs_f64();
        println!("| {cycles} | {poll_ms} | {rig_s:.1} | {wall_s:.3} | {:.0}× |", rig_s / wall_s);
    }
}
