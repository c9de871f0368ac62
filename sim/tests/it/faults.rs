//! Each injected fault is observable from a client using gonio-protocol's encoders/decoder:
//! the flipped bit, the missing reply, the short reply, the late reply, the echo — and over
//! many transactions the client's own classification matches the simulator's counters.

use crate::common;

use std::time::Duration;

use common::{buf, rig};
use gonio_protocol::{encode, StatusError};
use gonio_sim::{FaultSpec, SimRig};

fn ping_bytes() -> Vec<u8> {
    let mut b = buf();
    let n = encode::ping(&mut b, 1).unwrap();
    b[..n].to_vec()
}

/// The status ID 1 sends to a Ping when nothing goes wrong.
fn good_reply() -> Vec<u8> {
    let mut b = buf();
    let n = encode::status(&mut b, 1, StatusError::OK, &[0xFC, 0x03, 38]).unwrap();
    b[..n].to_vec()
}

fn set(sim: &SimRig, spec: &str) {
    sim.set_faults(spec.parse::<FaultSpec>().unwrap()).unwrap();
}

const QUIET: Duration = Duration::from_millis(10);

#[tokio::test(start_paused = true)]
async fn flipped_bit() {
    let (sim, mut c) = rig();
    set(&sim, "flip=1");
    let good = good_reply();
    for _ in 0..20 {
        c.send(&ping_bytes()).await;
        let got = c.raw(QUIET).await;
        assert_eq!(got.len(), good.len());
        let diff: u32 = got.iter().zip(&good).map(|(a, b)| (a ^ b).count_ones()).sum();
        assert_eq!(diff, 1, "exactly one bit flipped: {got:02X?}");
    }
    assert_eq!(sim.stats().flipped, 20);
}

#[tokio::test(start_paused = true)]
async fn missing_reply() {
    let (sim, mut c) = rig();
    set(&sim, "drop=1");
    c.send(&ping_bytes()).await;
    assert!(c.raw(Duration::from_millis(200)).await.is_empty());
    assert_eq!((sim.stats().dropped, sim.stats().replies), (1, 1));
    set(&sim, "none");
    assert_eq!(c.raw(QUIET).await.len(), 0);
    assert!(c.ping(1).await.is_some(), "faults off: replies again");
}

#[tokio::test(start_paused = true)]
async fn truncated_reply() {
    let (sim, mut c) = rig();
    set(&sim, "truncate=1");
    let good = good_reply();
    for _ in 0..20 {
        c.send(&ping_bytes()).await;
        let got = c.raw(QUIET).await;
        assert!(!got.is_empty() && got.len() < good.len(), "{got:02X?}");
        assert_eq!(got, good[..got.len()], "a prefix of the real reply");
    }
    assert_eq!(sim.stats().truncated, 20);
}

#[tokio::test(start_paused = true)]
async fn late_reply() {
    let (sim, mut c) = rig();
    set(&sim, "late=1,late_ms=40");
    c.send(&ping_bytes()).await;
    let t0 = tokio::time::Instant::now();
    assert!(c.raw(Duration::from_millis(30)).await.is_empty(), "nothing within the timeout");
    let got = c.raw(Duration::from_millis(30)).await;
    assert_eq!(got, good_reply(), "the intact reply, late");
    let at = t0.elapsed().as_secs_f64();
    assert!(at > 0.040 && at < 0.075, "arrived at {at} s");
    assert_eq!(sim.stats().late, 1);
}

#[tokio::test(start_paused = true)]
async fn echoed_instruction() {
    let (sim, mut c) = rig();
    set(&sim, "echo");
    let ping = ping_bytes();
    c.send(&ping).await;
    let got = c.raw(QUIET).await;
    let mut want = ping.clone();
    want.extend(good_reply());
    assert_eq!(got, want, "the instruction comes back first, then the status");
    // A broadcast Sync Write: only the echo.
    c.sync_write_u32(116, &[(1, 2048)]).await;
    let got = c.raw(QUIET).await;
    assert_eq!(got.len(), 7 + 3 + 2 + 2 + 5, "{got:02X?}");
    assert_eq!(sim.stats().echoed, 2);
}

#[tokio::test(start_paused = true)]
async fn client_counts_match_the_injected_counts() {
    let run = || async {
        let mut spec = gonio_sim::RigSpec { noise: false, ..gonio_sim::RigSpec::default_rig() };
        spec.faults = "flip=0.05,drop=0.05,truncate=0.05,late=0.05,late_ms=30".parse().unwrap();
        spec.seed = 42;
        let (sim, mut c) = common::rig_with(spec);
        let good = good_reply();
        let ping = ping_bytes();
        let (mut ok, mut flip, mut drop, mut trunc, mut late) = (0u64, 0u64, 0u64, 0u64, 0u64);
        for _ in 0..1000 {
            c.send(&ping).await;
            // Wait past the timeout for anything: a late reply lands in the second window.
            let first = c.raw(Duration::from_millis(10)).await;
            let stale = c.raw(Duration::from_millis(25)).await;
            match (first.len(), stale.len()) {
                (0, 0) => drop += 1,
                (0, _) => {
                    assert_eq!(stale, good);
                    late += 1
                }
                (n, 0) if n < good.len() => {
                    assert_eq!(first, good[..n]);
                    trunc += 1
                }
                (n, 0) if n == good.len() && first == good => ok += 1,
                (n, 0) if n == good.len() => flip += 1,
                other => panic!("unexpected {other:?}"),
            }
        }
        (sim.stats(), [ok, flip, drop, trunc, late])
    };
    let (stats, seen) = run().await;
    let [ok, flip, drop, trunc, late] = seen;
    assert_eq!(
        (flip, drop, trunc, late),
        (stats.flipped, stats.dropped, stats.truncated, stats.late)
    );
    assert_eq!(ok + stats.reply_faults(), 1000);
    // Each at 5 %: 50 expected, binomial sd ≈ 6.9; allow 4 sd.
    for k in [flip, drop, trunc, late] {
        assert!((22..=78).contains(&k), "{seen:?}");
    }
    assert_eq!(run().await.1, seen, "seeded: the same faults again");
}

#[tokio::test(start_paused = true)]
async fn bad_fault_specs_are_rejected_naming_the_item() {
    let (sim, _c) = rig();
    let e = sim.set_faults("overload=elbow@3".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("overload=elbow@3") && e.contains("camera-turntable"), "{e}");
    let e = "flip=0.1,truncate=-1".parse::<FaultSpec>().unwrap_err().to_string();
    assert!(e.contains("truncate=-1"), "{e}");
}
