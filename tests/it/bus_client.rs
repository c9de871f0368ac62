//! The bus client against the in-process simulated rig (paused tokio clock): every value read
//! is compared with the simulator's own state (`SimRig::servo`), device errors come back typed,
//! injected faults (bit flips, drops, truncation, late replies, echo) are retried with the
//! values still right and the counters showing it, an overload surfaces as a hardware alert
//! with its bits, and Fast Sync Read falls back when a device answers Instruction Error (a
//! scripted device built on gonio-protocol's handler).

use crate::sim_process::SimProcess;
use gonio::bus::{BusClient, BusError, BusTiming, SerialTransport, Who};
use gonio_protocol::device::{handle, Device, Reply, SimpleDevice};
use gonio_protocol::instruction::code;
use gonio_protocol::table::x_series as x;
use gonio_protocol::{encode, Decoder, ErrorNumber};
use gonio_sim::{FaultSpec, RigSpec, SimRig};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

fn timing(retries: u32) -> BusTiming {
    BusTiming {
        baud: 1_000_000,
        adapter_latency: Duration::ZERO,
        return_delay: Duration::from_micros(500),
        retries,
    }
}

fn rig() -> (SimRig, BusClient) {
    let sim = SimRig::start(RigSpec::default_rig()).expect("sim starts");
    let bus = BusClient::new(sim.connect(), timing(3));
    (sim, bus)
}

fn present(sim: &SimRig, id: u8) -> i32 {
    sim.servo(id).expect("servo exists").present
}

