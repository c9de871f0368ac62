//! Readout under motion and overlapped exposure against the simulator's ground truth (issue 19
//! point 2): no lit frame is ever exposed while an axis moves (the simulator's own record of
//! its trajectories and light), the samples are the same within noise against the truth with
//! overlapped exposure on and off, and overlapping saves the rig time the readouts cost.

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, JobControl, Summary};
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
    let mut spec = gonio::sim_spec::sim_spec(config).unwrap();
    spec.sensor.overlapped_exposure = overlapped;
    let sim = gonio_sim::SimRig::start(spec).unwrap();
    let mut rig = Rig::with_sim(config, sim.clone(), 1.0).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.gonio");
    let job = CaptureJob {
        plan: plan.clone(),
        out: out.clone(),
        label: "red-plastic".into(),
        resume: false,
    };
    let (tx, _rx) = tokio::sync::broadcast::channel(16);
    let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
    assert_eq!(summary.outcome, "completed");
    let samples = gonio::store::RunStore::open(&out).unwrap().samples().unwrap();
    (summary, samples, sim)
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
