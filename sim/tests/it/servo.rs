//! The simulated X-series servo through the bus, checked against the e-manual's semantics and
//! the closed-form trapezoidal profile (computed here from the register units, not by the sim).

use crate::common;

use std::time::Duration;

use common::{rig, rig_with, Client};
use gonio_protocol::table::x_series as x;
use gonio_protocol::ErrorNumber;
use gonio_sim::{FaultSpec, RigSpec, SimRig};

const CAMERA_ARM: u8 = 2;
const LIGHT_ARM: u8 = 1;

/// Profile Velocity units → ticks/s: 0.229 rev/min × 4096 ticks/rev ÷ 60 s/min.
fn v_ticks(pv: u32) -> f64 {
    pv as f64 * 0.229 * 4096.0 / 60.0
}

/// Profile Acceleration units → ticks/s²: 214.577 rev/min² × 4096 ÷ 3600.
fn a_ticks(pa: u32) -> f64 {
    pa as f64 * 214.577 * 4096.0 / 3600.0
}

/// Move time from rest (e-manual profile): trapezoid Δ/v + v/a when Δ ≥ v²/a, else 2√(Δ/a).
fn profile_time(delta: f64, v: f64, a: f64) -> f64 {
    if delta >= v * v / a {
        delta / v + v / a
    } else {
        2.0 * (delta / a).sqrt()
    }
}

async fn advance_to(sim: &SimRig, t: f64) {
    let target = sim.clock().instant_at(t);
    let now = tokio::time::Instant::now();
    if target > now {
        tokio::time::advance(target - now).await;
    }
}

async fn setup_profile(c: &mut Client, id: u8, pv: u32, pa: u32) {
    c.write_ok(id, x::RETURN_DELAY_TIME.addr, &[0]).await;
    c.write_ok(id, x::PROFILE_ACCELERATION.addr, &pa.to_le_bytes()).await;
    c.write_ok(id, x::PROFILE_VELOCITY.addr, &pv.to_le_bytes()).await;
    c.write_ok(id, x::TORQUE_ENABLE.addr, &[1]).await;
}

async fn present(c: &mut Client, id: u8) -> i32 {
    c.read(id, x::PRESENT_POSITION.addr, 4).await.expect("a status").i32()
}

#[tokio::test(start_paused = true)]
async fn a_move_takes_the_profile_time_and_moving_clears_at_the_end() {
    let (sim, mut c) = rig();
    let (pv, pa) = (100u32, 20u32);
    setup_profile(&mut c, CAMERA_ARM, pv, pa).await;
    let (v, a) = (v_ticks(pv), a_ticks(pa));
    for delta in [2000i32, 300, -700] {
        let start = present(&mut c, CAMERA_ARM).await;
        let goal = start + delta;
        tokio::time::sleep(Duration::from_millis(5)).await; // the line is idle: timing exact
        let t_send = sim.rig_time_s();
        c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &goal.to_le_bytes()).await;
        // The move starts when the 16-byte Write has been received (10 bits/byte at 1 Mbps).
        let t0 = t_send + 16.0 * 10.0 / 1e6;
        let t_move = profile_time(delta.abs() as f64, v, a);

        advance_to(&sim, t0 + 0.5 * t_move).await;
        let mid = sim.servo(CAMERA_ARM).unwrap();
        assert!(mid.moving, "Δ {delta}: moving at half time");
        // Symmetric profile: half the distance at half the time, within one tick.
        let want_mid = start as f64 + delta as f64 / 2.0;
        assert!(
            (mid.present as f64 - want_mid).abs() <= 1.0,
            "Δ {delta}: {} vs {want_mid}",
            mid.present
        );

        advance_to(&sim, t0 + t_move - 0.5e-3).await;
        let before = sim.servo(CAMERA_ARM).unwrap();
        assert!(before.moving, "Δ {delta}: still moving 0.5 ms before the profile ends");
        assert!((before.present - goal).abs() <= 1, "Δ {delta}: within a tick of the goal");

        advance_to(&sim, t0 + t_move + 0.5e-3).await;
        let after = sim.servo(CAMERA_ARM).unwrap();
        assert!(!after.moving, "Δ {delta}: Moving cleared 0.5 ms after the profile ends");
        assert_eq!(after.present, goal);
        // The host sees the same through the bus.
        let m = c.read(CAMERA_ARM, x::MOVING.addr, 1).await.unwrap();
        assert_eq!(m.params, [0]);
        assert_eq!(present(&mut c, CAMERA_ARM).await, goal);
    }
}

