//! The simulated bus as a host sees it: golden replies, reply order, broadcast rules, Status
//! Return Level, wire timing (bytes × 10 / baud + return delay), the 1.5 ms byte-gap rule and
//! Fast Sync Read — checked with gonio-protocol's encoders/decoder and the reference's numbers.

use crate::common;

use std::time::Duration;

use common::{buf, rig, Client};
use gonio_protocol::table::x_series as x;
use gonio_protocol::{encode, Decoder, ErrorNumber, Packet};

/// `FF FF FD 00 | 01 | 07 00 | 55 00 | FC 03 26 | CRC`: XM430-W350 (1020 = 0x03FC), fw 38.
#[tokio::test(start_paused = true)]
async fn ping_reply_is_the_x_series_status_packet() {
    let (_sim, mut c) = rig();
    let mut b = buf();
    let n = encode::ping(&mut b, 1).unwrap();
    c.send(&b[..n]).await;
    let got = c.raw(Duration::from_millis(5)).await;
    let mut want = buf();
    let m =
        encode::status(&mut want, 1, gonio_protocol::StatusError::OK, &[0xFC, 0x03, 38]).unwrap();
    assert_eq!(got, &want[..m]);
    // The light controller: model 0x6A10.
    let l = c.ping(10).await.unwrap();
    assert_eq!(l.params[..2], 0x6A10u16.to_le_bytes());
    assert!(c.ping(4).await.is_none(), "no device 4");
}

#[tokio::test(start_paused = true)]
async fn group_reads_reply_in_request_order_and_broadcast_ping_by_id() {
    let (_sim, mut c) = rig();
    let got = c.sync_read(x::PRESENT_POSITION.addr, 4, &[3, 1, 2]).await;
    let ids: Vec<u8> = got.iter().map(|s| s.id).collect();
    assert_eq!(ids, [3, 1, 2]);
    assert_eq!(got.iter().map(|s| s.i32()).collect::<Vec<_>>(), [0, 0, 1024]);
    let mut b = buf();
    let n = encode::bulk_read(&mut b, &[(10, 64, 1), (2, 132, 4), (1, 146, 1)]).unwrap();
    c.send(&b[..n]).await;
    let got = c.statuses(3, Duration::from_millis(50)).await;
    assert_eq!(
        got.iter().map(|s| (s.id, s.params.len())).collect::<Vec<_>>(),
        [(10, 1), (2, 4), (1, 1)]
    );
    let n = encode::ping(&mut b, 0xFE).unwrap();
    c.send(&b[..n]).await;
    let got = c.statuses(5, Duration::from_millis(50)).await;
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), [1, 2, 3, 10]);
}

#[tokio::test(start_paused = true)]
async fn broadcast_writes_apply_without_replies() {
    let (sim, mut c) = rig();
    let mut b = buf();
    let n = encode::write(&mut b, 0xFE, x::LED.addr, &[1]).unwrap();
    c.send(&b[..n]).await;
    assert!(c.raw(Duration::from_millis(20)).await.is_empty(), "broadcast Write: no reply");
    for id in [1, 2, 3] {
        assert_eq!(c.read(id, x::LED.addr, 1).await.unwrap().params, [1]);
    }
    c.write_ok(1, x::TORQUE_ENABLE.addr, &[1]).await;
    c.write_ok(2, x::TORQUE_ENABLE.addr, &[1]).await;
    c.sync_write_u32(x::GOAL_POSITION.addr, &[(1, 100), (2, 1100)]).await;
    assert!(c.raw(Duration::from_millis(20)).await.is_empty(), "Sync Write: no reply");
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!((sim.servo(1).unwrap().present, sim.servo(2).unwrap().present), (100, 1100));
}

#[tokio::test(start_paused = true)]
async fn status_return_level_gates_replies() {
    let (_sim, mut c) = rig();
    let mut b = buf();
    let n = encode::write(&mut b, 2, x::STATUS_RETURN_LEVEL.addr, &[1]).unwrap();
    c.send(&b[..n]).await;
    c.raw(Duration::from_millis(10)).await; // the Write's own status, if any
    assert!(c.write(2, x::LED.addr, &[1]).await.is_none());
    assert_eq!(c.read(2, x::LED.addr, 1).await.unwrap().params, [1], "SRL 1: reads reply");
    let n = encode::write(&mut b, 2, x::STATUS_RETURN_LEVEL.addr, &[0]).unwrap();
    c.send(&b[..n]).await;
    c.raw(Duration::from_millis(10)).await;
    assert!(c.read(2, x::LED.addr, 1).await.is_none(), "SRL 0: reads silent");
    assert!(c.ping(2).await.is_some(), "SRL 0: Ping still replies");
}

/// 100 sequential pings: each costs 10 + 14 bytes on the line plus the return delay.
async fn hundred_pings(c: &mut Client, id: u8) -> f64 {
    let t0 = tokio::time::Instant::now();
    for _ in 0..100 {
        c.ping(id).await.expect("a reply");
    }
    t0.elapsed().as_secs_f64()
}

