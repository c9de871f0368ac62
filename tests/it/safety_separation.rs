//! Issue 14, point 2: the safety rules are judged on the angles the axes really go to. Poses
//! with huge, negative and non-normalized angles go through the planner and the engine on the
//! in-process simulator, and a monitor reads the simulator's ground truth (its actual arm
//! angles, not the controller's) at every pose reached: none may have the light and camera
//! closer than `min_separation_deg` (less the quantization of the commanded ticks: each axis
//! rounds to its nearest tick, at most half a tick) — at a pose, or anywhere on the way between
//! two (moves that would sweep one arm through the other go in legs: `kinematics::path`).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use gonio::config::RigConfig;
use gonio::engine::{capture, CaptureJob, Event, JobControl};
use gonio::plan::{Planner, StrategySpec};
use gonio::pose::Pose;
use gonio::rig::Rig;

/// Angle between two unit vectors, degrees.
fn angle_deg(a: glam::DVec3, b: glam::DVec3) -> f64 {
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Poses written as careless or hostile users write them; `safe` says whether the directions
/// they mean are at least 10° apart (the default `min_separation_deg`).
fn adversarial() -> Vec<Pose> {
    vec![
        // The case: φo = 3.6e17 is φo = 0° (3.6e17 = 10¹⁵ turns), the camera on the
        // light. Refused as out of range.
        Pose::new(30.0, 0.0, 30.0, 3.6e17),
        Pose::new(30.0, 0.0, 30.0, 3.6e16),
        // Two turns: the camera on the light (separation 0°).
        Pose::new(30.0, 0.0, 30.0, 720.0),
        Pose::new(30.0, 0.0, 30.0, -720.0),
        // Negative θ is the far side: these put both arms on one side, 5° apart.
        Pose::new(-30.0, 0.0, -35.0, 0.0),
        Pose::new(30.0, 0.0, -35.0, 180.0),
        Pose::new(-30.0, 180.0, 35.0, 360.0),
        // θ beyond a turn: 390° is 30°; φo −359° is 1°: 1.7° apart at most.
        Pose::new(390.0, 0.0, 31.0, -359.0),
        // Safe ones written oddly: 20° apart and more.
        Pose::new(-30.0, 0.0, 50.0, 540.0),
        Pose::new(390.0, 0.0, 50.0, -180.0),
        Pose::new(30.0, 720.0, 60.0, 450.0),
        Pose::new(-20.0, -180.0, 45.0, 719.0),
        Pose::new(20.0, 0.0, 40.0, -690.0),
        Pose::new(45.0, 0.0, 45.0, 200.0),
    ]
}

#[tokio::test(start_paused = true)]
async fn no_pose_closer_than_the_separation_is_ever_reached() {
    let dir = tempfile::tempdir().unwrap();
    let config = RigConfig::default_rig();
    let planner = Planner::new(&config);
    let plan = planner.plan_poses(StrategySpec::Poses, adversarial()).unwrap();
    // The planner kept only the poses whose normalized directions obey the rule: independent
    // check from the directions the angles mean (reduced mod 360° first).
    let rules: Vec<&str> = plan.rejected.iter().map(|r| r.reason.rule()).collect();
    assert_eq!(rules.iter().filter(|r| **r == "out_of_range").count(), 2, "{rules:?}");
    assert_eq!(rules.iter().filter(|r| **r == "separation").count(), 6, "{rules:?}");
    assert_eq!(plan.poses.len(), 6, "{:?}", plan.poses);
    let reduced = |p: &Pose| {
        Pose::new(
            p.theta_i_deg.rem_euclid(360.0),
            p.phi_i_deg.rem_euclid(360.0),
            p.theta_o_deg.rem_euclid(360.0),
            p.phi_o_deg.rem_euclid(360.0),
        )
    };
    for p in &plan.poses {
        let r = reduced(p);
        assert!(angle_deg(r.wi(), r.wo()) >= config.min_separation_deg, "{p:?}");
    }
    for rej in &plan.rejected {
        if rej.reason.rule() == "separation" {
            let r = reduced(&rej.pose);
            assert!(angle_deg(r.wi(), r.wo()) < config.min_separation_deg, "{:?}", rej.pose);
        }
    }

    // The engine on the simulator; a monitor reads the simulator's truth at every committed
    // sample (the rig still at that pose: time cannot advance while the monitor is runnable)
    // and, for the report, every 2 ms of rig time in between.
    let mut rig = Rig::open(&config).await.unwrap();
    let sim = rig.sim().unwrap().clone();
    let (tx, rx) = tokio::sync::broadcast::channel(4096);
    let at_poses = Arc::new(Mutex::new(Vec::<f64>::new()));
    let in_motion = Arc::new(Mutex::new((f64::INFINITY, 0.0f64)));
    let done = Arc::new(AtomicBool::new(false));
    let sep_now = |sim: &gonio_sim::SimRig| {
        let t = sim.truth();
        (angle_deg(t.wi, t.wo), t.rig_time_s)
    };
    let pose_monitor = {
        let (sim, at_poses, mut rx) = (sim.clone(), at_poses.clone(), rx);
        tokio::spawn(async move {
            while let Ok(e) = rx.recv().await {
                if let Event::Sample(_) = e {
                    let (sep, _) = sep_now(&sim);
                    at_poses.lock().unwrap().push(sep);
                }
            }
        })
    };
    let min_sep = config.min_separation_deg;
    let motion_monitor = {
        let (sim, in_motion, done) = (sim.clone(), in_motion.clone(), done.clone());
        tokio::spawn(async move {
            // The rest position (every axis at 0°) has both arms at the normal; count from the
            // first instant the rig has left it.
            let mut left_home = false;
            while !done.load(Ordering::SeqCst) {
                let (sep, at_s) = sep_now(&sim);
                left_home |= sep >= min_sep;
                if left_home {
                    let mut c = in_motion.lock().unwrap();
                    if sep < c.0 {
                        *c = (sep, at_s);
                    }
                }
                tokio::time::sleep(std::time::Duration::from_millis(2)).await;
            }
        })
    };
    let job = CaptureJob {
        plan: plan.clone(),
        out: dir.path().join("run.gonio"),
        label: "red-plastic".into(),
        resume: false,
        durability: gonio::store::Durability::PowerLoss,
    };
    let summary = capture(&mut rig, &job, &JobControl::new(), &tx).await.unwrap();
    done.store(true, Ordering::SeqCst);
    drop(tx);
    pose_monitor.await.unwrap();
    motion_monitor.await.unwrap();
    assert_eq!(summary.done, plan.poses.len());

    // Quantization: each axis is commanded to its nearest tick (half a tick of angle each).
    let half_ticks: f64 = config.axes.iter().map(|a| 0.5 / a.ticks_per_deg).sum();
    let at_poses = at_poses.lock().unwrap().clone();
    assert_eq!(at_poses.len(), plan.poses.len());
    for (k, sep) in at_poses.iter().enumerate() {
        assert!(
            *sep >= min_sep - half_ticks,
            "pose {k} ({:?}) was reached at a separation of {sep:.3}° (min_separation_deg \
             {min_sep}, quantization {half_ticks:.3}°)",
            plan.poses[k]
        );
    }
    // On the way too: a move that would sweep one arm through the other goes in legs
    // (`kinematics::path`), which may come `PATH_TOLERANCE_DEG` closer than the minimum; the
    // simulator's servos follow their own profiles, sampled here every 2 ms of rig time.
    let (closest, at_s) = *in_motion.lock().unwrap();
    eprintln!("closest approach while moving between poses: {closest:.3}° at rig time {at_s:.3} s");
    let allowed = min_sep - gonio::kinematics::path::PATH_TOLERANCE_DEG - half_ticks;
    assert!(
        closest >= allowed,
        "light and camera came {closest:.3}° apart at rig time {at_s:.3} s (allowed {allowed:.3}°)"
    );
    // And every stored sample's actual (encoder) pose obeys it too.
    let store = gonio::store::RunStore::open(&job.out).unwrap();
    for s in store.samples().unwrap() {
        let sep = angle_deg(s.measured.wi(), s.measured.wo());
        assert!(sep >= config.min_separation_deg - half_ticks, "{:?}: {sep}", s.measured);
    }
}