#[tokio::test(start_paused = true)]
async fn polling_from_the_host_sees_the_move_end_on_time() {
    let (sim, mut c) = rig();
    setup_profile(&mut c, CAMERA_ARM, 60, 10).await;
    let goal = present(&mut c, CAMERA_ARM).await + 1500;
    tokio::time::sleep(Duration::from_millis(5)).await;
    let t_send = sim.rig_time_s();
    c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &goal.to_le_bytes()).await;
    let mut saw_cruise = false;
    let t_end = loop {
        // Moving (122) and Moving Status (123) in one read.
        let s = c.read(CAMERA_ARM, x::MOVING.addr, 2).await.unwrap();
        let (moving, ms) = (s.params[0], s.params[1]);
        if moving == 0 {
            break sim.rig_time_s();
        }
        assert_eq!(ms & 0x02, 0x02, "profile ongoing bit while moving");
        let vel = c.read(CAMERA_ARM, x::PRESENT_VELOCITY.addr, 4).await.unwrap().i32();
        if vel == 60 {
            saw_cruise = true;
            assert_eq!(ms >> 4 & 0x3, 3, "a trapezoidal profile");
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
    };
    assert!(saw_cruise, "Present Velocity reads the profile velocity while cruising");
    let want = profile_time(1500.0, v_ticks(60), a_ticks(10));
    // One poll cycle is < 2 ms (two reads of ~0.3 ms and a 1 ms sleep).
    let took = t_end - t_send;
    assert!(took >= want && took <= want + 3e-3, "took {took} s, profile {want} s");
    let ms = c.read(CAMERA_ARM, x::MOVING_STATUS.addr, 1).await.unwrap().params[0];
    assert_eq!(ms & 0x03, 0x01, "in position, profile done");
}

#[tokio::test(start_paused = true)]
async fn eeprom_write_with_torque_on_is_an_access_error() {
    let (_sim, mut c) = rig();
    c.write_ok(CAMERA_ARM, x::TORQUE_ENABLE.addr, &[1]).await;
    for (addr, data) in [(x::RETURN_DELAY_TIME.addr, vec![10u8]), (x::OPERATING_MODE.addr, vec![4])]
    {
        let s = c.write(CAMERA_ARM, addr, &data).await.unwrap();
        assert_eq!(s.error.error, Some(ErrorNumber::Access), "addr {addr}");
    }
    let rd = c.read(CAMERA_ARM, x::RETURN_DELAY_TIME.addr, 1).await.unwrap();
    assert_eq!(rd.params, [250], "the rejected write left EEPROM alone");
    c.write_ok(CAMERA_ARM, x::TORQUE_ENABLE.addr, &[0]).await;
    c.write_ok(CAMERA_ARM, x::RETURN_DELAY_TIME.addr, &[10]).await;
    assert_eq!(c.read(CAMERA_ARM, x::RETURN_DELAY_TIME.addr, 1).await.unwrap().params, [10]);
}