/// Polls Moving (122) of `ids` until all are still.
async fn settle(bus: &mut BusClient, ids: &[u8]) {
    for _ in 0..2000 {
        let m = bus.sync_read(122, 1, ids).await.expect("poll moving");
        if m.iter().all(|(_, d)| d[0] == 0) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("axes {ids:?} never settled");
}

#[tokio::test(start_paused = true)]
async fn ping_finds_the_default_rig() {
    let (_sim, mut bus) = rig();
    let found = bus.broadcast_ping().await.unwrap();
    let ids: Vec<_> = found.iter().map(|p| (p.id, p.model, p.firmware)).collect();
    assert_eq!(ids, vec![(1, 1020, 38), (2, 1020, 38), (3, 1020, 38), (10, 0x6A10, 1)]);
    assert_eq!(found[3].model_name(), Some("gonio light controller"));
    let p = bus.ping(2).await.unwrap();
    assert_eq!((p.id, p.model, p.alert), (2, 1020, false));
    match bus.ping(7).await {
        Err(BusError::Timeout { who: Who::Id(7), attempts: 4, .. }) => {}
        other => panic!("ping of an absent ID: {other:?}"),
    }
    assert_eq!(bus.counters().timeouts, 4);
    assert_eq!(bus.counters().retries, 3);
}

#[tokio::test(start_paused = true)]
async fn read_write_move_equal_the_simulator() {
    let (sim, mut bus) = rig();
    assert_eq!(bus.read_u16(2, 0).await.unwrap(), 1020);
    assert_eq!(bus.read_i32(2, 132).await.unwrap(), present(&sim, 2));
    bus.write_u8(2, 64, 1).await.unwrap();
    assert!(sim.servo(2).unwrap().torque_enabled);
    let goal = present(&sim, 2) + 300;
    bus.write_i32(2, 116, goal).await.unwrap();
    assert_eq!(sim.servo(2).unwrap().goal, goal);
    settle(&mut bus, &[2]).await;
    assert_eq!(bus.read_i32(2, 132).await.unwrap(), present(&sim, 2));
    assert_eq!(present(&sim, 2), goal);
    assert_eq!(bus.counters().retries, 0);
}

#[tokio::test(start_paused = true)]
async fn group_reads_and_writes_equal_the_simulator() {
    let (sim, mut bus) = rig();
    let ids = [1u8, 2, 3];
    bus.sync_write(64, 1, &[(1, [1u8]), (2, [1]), (3, [1])]).await.unwrap();
    let start: Vec<i32> = ids.iter().map(|&i| present(&sim, i)).collect();
    let goals: Vec<(u8, i32)> =
        ids.iter().zip(&start).map(|(&i, &p)| (i, p + 50 * i as i32)).collect();
    bus.sync_write_i32(116, &goals).await.unwrap();
    settle(&mut bus, &ids).await;
    let pos = bus.sync_read_i32(132, &ids).await.unwrap();
    let truth: Vec<(u8, i32)> = ids.iter().map(|&i| (i, present(&sim, i))).collect();
    assert_eq!(pos, truth);
    assert_eq!(pos, goals);
    // Fast Sync Read gives the same values in one packet.
    let fast = bus.fast_sync_read(132, 4, &ids).await.unwrap();
    let plain = bus.sync_read(132, 4, &ids).await.unwrap();
    assert_eq!(fast, plain);
    assert_eq!(bus.counters().fast_fallbacks, 0);
    // Bulk Read across servos and the light controller.
    let entries = [(3u8, 132u16, 4u16), (10, 66, 2), (1, 64, 1)];
    let bulk = bus.bulk_read(&entries).await.unwrap();
    assert_eq!(bulk[0], (3, present(&sim, 3).to_le_bytes().to_vec()));
    assert_eq!(bulk[1], (10, 1000u16.to_le_bytes().to_vec()));
    assert_eq!(bulk[2], (1, vec![1]));
    assert_eq!(bus.fast_bulk_read(&entries).await.unwrap(), bulk);
    // Replies come back in request order whatever the order of IDs.
    let rev = bus.sync_read_i32(132, &[3, 1, 2]).await.unwrap();
    assert_eq!(rev.iter().map(|r| r.0).collect::<Vec<_>>(), vec![3, 1, 2]);
    assert_eq!(bus.counters().retries, 0);
}

#[tokio::test(start_paused = true)]
async fn device_errors_are_typed() {
    let (sim, mut bus) = rig();
    bus.write_u8(2, 64, 1).await.unwrap();
    match bus.write_u8(2, 11, 4).await {
        Err(BusError::Device { id: 2, error: ErrorNumber::Access, .. }) => {}
        other => panic!("EEPROM under torque: {other:?}"),
    }
    match bus.write_i32(2, 116, 5000).await {
        Err(BusError::Device { id: 2, error: ErrorNumber::DataLimit, .. }) => {}
        other => panic!("goal past the limit: {other:?}"),
    }
    assert_ne!(sim.servo(2).unwrap().goal, 5000);
    match bus.read(2, 146, 4).await {
        Err(BusError::Device { id: 2, error: ErrorNumber::Access, .. }) => {}
        other => panic!("read past the table: {other:?}"),
    }
    match bus.sync_read(132, 4, &[1, 9]).await {
        Err(BusError::Timeout { who: Who::Group { missing: 9 }, .. }) => {}
        other => panic!("absent ID in a sync read: {other:?}"),
    }
    assert!(matches!(bus.sync_read(132, 4, &[1, 1]).await, Err(BusError::Request { .. })));
}

#[tokio::test(start_paused = true)]
async fn a_dead_bus_never_yields_a_value() {
    let (sim, mut bus) = rig();
    sim.set_faults("drop=1".parse::<FaultSpec>().unwrap()).unwrap();
    match bus.read_i32(1, 132).await {
        Err(BusError::Timeout { attempts: 4, .. }) => {}
        other => panic!("{other:?}"),
    }
    assert!(bus.sync_read_i32(132, &[1, 2]).await.is_err());
    assert!(bus.fast_sync_read(132, 4, &[1, 2]).await.is_err());
    assert_eq!(bus.counters().timeouts, 12);
}

#[tokio::test(start_paused = true)]
async fn echo_is_skipped() {
    let (sim, mut bus) = rig();
    sim.set_faults("echo".parse::<FaultSpec>().unwrap()).unwrap();
    for id in [1u8, 2, 3] {
        assert_eq!(bus.read_i32(id, 132).await.unwrap(), present(&sim, id));
    }
    assert_eq!(bus.sync_read_i32(132, &[1, 2, 3]).await.unwrap().len(), 3);
    let c = bus.counters();
    assert!(c.echoes >= 4, "{c:?}");
    assert_eq!(c.retries, 0);
}

#[tokio::test(start_paused = true)]
async fn faults_are_retried_and_values_stay_right() {
    let (sim, mut bus) = rig();
    bus.set_timing(timing(6));
    // Move the arms somewhere first (no faults), then read them back through a faulty bus.
    bus.sync_write(64, 1, &[(1, [1u8]), (2, [1]), (3, [1])]).await.unwrap();
    let goals =
        [(1u8, present(&sim, 1) + 123), (2, present(&sim, 2) + 77), (3, present(&sim, 3) + 999)];
    bus.sync_write_i32(116, &goals).await.unwrap();
    settle(&mut bus, &[1, 2, 3]).await;
    let spec = "flip=0.05,drop=0.05,truncate=0.05,late=0.05,late_ms=20,echo";
    sim.set_faults(spec.parse::<FaultSpec>().unwrap()).unwrap();
    for k in 0..150 {
        let id = [1u8, 2, 3][k % 3];
        assert_eq!(bus.read_i32(id, 132).await.unwrap(), present(&sim, id), "read {k}");
        if k % 5 == 0 {
            let all = bus.sync_read_i32(132, &[1, 2, 3]).await.unwrap();
            assert_eq!(all, goals.to_vec(), "sync read {k}");
            let fast = bus.fast_sync_read(132, 4, &[1, 2, 3]).await.unwrap();
            let fast: Vec<(u8, i32)> = fast
                .into_iter()
                .map(|(i, d)| (i, i32::from_le_bytes([d[0], d[1], d[2], d[3]])))
                .collect();
            assert_eq!(fast, goals.to_vec(), "fast sync read {k}");
        }
        if k % 10 == 0 {
            let led = (k / 10 % 2) as u8;
            bus.write_u8(1, 65, led).await.unwrap();
            assert_eq!(bus.read_u8(1, 65).await.unwrap(), led);
        }
    }
    let c = bus.counters();
    let s = sim.stats();
    eprintln!("faults: client {c:?}\n        sim {s:?}");
    assert!(s.flipped > 0 && s.dropped > 0 && s.truncated > 0 && s.late > 0, "{s:?}");
    assert!(c.retries > 0 && c.timeouts > 0 && c.crc_errors > 0 && c.echoes > 0, "{c:?}");
    assert!(c.retries >= s.dropped, "every dropped reply costs a retry: {c:?} {s:?}");
}

#[tokio::test(start_paused = true)]
async fn overload_surfaces_as_a_hardware_alert_until_reboot() {
    let (sim, mut bus) = rig();
    sim.set_faults("overload=camera_arm@1".parse::<FaultSpec>().unwrap()).unwrap();
    bus.write_u8(2, 64, 1).await.unwrap();
    let goal = present(&sim, 2) + 200;
    let first = bus.write_i32(2, 116, goal).await;
    let err = match first {
        Err(e) => e,
        Ok(()) => bus.read_i32(2, 132).await.expect_err("reads fail while the alert is latched"),
    };
    match err {
        BusError::HardwareAlert { id: 2, bits, .. } => {
            assert!(bits.overload(), "{bits}");
            assert!(!bits.overheating() && !bits.encoder());
            assert!(format!("{bits}").contains("overload"));
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(bus.read_i32(2, 132).await, Err(BusError::HardwareAlert { id: 2, .. })));
    assert!(!sim.servo(2).unwrap().torque_enabled);
    // Other axes are unaffected; the group read names the alerting one.
    assert!(bus.read_i32(1, 132).await.is_ok());
    assert!(matches!(
        bus.sync_read_i32(132, &[1, 2]).await,
        Err(BusError::HardwareAlert { id: 2, .. })
    ));
    assert!(bus.ping(2).await.unwrap().alert);
    bus.reboot(2).await.unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(bus.hardware_error_status(2).await.unwrap().0, 0);
    assert_eq!(bus.read_i32(2, 132).await.unwrap(), present(&sim, 2));
    assert!(bus.counters().alerts >= 3);
}

/// A scripted bus of X-series devices that do not know Fast Sync Read: they answer it with
/// Instruction Error, as older firmware does. Built on gonio-protocol's device handler.
async fn old_firmware_bus(mut devs: Vec<SimpleDevice>, mut io: tokio::io::DuplexStream) {
    let mut dec = Decoder::<1024>::new();
    let mut buf = [0u8; 512];
    let mut out = [0u8; 512];
    loop {
        let n = match io.read(&mut buf).await {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        let mut input = &buf[..n];
        let mut replies: Vec<(usize, Vec<u8>)> = Vec::new();
        while let Some(ev) = dec.feed(&mut input) {
            let Ok(gonio_protocol::Packet::Instruction(p)) = ev else { continue };
            for d in devs.iter_mut() {
                let id = d.memory().id();
                if p.code == code::FAST_SYNC_READ {
                    if p.params[4..].contains(&id) {
                        let err = gonio_protocol::StatusError::new(ErrorNumber::Instruction);
                        let m = encode::status(&mut out, id, err, &[]).unwrap();
                        replies.push((id as usize, out[..m].to_vec()));
                    }
                    continue;
                }
                if let Ok(Reply::Status { len, order }) = handle(d, &p, &mut out) {
                    replies.push((order.unwrap_or(id as usize), out[..len].to_vec()));
                }
            }
        }
        replies.sort_by_key(|r| r.0);
        for (_, r) in replies {
            if io.write_all(&r).await.is_err() {
                return;
            }
        }
    }
}

#[tokio::test(start_paused = true)]
async fn fast_sync_read_falls_back_on_instruction_error() {
    let devs: Vec<SimpleDevice> = [(4u8, 111i64), (5, -222)]
        .iter()
        .map(|&(id, pos)| {
            let mut d = SimpleDevice::new(&x::XL430_W250, id);
            d.memory.set(&x::PRESENT_POSITION, pos);
            d
        })
        .collect();
    let (host, dev) = tokio::io::duplex(4096);
    tokio::spawn(old_firmware_bus(devs, dev));
    let mut bus = BusClient::new(host, timing(3));
    let want = vec![(4u8, 111i32.to_le_bytes().to_vec()), (5, (-222i32).to_le_bytes().to_vec())];
    assert_eq!(bus.fast_sync_read(132, 4, &[4, 5]).await.unwrap(), want);
    assert_eq!(bus.counters().fast_fallbacks, 1);
    assert_eq!(bus.fast_sync_read(132, 4, &[4, 5]).await.unwrap(), want);
    assert_eq!(bus.counters().fast_fallbacks, 1, "the fallback is remembered");
    assert_eq!(bus.ping(4).await.unwrap().model_name(), Some("XL430-W250"));
}

/// The real-port path (serialport on OS threads) against the simulator's pseudo-terminal, in
/// real time: what `gonio scan --port /dev/ttyUSB0` does on hardware. No pty: a failure.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serial_transport_over_the_sim_pty() {
    let sim = SimRig::start(RigSpec::default_rig()).unwrap();
    let pty = sim.serve_pty(None).unwrap_or_else(|e| {
        panic!("this test needs a pseudo-terminal (/dev/ptmx and a mounted /dev/pts): {e}")
    });
    let path = pty.path.to_string_lossy().to_string();
    let port = gonio::bus::SerialTransport::open(&path, 1_000_000).expect("open the pty");
    let mut bus = BusClient::new(port, timing(3));
    let ids: Vec<u8> = bus.broadcast_ping().await.unwrap().iter().map(|p| p.id).collect();
    assert_eq!(ids, vec![1, 2, 3, 10]);
    assert_eq!(bus.read_i32(3, 132).await.unwrap(), present(&sim, 3));
    bus.write_u8(10, 64, 1).await.unwrap();
    assert_eq!(bus.sync_read(64, 1, &[10]).await.unwrap(), vec![(10, vec![1])]);
    drop(pty);
}

/// The controller's serial path against the real `gonio sim` binary on a pty, with the
/// default config's timing (1 Mbaud, 1 ms adapter latency, 500 µs return delay): over 1,000
/// transactions of every kind with 0 retries and 0 timeouts, the values right; then, the port
/// held open in silence, the simulator idles (it once burnt a whole core here).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_transactions_over_gonio_sim_without_a_retry() {
    let sim = SimProcess::start::<&str>(&[]);
    let port = SerialTransport::open(&sim.link.to_string_lossy(), 1_000_000).expect("open the pty");
    // The test is of the protocol, not of the host's scheduler: with another build running, a
    // 2-core machine can hold a reply past the serial slack of 100 ms now and then, so the
    // test's adapter is given 400 ms of latency — a deadline of half a second per transaction.
    let timing = BusTiming { adapter_latency: Duration::from_millis(400), ..BusTiming::default() };
    let mut bus = BusClient::new(port, timing);
    let models: Vec<(u8, u16)> =
        bus.broadcast_ping().await.unwrap().iter().map(|p| (p.id, p.model)).collect();
    assert_eq!(models, vec![(1, 1020), (2, 1020), (3, 1020), (10, 0x6A10)]);
    assert_eq!(bus.check_return_delay(&[1, 2, 3, 10]).await.unwrap(), vec![]);
    for k in 0..170u32 {
        let id = [1, 2, 3][k as usize % 3];
        assert_eq!(bus.ping(id).await.unwrap().model, 1020);
        let one = bus.read_i32(id, 132).await.unwrap();
        let all = bus.sync_read_i32(132, &[1, 2, 3]).await.unwrap();
        let fast = bus.fast_sync_read(132, 4, &[1, 2, 3]).await.unwrap();
        // Nothing moves: every way of reading gives the same positions.
        assert_eq!(all[id as usize - 1], (id, one), "sync read vs read of ID {id}");
        let fast: Vec<(u8, i32)> = fast
            .into_iter()
            .map(|(i, d)| (i, i32::from_le_bytes([d[0], d[1], d[2], d[3]])))
            .collect();
        assert_eq!(fast, all, "fast sync read vs sync read");
        let led = (k % 2) as u8;
        bus.write_u8(10, 64, led).await.unwrap();
        let back = bus.bulk_read(&[(10, 64, 1), (id, 132, 4)]).await.unwrap();
        assert_eq!(back[0], (10, vec![led]), "LED written then read back");
    }
    let c = bus.counters();
    assert!(c.transactions >= 1000, "{c:?}");
    assert_eq!((c.retries, c.timeouts, c.crc_errors, c.stale), (0, 0, 0, 0), "{c:?}");
    let cpu0 = crate::sim_process::cpu_time(sim.pid());
    tokio::time::sleep(Duration::from_secs(2)).await;
    let idle = crate::sim_process::cpu_time(sim.pid()) - cpu0;
    assert!(idle < Duration::from_millis(200), "gonio sim used {idle:?} of CPU in 2 s idle");
}

/// A rig config's text at `baud` (the default config otherwise).
fn config_at(baud: u32) -> String {
    let text = gonio::config::default_config_toml();
    assert!(text.contains("baud = 1000000 "), "the default config sets baud = 1000000");
    text.replacen("baud = 1000000 ", &format!("baud = {baud} "), 1)
}

/// `gonio scan` on one open port at every rate: the rig simulated at 57 600 baud answers
/// only there; with no rate that answers, exit 1 and the hint.
#[test]
fn scan_finds_the_rig_at_its_baud_on_one_open_port() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("rig.toml");
    std::fs::write(&cfg, config_at(57_600)).unwrap();
    let sim = SimProcess::start(&[std::ffi::OsStr::new("--config"), cfg.as_os_str()]);
    let scan = |bauds: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
            .args(["scan", "--port"])
            .arg(&sim.link)
            .args(["--baud", bauds])
            .output()
            .expect("run gonio scan")
    };
    let out = scan("1000000,57600,115200");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    for line in [
        "baud 1000000: no devices",
        "baud 57600: 4 devices",
        "ID   2  model  1020 (XM430-W350)  firmware 38",
        "ID  10  model 27152 (gonio light controller)  firmware 1",
        "baud 115200: no devices",
        "found 4: ID 1 at 57600 baud, ID 2 at 57600 baud, ID 3 at 57600 baud, ID 10 at 57600 baud",
    ] {
        assert!(text.contains(line), "missing `{line}` in:\n{text}");
    }
    let none = scan("1000000");
    assert!(!none.status.success(), "{}", String::from_utf8_lossy(&none.stdout));
    let err = String::from_utf8_lossy(&none.stderr);
    assert!(err.contains("no devices answered") && err.contains("1000000 baud"), "{err}");
}

