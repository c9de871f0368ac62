//! Readout under motion and overlapped exposure against the simulator's ground truth (issue 19
//! point 2): no lit frame is ever exposed while an axis moves (the simulator's own record of
//! its trajectories and light), the samples are the same within noise against the truth with
//! overlapped exposure on and off, and overlapping saves the rig time the readouts cost. And a
//! move's rig time against its closed form: the trapezoid, the settle and one poll timed for
//! the trapezoid's end; a servo slower than the model polled until still, settled after it.

use gonio::config::RigConfig;
use gonio::engine::Summary;
use gonio::plan::{GridSpec, Plan, Planner, StrategySpec};
use gonio::rig::Rig;
use gonio::sample::Sample;
use gonio::tradeoff::coverage::{CoverageRow, ZStats};

fn grid() -> StrategySpec {
    StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 15.0,
        theta_o_step_deg: 15.0,
        phi_d_step_deg: 45.0,
        in_plane: false,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    })
}

/// Captures `plan` on a simulated rig of `config` whose sensor overlaps exposures or not;
/// the summary, the samples, and the simulator (for its ground truth).
async fn captured(
    config: &RigConfig,
    plan: &Plan,
    overlapped: bool,
) -> (Summary, Vec<Sample>, gonio_sim::SimRig) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.gonio");
    let done = crate::capture_support::Capture::new(config, plan, &out)
        .label("red-plastic")
        .sim(|spec| spec.sensor.overlapped_exposure = overlapped)
        .run()
        .await;
    let samples = gonio::store::RunStore::open(&out).unwrap().samples().unwrap();
    (done.summary, samples, done.sim)
}

/// Every frame the simulator exposed while one of its axes was on a move had the light off (a
/// dark frame, which needs no pose); lit frames saw the rig still, whatever the engine overlaps.
#[tokio::test(start_paused = true)]
async fn no_lit_frame_is_exposed_while_an_axis_moves() {
    let config = RigConfig::default_rig();
    let plan = Planner::new(&config).plan(&grid()).unwrap();
    let (s, _, sim) = captured(&config, &plan, true).await;
    let records = sim.camera().exposures();
    let lit: Vec<_> = records.iter().filter(|r| r.light_w_sr > 0.0).collect();
    assert!(lit.len() >= s.frames, "{} lit exposures for {} frames", lit.len(), s.frames);
    let moving: Vec<_> = lit.iter().filter(|r| r.axes_moving).collect();
    assert!(moving.is_empty(), "lit frames exposed during a move: {moving:?}");
    assert_eq!(sim.camera().lit_while_moving(), 0);
    assert!(s.done >= 20, "{} poses", s.done);
    // The readouts did run during the moves: the record's failing case is the next test.
    let last_shutter_to_next = lit.windows(2).filter(|w| w[1].start_s - w[0].end_s > 0.1).count();
    assert!(last_shutter_to_next + 1 >= s.done, "{last_shutter_to_next} gaps for {} poses", s.done);
}

/// The ground truth the test above relies on sees a frame exposed during a move: a Goal
/// Position sent while the shutter is open makes the record say so.
#[tokio::test(start_paused = true)]
async fn the_simulators_record_sees_a_frame_exposed_during_a_move() {
    let config = RigConfig::default_rig();
    let mut rig = Rig::open(&config).await.unwrap();
    rig.prepare(true).await.unwrap();
    let sim = rig.sim().unwrap().clone();
    let (_, mut light) = rig.optics();
    gonio::measure::Light::set_on(&mut light, true).await.unwrap();
    let still = sim.camera().start(50_000).unwrap();
    still.read().await.unwrap();
    let during = sim.camera().start(400_000).unwrap();
    let pose = gonio::pose::Pose::new(40.0, 0.0, 30.0, 180.0);
    let moving = rig.start_move(&pose).await.unwrap().expect("a move");
    during.read().await.unwrap();
    rig.finish_move(moving, None).await.unwrap();
    let r = sim.camera().exposures();
    let lit: Vec<_> = r.iter().filter(|r| r.light_w_sr > 0.0).collect();
    assert_eq!(lit.len(), 2, "{r:?}");
    assert!(!lit[0].axes_moving && lit[1].axes_moving, "{lit:?}");
    assert_eq!(sim.camera().lit_while_moving(), 1);
}