#[tokio::test(start_paused = true)]
async fn goal_beyond_the_position_limits_is_a_data_limit_error() {
    let mut spec = RigSpec { noise: false, ..RigSpec::default_rig() };
    spec.axes[1].position_limits = Some((1024, 3925));
    let (sim, mut c) = rig_with(spec);
    c.write_ok(CAMERA_ARM, x::TORQUE_ENABLE.addr, &[1]).await;
    for goal in [1023i32, 3926, 5000, -1] {
        let s = c.write(CAMERA_ARM, x::GOAL_POSITION.addr, &goal.to_le_bytes()).await.unwrap();
        assert_eq!(s.error.error, Some(ErrorNumber::DataLimit), "goal {goal}");
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    let snap = sim.servo(CAMERA_ARM).unwrap();
    assert_eq!((snap.present, snap.goal, snap.moving, snap.moves), (1024, 1024, false, 0));
    // Extended mode (the light arm) takes goals beyond one turn.
    c.write_ok(LIGHT_ARM, x::TORQUE_ENABLE.addr, &[1]).await;
    c.write_ok(LIGHT_ARM, x::GOAL_POSITION.addr, &9000i32.to_le_bytes()).await;
    tokio::time::sleep(Duration::from_secs(10)).await;
    assert_eq!(present(&mut c, LIGHT_ARM).await, 9000);
}

#[tokio::test(start_paused = true)]
async fn overload_sets_alert_on_every_status_and_drops_torque_until_reboot() {
    let (sim, mut c) = rig();
    sim.set_faults("overload=camera_arm@2".parse::<FaultSpec>().unwrap()).unwrap();
    setup_profile(&mut c, CAMERA_ARM, 200, 50).await;
    c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &1500i32.to_le_bytes()).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert_eq!(present(&mut c, CAMERA_ARM).await, 1500);
    // The second move trips the overload: the move does not happen.
    let s = c.write(CAMERA_ARM, x::GOAL_POSITION.addr, &2500i32.to_le_bytes()).await.unwrap();
    assert!(s.error.alert, "the Write's own status carries the alert");
    tokio::time::sleep(Duration::from_secs(2)).await;
    let checks = [
        c.ping(CAMERA_ARM).await.unwrap(),
        c.read(CAMERA_ARM, x::PRESENT_POSITION.addr, 4).await.unwrap(),
        c.read(CAMERA_ARM, x::HARDWARE_ERROR_STATUS.addr, 1).await.unwrap(),
        c.read(CAMERA_ARM, x::TORQUE_ENABLE.addr, 1).await.unwrap(),
        c.write(CAMERA_ARM, x::LED.addr, &[1]).await.unwrap(),
    ];
    for s in &checks {
        assert!(s.error.alert, "alert bit on every status: {s:?}");
    }
    assert_eq!(checks[1].i32(), 1500, "did not move");
    assert_eq!(checks[2].params, [0x20], "overload bit");
    assert_eq!(checks[3].params, [0], "torque dropped");
    let t = c.write(CAMERA_ARM, x::TORQUE_ENABLE.addr, &[1]).await.unwrap();
    assert_eq!((t.error.alert, t.error.error), (true, Some(ErrorNumber::ResultFail)));
    assert_eq!(c.read(CAMERA_ARM, x::TORQUE_ENABLE.addr, 1).await.unwrap().params, [0]);
    assert!(!c.ping(1).await.unwrap().error.alert, "other servos unaffected");
    assert_eq!(sim.stats().overloads, 1);

    c.reboot(CAMERA_ARM).await.unwrap();
    let p = c.ping(CAMERA_ARM).await.unwrap();
    assert!(p.error.is_ok() && !p.error.alert, "REBOOT clears the alert: {p:?}");
    setup_profile(&mut c, CAMERA_ARM, 200, 50).await;
    c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &2500i32.to_le_bytes()).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert_eq!(present(&mut c, CAMERA_ARM).await, 2500, "moves again after REBOOT");
}

