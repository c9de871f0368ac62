//! The sentinel poses in a plan's estimate: the order of visits the engine makes with
//! `[capture] sentinel_every` (`engine::sentinel`) — the sentinel right after calibration, then
//! before every N-th pose (or each time M minutes of rig time have passed), and at the end.
//! Owns only that order; what each visit costs is the estimate's.

use crate::config::SentinelEvery;
use crate::pose::Pose;

/// `poses` with the sentinel pose `sentinel` where the engine measures it, `repeats.1` times in
/// a row each (its brackets: one move, no move between them; the first `repeats.0` times). For a period in minutes, the poses
/// between two sentinels are ⌈M·60 / `per_pose_s`⌉ (at least 1), from the mean rig time of a
/// pose.
pub(super) fn visits(
    poses: &[Pose],
    every: SentinelEvery,
    sentinel: Pose,
    repeats: (usize, usize),
    per_pose_s: f64,
) -> Vec<Pose> {
    if poses.is_empty() {
        return Vec::new();
    }
    let n = match every {
        SentinelEvery::Poses(n) => n.max(1) as usize,
        SentinelEvery::Minutes(m) if per_pose_s > 0.0 => {
            ((m * 60.0 / per_pose_s).ceil() as usize).max(1)
        }
        SentinelEvery::Minutes(_) => 1,
    };
    let mut out = Vec::with_capacity(poses.len() + poses.len() / n + 2);
    for (k, p) in poses.iter().enumerate() {
        if k % n == 0 {
            out.extend(std::iter::repeat_n(sentinel, if k == 0 { repeats.0 } else { repeats.1 }));
        }
        out.push(*p);
    }
    out.extend(std::iter::repeat_n(sentinel, repeats.1));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sentinels_open_close_and_come_every_n_poses() {
        let s = Pose::new(40.0, 0.0, 20.0, 0.0);
        let poses: Vec<Pose> = (0..5).map(|k| Pose::new(10.0 * k as f64, 0.0, 5.0, 90.0)).collect();
        let v = visits(&poses, SentinelEvery::Poses(2), s, (1, 1), 0.0);
        let is_s: Vec<bool> = v.iter().map(|p| *p == s).collect();
        assert_eq!(is_s, [true, false, false, true, false, false, true, false, true]);
        // 10 min at 4 min a pose: a sentinel every 3 poses; the first of three brackets, the
        // others of two.
        let v = visits(&poses, SentinelEvery::Minutes(10.0), s, (3, 2), 240.0);
        assert_eq!(v.iter().filter(|p| **p == s).count(), 7);
        assert!(v[..3].iter().all(|p| *p == s) && v[3] != s && v[5] != s && v[6] == s);
        assert!(visits(&[], SentinelEvery::Poses(20), s, (8, 8), 0.0).is_empty());
    }
}