/// Overlapped exposure (frames started back to back, the previous pose's bracket guessed)
/// saves rig time and changes nothing measured: with it on and off the same plan gives samples
/// that cover the simulator's truth alike, pose by pose within their noise, with the same
/// flags; and the time it saves is at most what the readouts of the frames cost.
#[tokio::test(start_paused = true)]
async fn overlapped_exposure_saves_readouts_and_measures_the_same_samples() {
    let config = RigConfig::default_rig();
    let plan = Planner::new(&config).plan(&grid()).unwrap();
    let (on, a, sim) = captured(&config, &plan, true).await;
    let (off, b, _) = captured(&config, &plan, false).await;
    assert_eq!((a.len(), b.len()), (plan.poses.len(), plan.poses.len()));
    let readout = sim.camera().sensor().readout_s;
    let saved = off.rig_time_s - on.rig_time_s;
    eprintln!(
        "{} poses: rig time {:.2} s overlapped, {:.2} s not ({saved:.2} s saved; {} and {} frames)",
        plan.poses.len(),
        on.rig_time_s,
        off.rig_time_s,
        on.frames,
        off.frames
    );
    // A fifth of the readouts beside each pose's last frame hidden at least (this coarse grid
    // changes brightness from pose to pose, so the guesses miss often; the capture bench's
    // fine grid hides more); never more than every readout.
    let beside_last = (on.frames - on.done) as f64 * readout;
    assert!(saved > 0.2 * beside_last, "saved {saved:.2} s of {beside_last:.2} s of readout");
    assert!(saved <= (off.frames + off.dark_frames) as f64 * readout + 1e-6);
    let material = gonio_brdf::Material::preset("red-plastic").unwrap();
    let coverage = |samples: &[Sample]| {
        let mut z = ZStats::default();
        z.add(samples, &material, |s| s.std_total());
        let mut row = CoverageRow::default();
        z.fill(&mut row);
        row
    };
    let (ca, cb) = (coverage(&a), coverage(&b));
    eprintln!(
        "within 3σ: {:.3} overlapped, {:.3} not; spread {:.2}, {:.2}",
        ca.within_3_sigma, cb.within_3_sigma, ca.spread, cb.spread
    );
    // Both cover the truth alike (390 values each: one value more or less outside 3σ is
    // 0.26 %); their noise realizations differ, frames guessed and dropped drawing seeds too.
    assert!(ca.within_3_sigma >= 0.98 && cb.within_3_sigma >= 0.98);
    assert!((ca.within_3_sigma - cb.within_3_sigma).abs() <= 0.011);
    assert!((ca.spread - cb.spread).abs() < 0.25, "{} vs {}", ca.spread, cb.spread);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.plan_index, y.plan_index);
        // What the bracket found (not the noise-driven checks: patch model, linearity).
        use gonio::sample::flags::{CLIPPED, FEW_FRAMES, OCCLUDED, SATURATED, UNDER_NOISE};
        let bracket = FEW_FRAMES | SATURATED | UNDER_NOISE | OCCLUDED | CLIPPED;
        assert_eq!(x.flags & bracket, y.flags & bracket, "plan index {}", x.plan_index);
        let (sx, sy) = (x.std_total(), y.std_total());
        for c in 0..3 {
            let sigma = (sx[c] * sx[c] + sy[c] * sy[c]).sqrt();
            let d = (x.brdf[c] - y.brdf[c]).abs();
            assert!(
                d <= 5.0 * sigma,
                "plan index {} channel {c}: {} vs {} (σ {sigma:.3e})",
                x.plan_index,
                x.brdf[c],
                y.brdf[c]
            );
        }
    }
}

/// Rig seconds `t` rounded up to the controller's timer tick (a sleep ends on the first tick at
/// or after its deadline).
fn on_tick(t: f64) -> f64 {
    let tick = gonio::rig::TIMER_TICK.as_secs_f64();
    (t / tick - 1e-9).ceil() * tick
}