#[tokio::test(start_paused = true)]
async fn reboot_keeps_the_arm_but_loses_the_multi_turn_count() {
    let (sim, mut c) = rig();
    setup_profile(&mut c, LIGHT_ARM, 0, 0).await; // step profile at the velocity limit
    c.write_ok(LIGHT_ARM, x::GOAL_POSITION.addr, &7000i32.to_le_bytes()).await;
    tokio::time::sleep(Duration::from_secs(5)).await;
    let before = sim.servo(LIGHT_ARM).unwrap();
    assert_eq!(before.present, 7000);
    // (7000 − zero 0) ticks / (4096/360 · 3) ticks per degree.
    assert!((before.arm_deg - 7000.0 * 360.0 / 4096.0 / 3.0).abs() < 1e-9);
    c.reboot(LIGHT_ARM).await.unwrap();
    tokio::time::sleep(Duration::from_millis(10)).await;
    let after = sim.servo(LIGHT_ARM).unwrap();
    assert_eq!(after.present, 7000 - 4096, "within one turn after reboot");
    assert_eq!(after.arm_deg, before.arm_deg, "the arm did not move");
    assert!(!after.torque_enabled);
    // Torque on again holds the present position: nothing moves by itself.
    c.write_ok(LIGHT_ARM, x::TORQUE_ENABLE.addr, &[1]).await;
    let g = c.read(LIGHT_ARM, x::GOAL_POSITION.addr, 4).await.unwrap().i32();
    assert_eq!(g, 7000 - 4096);
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!(sim.servo(LIGHT_ARM).unwrap().arm_deg, before.arm_deg);
}

#[tokio::test(start_paused = true)]
async fn bus_watchdog_stops_a_servo_whose_host_went_silent() {
    let (sim, mut c) = rig();
    setup_profile(&mut c, CAMERA_ARM, 20, 5).await;
    c.write_ok(CAMERA_ARM, x::BUS_WATCHDOG.addr, &[5]).await; // 100 ms
    c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &3500i32.to_le_bytes()).await;
    // Keep talking for a while: the move goes on.
    for _ in 0..10 {
        tokio::time::sleep(Duration::from_millis(50)).await;
        c.ping(CAMERA_ARM).await.unwrap();
    }
    let moving = sim.servo(CAMERA_ARM).unwrap();
    assert!(moving.moving);
    // Silence for 300 ms: the watchdog (100 ms) stops it where it was.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let wd = c.read(CAMERA_ARM, x::BUS_WATCHDOG.addr, 1).await.unwrap();
    assert_eq!(wd.params, [0xFF], "watchdog tripped");
    let stopped = sim.servo(CAMERA_ARM).unwrap();
    assert!(!stopped.moving && stopped.present < 3500);
    tokio::time::sleep(Duration::from_secs(5)).await;
    assert_eq!(sim.servo(CAMERA_ARM).unwrap().present, stopped.present);
    let s = c.write(CAMERA_ARM, x::GOAL_POSITION.addr, &3500i32.to_le_bytes()).await.unwrap();
    assert_eq!(s.error.error, Some(ErrorNumber::DataRange), "goal refused until cleared");
    c.write_ok(CAMERA_ARM, x::BUS_WATCHDOG.addr, &[0]).await;
    c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &3500i32.to_le_bytes()).await;
}

#[tokio::test(start_paused = true)]
async fn a_new_goal_replans_from_the_present_velocity() {
    let (sim, mut c) = rig();
    setup_profile(&mut c, CAMERA_ARM, 100, 20).await;
    c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &3900i32.to_le_bytes()).await;
    tokio::time::sleep(Duration::from_millis(600)).await;
    let v_fwd = c.read(CAMERA_ARM, x::PRESENT_VELOCITY.addr, 4).await.unwrap().i32();
    assert_eq!(v_fwd, 100, "cruising forward");
    let p_turn = present(&mut c, CAMERA_ARM).await;
    c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &1100i32.to_le_bytes()).await;
    // It brakes (a = 4883 ticks/s²: 0.32 s, ~250 ticks further) and comes back.
    let mut peak = p_turn;
    let mut saw_reverse = false;
    for _ in 0..400 {
        tokio::time::sleep(Duration::from_millis(10)).await;
        let s = sim.servo(CAMERA_ARM).unwrap();
        peak = peak.max(s.present);
        let v = c.read(CAMERA_ARM, x::PRESENT_VELOCITY.addr, 4).await.unwrap().i32();
        saw_reverse |= v < 0;
        if !s.moving {
            break;
        }
    }
    let brake = v_ticks(100) * v_ticks(100) / (2.0 * a_ticks(20));
    assert!(
        (peak - p_turn) as f64 <= brake + 20.0,
        "overshoot {} vs braking distance {brake}",
        peak - p_turn
    );
    assert!(saw_reverse, "Present Velocity goes negative on the way back");
    assert_eq!(sim.servo(CAMERA_ARM).unwrap().present, 1100);
}