#[tokio::test(start_paused = true)]
async fn transactions_take_wire_time_plus_return_delay() {
    let (_sim, mut c) = rig();
    let wire = (10.0 + 14.0) * 10.0 / 1e6; // Ping 10 bytes, its status 14 bytes, at 1 Mbps
    let slow = hundred_pings(&mut c, 1).await;
    let want_slow = 100.0 * (wire + 500e-6); // Return Delay Time 250 × 2 µs
    c.write_ok(1, x::RETURN_DELAY_TIME.addr, &[0]).await;
    tokio::time::sleep(Duration::from_millis(5)).await;
    let fast = hundred_pings(&mut c, 1).await;
    let want_fast = 100.0 * wire;
    // The bus keeps an exact timeline; delivery is never late and at most one 1 ms timer
    // tick early, so the host's total is within (want − 1 ms, want].
    for (got, want) in [(slow, want_slow), (fast, want_fast)] {
        assert!(got <= want + 1e-9 && got >= want - 1e-3 - 1e-9, "{got} s vs {want} s");
    }
}

#[tokio::test(start_paused = true)]
async fn a_gap_over_1_5_ms_inside_an_instruction_drops_it() {
    let (sim, mut c) = rig();
    let mut b = buf();
    let n = encode::read(&mut b, 1, x::PRESENT_POSITION.addr, 4).unwrap();
    for (gap_us, replies) in [(1000u64, true), (2000, false), (1400, true), (1600, false)] {
        c.send(&b[..5]).await;
        for _ in 0..5 {
            tokio::task::yield_now().await; // let the bus take the first bytes now
        }
        tokio::time::advance(Duration::from_micros(gap_us)).await; // exact, unlike sleep
        c.send(&b[5..n]).await;
        let got = c.statuses(1, Duration::from_millis(20)).await;
        assert_eq!(!got.is_empty(), replies, "gap {gap_us} µs");
    }
    assert_eq!(sim.stats().gap_drops, 2);
}

#[tokio::test(start_paused = true)]
async fn fast_sync_read_is_one_packet_with_every_block() {
    let (_sim, mut c) = rig();
    let mut b = buf();
    let n = encode::fast_sync_read(&mut b, x::PRESENT_POSITION.addr, 4, &[2, 3, 1]).unwrap();
    c.send(&b[..n]).await;
    let raw = c.raw(Duration::from_millis(10)).await;
    let mut dec = Decoder::<1024>::new();
    let mut input: &[u8] = &raw;
    match dec.feed(&mut input) {
        Some(Ok(Packet::FastStatus(f))) => {
            let blocks: Vec<_> = f.sync_blocks(4, 3).map(|r| r.unwrap()).collect();
            let got: Vec<(u8, i32)> = blocks
                .iter()
                .map(|b| (b.id, i32::from_le_bytes(b.data.try_into().unwrap())))
                .collect();
            assert_eq!(got, [(2, 1024), (3, 0), (1, 0)]);
        }
        other => panic!("expected one Fast Sync Read reply, got {other:?}"),
    }
    assert!(input.is_empty(), "nothing after it");
}

#[tokio::test(start_paused = true)]
async fn errors_come_back_with_their_numbers() {
    let (_sim, mut c) = rig();
    let s = c.write(1, x::PRESENT_POSITION.addr, &[0, 0, 0, 0]).await.unwrap();
    assert_eq!(s.error.error, Some(ErrorNumber::Access), "read-only field");
    let s = c.write(1, x::GOAL_POSITION.addr, &[0, 0]).await.unwrap();
    assert_eq!(s.error.error, Some(ErrorNumber::DataLength), "half a field");
    let s = c.write(1, x::TORQUE_ENABLE.addr, &[2]).await.unwrap();
    assert_eq!(s.error.error, Some(ErrorNumber::DataRange), "out of range");
    // A corrupted instruction to ID 1: CRC Error.
    let mut b = buf();
    let n = encode::ping(&mut b, 1).unwrap();
    b[n - 1] ^= 0x01;
    let s = c.txn(&b[..n]).await.unwrap();
    assert_eq!(s.error.error, Some(ErrorNumber::Crc));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// Whatever bytes arrive, the bus keeps serving: a Ping afterwards gets its exact reply.
    #[test]
    fn arbitrary_bytes_never_break_the_bus(junk in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600)) {
        let rt = tokio::runtime::Builder::new_current_thread().enable_time().start_paused(true).build().unwrap();
        rt.block_on(async {
            let (sim, mut c) = rig();
            c.send(&junk).await;
            tokio::time::sleep(Duration::from_millis(5)).await; // > 1.5 ms: any partial packet is dropped
            c.raw(Duration::from_millis(20)).await;
            let p = c.ping(2).await.expect("the bus still answers");
            assert_eq!((p.id, p.params.clone()), (2, vec![0xFC, 0x03, 38]));
            let _ = sim.stats();
        });
    }
}