/// A move takes its trapezoid, its settle and one poll, in closed form: the poll leaves on the
/// first timer tick after the goals' wire time + the travel − its own wire time + the margin
/// (so it reaches the servos as the trapezoid ends), and the settle counts from the latest
/// moment the servos can have it (its wire time + the adapter latency), ending on a tick.
/// The older timing — the poll sent once the goals can have crossed the adapter too — is
/// slower by the adapter latency and the goals' wire time (less the ticks they share).
#[tokio::test(start_paused = true)]
async fn a_move_takes_its_trapezoid_its_settle_and_one_poll() {
    let config = RigConfig::default_rig();
    let mut rig = Rig::open(&config).await.unwrap();
    rig.prepare(true).await.unwrap();
    let (baud, latency) = (1e6, 1e-3);
    assert_eq!((config.bus.baud, config.bus.adapter_latency_ms), (1_000_000, 1.0));
    let wire = |bytes: f64| bytes * 10.0 / baud;
    let n = config.axes.len() as f64;
    let (goals, poll) = (wire(14.0 + 5.0 * n), wire(14.0 + n));
    let margin = gonio::rig::POLL_MARGIN.as_secs_f64();
    let poses = [
        gonio::pose::Pose::new(40.0, 0.0, 0.0, 0.0),
        gonio::pose::Pose::new(40.0, 0.0, 30.0, 180.0),
        gonio::pose::Pose::new(20.0, 0.0, 45.0, 180.0),
        gonio::pose::Pose::new(60.0, 0.0, 10.0, 90.0),
    ];
    for pose in poses {
        let from = rig.ticks().to_vec();
        let goal = rig.kinematics().to_ticks(&pose, &from).unwrap();
        let route = rig.kinematics().route(rig.motion(), &from, &goal).unwrap();
        assert_eq!(route.legs.len(), 1, "{pose:?}: a direct move");
        let to = &route.legs[0];
        // Closed forms per axis (motor ticks): v = PV · 0.229 rpm, a = PA · 214.577 rev/min²;
        // trapezoid d/v + v/a, triangle 2√(d/a); the slowest moving axis decides, and the
        // longest settle among the moving axes.
        let mut travel = 0.0f64;
        let mut settle = 0.0f64;
        for (i, axis) in config.axes.iter().enumerate() {
            let d = f64::from((to[i] - from[i]).abs());
            if d == 0.0 {
                continue;
            }
            let v = f64::from(axis.profile_velocity_units()) * 0.229 * 4096.0 / 60.0;
            let a = f64::from(axis.profile_acceleration_units()) * 214.577 * 4096.0 / 3600.0;
            let t = if d >= v * v / a { d / v + v / a } else { 2.0 * (d / a).sqrt() };
            travel = travel.max(t);
            settle = settle.max(axis.settle_ms / 1e3);
        }
        let t0 = rig.now_s();
        let settled = rig.move_to(&pose, None).await.unwrap();
        let took = rig.now_s() - t0;
        let sent = on_tick(t0 + goals + travel - poll + margin);
        let want = on_tick(sent + poll + latency + settle) - t0;
        assert_eq!(settled.polls, 1, "{pose:?}");
        assert!((took - want).abs() < 1e-6, "{pose:?}: {took} s, closed form {want} s");
        let older = on_tick(on_tick(t0 + goals + latency + travel) + poll + latency + settle) - t0;
        assert!(took < older, "{pose:?}: {took} s ≥ {older} s");
        eprintln!(
            "{pose:?}: travel {travel:.4} + settle {settle:.3} + {:.2} ms",
            1e3 * (took - travel - settle)
        );
    }
}

/// A servo slower than the controller's model (its Velocity Limit below the profile the config
/// asks for): the first poll finds it moving, each next one is timed for when it can have
/// braked to its goal from where the last one saw it — a few polls, not one every 2 ms — and
/// the settle begins only after its true stop (the trapezoid at the limit, in closed form).
#[tokio::test(start_paused = true)]
async fn a_servo_slower_than_the_model_is_polled_until_still_and_settles_after_its_stop() {
    use gonio_protocol::table::x_series as x;
    let config = RigConfig::default_rig();
    let mut rig = Rig::open(&config).await.unwrap();
    let arm = &config.axes[0];
    let limit = 30u32;
    assert!(arm.profile_velocity_units() > limit);
    rig.bus().write_u32(arm.id, x::VELOCITY_LIMIT.addr, limit).await.unwrap();
    rig.prepare(true).await.unwrap();
    let pose = gonio::pose::Pose::new(40.0, 0.0, 0.0, 0.0);
    let from = rig.ticks().to_vec();
    let to = rig.kinematics().to_ticks(&pose, &from).unwrap();
    assert!(to.iter().zip(&from).skip(1).all(|(a, b)| a == b), "only the light arm moves");
    let d = f64::from((to[0] - from[0]).abs());
    let v = f64::from(limit) * 0.229 * 4096.0 / 60.0;
    let a = f64::from(arm.profile_acceleration_units()) * 214.577 * 4096.0 / 3600.0;
    assert!(d >= v * v / a);
    let t0 = rig.now_s();
    let settled = rig.move_to(&pose, None).await.unwrap();
    let took = rig.now_s() - t0;
    // The goals reach the servo after their wire time at the earliest; it stops d/v + v/a
    // later, and must then settle in full.
    let stop = 29.0 * 10.0 / 1e6 + d / v + v / a;
    let settle = arm.settle_ms / 1e3;
    eprintln!("{} polls, {took:.4} s; stop {stop:.4} s + settle {settle} s", settled.polls);
    assert!(took >= stop + settle, "{took} s < stop {stop} s + settle {settle} s");
    // At most a poll (3 ms), the poll interval and the latency and ticks late.
    assert!(took <= stop + settle + 0.010, "{took} s");
    assert!((2..=8).contains(&settled.polls), "{} polls", settled.polls);
    assert_eq!(settled.ticks[0], to[0]);
}