#[tokio::test(start_paused = true)]
async fn repeatability_and_backlash_are_seeded_and_shaped() {
    let run = |seed: u64| async move {
        let mut spec = RigSpec { noise: false, seed, ..RigSpec::default_rig() };
        spec.axes[1].repeatability_ticks = 2.0;
        spec.axes[1].backlash_deg = 0.3;
        let (sim, mut c) = rig_with(spec);
        setup_profile(&mut c, CAMERA_ARM, 0, 0).await;
        let mut errs = Vec::new();
        let mut play = Vec::new();
        for k in 0..60 {
            let goal = if k % 2 == 0 { 3000i32 } else { 1500 };
            c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &goal.to_le_bytes()).await;
            tokio::time::sleep(Duration::from_secs(1)).await;
            let s = sim.servo(CAMERA_ARM).unwrap();
            errs.push((s.present - goal) as f64);
            // The arm lags the encoder by half the play against the direction of travel.
            let enc_deg = (s.present - 1024) as f64 * 360.0 / 4096.0 / 3.0;
            play.push((s.arm_deg - enc_deg, k % 2 == 0));
        }
        (errs, play)
    };
    let (errs, play) = run(7).await;
    let n = errs.len() as f64;
    let mean = errs.iter().sum::<f64>() / n;
    let sd = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(sd > 1.2 && sd < 3.0, "repeatability σ = 2 ticks, sample sd {sd}");
    assert!(mean.abs() < 1.5, "unbiased: mean {mean}");
    for (d, up) in &play {
        // 0.15° of play ± half a tick of encoder rounding (0.0147° at the arm).
        let want = if *up { -0.15 } else { 0.15 };
        assert!(
            (d - want).abs() < 0.015,
            "play {d} after a move {}",
            if *up { "up" } else { "down" }
        );
    }
    assert_eq!(run(7).await.0, errs, "same seed, same errors");
    assert_ne!(run(8).await.0, errs, "another seed, other errors");
}

#[tokio::test(start_paused = true)]
async fn the_arms_own_repeatability_is_unseen_by_the_encoder() {
    let mut spec = RigSpec { noise: false, seed: 3, ..RigSpec::default_rig() };
    spec.axes[1].arm_repeatability_deg = 0.05;
    let (sim, mut c) = rig_with(spec);
    setup_profile(&mut c, CAMERA_ARM, 0, 0).await;
    let mut off = Vec::new();
    for k in 0..80 {
        let goal = if k % 2 == 0 { 3000i32 } else { 1500 };
        c.write_ok(CAMERA_ARM, x::GOAL_POSITION.addr, &goal.to_le_bytes()).await;
        tokio::time::sleep(Duration::from_secs(1)).await;
        let s = sim.servo(CAMERA_ARM).unwrap();
        assert_eq!(s.present, goal, "the motor stops on its goal and the encoder reads it");
        let enc_deg = (s.present - 1024) as f64 * 360.0 / 4096.0 / 3.0;
        off.push(s.arm_deg - enc_deg);
    }
    let n = off.len() as f64;
    let mean = off.iter().sum::<f64>() / n;
    let sd = (off.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    // 80 draws: the sample sd is within ±25 % of σ = 0.05° at 3 of its standard errors.
    assert!((0.0375..0.0625).contains(&sd), "arm error sd {sd}° (σ 0.05°)");
    assert!(mean.abs() < 3.0 * 0.05 / n.sqrt(), "unbiased: mean {mean}°");
}
