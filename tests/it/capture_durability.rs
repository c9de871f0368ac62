//! The capture job's durability (`CaptureJob::durability`): the run file's commits are as
//! durable as the job asks — SQLite's `synchronous` read back from the capture's own
//! connection, as its `session` event records it — and nothing else changes: the same plan on
//! the same simulated rig gives the same samples, cells, sentinels and events either way. The
//! kill guarantee under each is `capture_crash`'s.

use gonio::config::{RigConfig, SentinelEvery};
use gonio::plan::{GridSpec, Planner, StrategySpec};
use gonio::store::{Durability, RunStore};

use crate::capture_support::Capture;

/// What a run file holds that a capture decides: samples with their cells, the sentinel
/// series, and the event log's kinds and messages (times left out).
type Contents =
    (Vec<(Option<u32>, gonio::sample::Sample)>, Vec<gonio::store::Sentinel>, Vec<(String, String)>);

#[test]
fn a_capture_commits_as_durably_as_its_job_asks_and_its_data_do_not_depend_on_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = RigConfig::default_rig();
    config.capture.sentinel_every = Some(SentinelEvery::Poses(5));
    config.measure.cells = 2;
    let plan = Planner::new(&config)
        .plan(&StrategySpec::Grid(GridSpec {
            theta_i_step_deg: 30.0,
            theta_o_step_deg: 30.0,
            phi_d_step_deg: 90.0,
            in_plane: false,
            theta_max_deg: Some(60.0),
            phi_i_step_deg: None,
        }))
        .unwrap();
    assert!(plan.poses.len() >= 10, "{}", plan.poses.len());
    let mut runs: Vec<Contents> = Vec::new();
    for (durability, synchronous) in
        [(Durability::PowerLoss, "FULL"), (Durability::ProcessCrash, "NORMAL")]
    {
        let out = dir.path().join(format!("{durability:?}.gonio"));
        Capture::new(&config, &plan, &out).durability(durability).run_paused();
        let store = RunStore::open(&out).unwrap();
        let events = store.events().unwrap();
        let sessions: Vec<_> = events.iter().filter(|e| e.kind == "session").collect();
        assert_eq!(sessions.len(), 1, "{events:?}");
        assert_eq!(sessions[0].data["synchronous"], synchronous, "{:?}", sessions[0]);
        assert_eq!(sessions[0].data["durability"], serde_json::to_value(durability).unwrap());
        let sentinels = store.sentinels().unwrap();
        assert!(sentinels.len() >= 3, "{sentinels:?}");
        let kinds = |k: &str| events.iter().filter(|e| e.kind == k).count();
        assert_eq!(kinds("sentinel"), sentinels.len(), "each sentinel with its event");
        let log = events.iter().map(|e| (e.kind.clone(), e.message.clone())).collect();
        runs.push((store.samples_with_cells().unwrap(), sentinels, log));
        store.integrity_check().unwrap();
    }
    let (full, normal) = (&runs[0], &runs[1]);
    assert_eq!(full.0.len(), plan.poses.len() * 4, "2 × 2 cells a pose");
    assert_eq!(full.0, normal.0, "the samples do not depend on the durability");
    assert_eq!(full.1, normal.1, "nor the sentinels");
    let without_session = |log: &[(String, String)]| {
        log.iter().filter(|(k, _)| k != "session").cloned().collect::<Vec<_>>()
    };
    assert_eq!(without_session(&full.2), without_session(&normal.2), "nor the other events");
}