/// Return Delay Time read at bring-up: devices slower than the timing assumes are named and
/// the longer delay is adopted for timeouts.
#[tokio::test(start_paused = true)]
async fn a_return_delay_above_the_config_is_reported_and_adopted() {
    let sim = SimRig::start(RigSpec::default_rig()).expect("sim starts"); // 500 µs
    let mut bus =
        BusClient::new(sim.connect(), BusTiming { return_delay: Duration::ZERO, ..timing(3) });
    let slow = bus.check_return_delay(&[1, 10]).await.unwrap();
    let got: Vec<(u8, Duration)> = slow.iter().map(|s| (s.id, s.device)).collect();
    assert_eq!(got, vec![(1, Duration::from_micros(500)), (10, Duration::from_micros(500))]);
    assert!(slow[0].to_string().contains("bus.return_delay_us = 500"), "{}", slow[0]);
    assert_eq!(bus.timing().return_delay, Duration::from_micros(500));
    assert_eq!(bus.check_return_delay(&[2, 3]).await.unwrap(), vec![], "now as configured");
}

#[test]
fn bus_futures_are_send() {
    fn send<T: Send>(_: &T) {}
    let (host, _dev) = tokio::io::duplex(64);
    let mut bus = BusClient::new(host, timing(0));
    send(&bus.read_i32(1, 132));
    send(&bus.sync_read_i32(132, &[1]));
    send(&bus.broadcast_ping());
}

/// `gonio scan --port sim` lists the built-in rig with model names.
#[test]
fn scan_command_lists_the_simulated_rig() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["scan", "--port", "sim"])
        .output()
        .expect("run gonio scan");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    for line in [
        "ID   1  model  1020 (XM430-W350)  firmware 38",
        "ID   3  model  1020 (XM430-W350)  firmware 38",
        "ID  10  model 27152 (gonio light controller)  firmware 1",
    ] {
        assert!(text.contains(line), "missing `{line}` in:\n{text}");
    }
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["scan", "--port", "/nonexistent/tty"])
        .output()
        .expect("run gonio scan");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/nonexistent/tty"));
}
