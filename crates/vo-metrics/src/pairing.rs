//! Pairing estimate poses with ground-truth poses: by index (KITTI files) or by timestamp (TUM).

use serde::Serialize;
use vo_dataset::Trajectory;
use vo_geometry::Pose;

use crate::MetricsError;

/// evo's default `--t_max_diff`: stamps further apart than this (seconds) are not paired.
pub const DEFAULT_STAMP_TOLERANCE_S: f64 = 0.01;

/// How the poses were paired.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "method")]
pub enum Pairing {
    Index,
    Timestamp { tolerance_s: f64 },
}

/// Ground-truth and estimated poses of the same instants, in the same order.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedPoses {
    pub gt: Vec<Pose>,
    pub est: Vec<Pose>,
    /// For each pair, the index of the pose in the ground-truth and in the estimate file.
    pub gt_indices: Vec<usize>,
    pub est_indices: Vec<usize>,
    pub pairing: Pairing,
}

impl PairedPoses {
    pub fn len(&self) -> usize {
        self.gt.len()
    }

    pub fn is_empty(&self) -> bool {
        self.gt.is_empty()
    }
}

/// Pairs pose i with pose i; the counts must be equal.
pub fn pair_by_index(gt: &Trajectory, est: &Trajectory) -> Result<PairedPoses, MetricsError> {
    if gt.len() != est.len() {
        return Err(MetricsError::CountMismatch {
            gt: gt.len(),
            est: est.len(),
        });
    }
    if gt.is_empty() {
        return Err(MetricsError::Empty {
            what: "the ground truth",
        });
    }
    let indices: Vec<usize> = (0..gt.len()).collect();
    Ok(PairedPoses {
        gt: gt.poses.clone(),
        est: est.poses.clone(),
        gt_indices: indices.clone(),
        est_indices: indices,
        pairing: Pairing::Index,
    })
}

fn stamps_of<'a>(traj: &'a Trajectory, what: &'static str) -> Result<&'a [f64], MetricsError> {
    let stamps = traj.stamps.as_deref().ok_or(MetricsError::StampCount {
        what,
        stamps: 0,
        poses: traj.len(),
    })?;
    if stamps.len() != traj.len() {
        return Err(MetricsError::StampCount {
            what,
            stamps: stamps.len(),
            poses: traj.len(),
        });
    }
    Ok(stamps)
}

/// Pairs poses whose timestamps differ by at most `tolerance_s`, exactly as evo's
/// `associate_trajectories` (nearest-time method): every stamp of the trajectory with fewer
/// poses (the estimate when the counts are equal) is matched with the nearest stamp of the other,
/// if that is within the tolerance.
pub fn pair_by_timestamp(
    gt: &Trajectory,
    est: &Trajectory,
    tolerance_s: f64,
) -> Result<PairedPoses, MetricsError> {
    if !(tolerance_s >= 0.0 && tolerance_s.is_finite()) {
        return Err(MetricsError::Parameter(format!(
            "the timestamp tolerance must be a non-negative number of seconds, got {tolerance_s}"
        )));
    }
    let gt_stamps = stamps_of(gt, "the ground truth")?;
    let est_stamps = stamps_of(est, "the estimate")?;
    if gt.is_empty() || est.is_empty() {
        return Err(MetricsError::Empty {
            what: if gt.is_empty() {
                "the ground truth"
            } else {
                "the estimate"
            },
        });
    }
    // evo starts from the shorter trajectory so that none of its poses are lost.
    let est_longer = est.len() > gt.len();
    let (short, long) = if est_longer {
        (gt_stamps, est_stamps)
    } else {
        (est_stamps, gt_stamps)
    };
    let (short_ids, long_ids) = matching_time_indices(short, long, tolerance_s);
    if short_ids.is_empty() {
        return Err(MetricsError::NoMatchingStamps { tolerance_s });
    }
    let (gt_indices, est_indices) = if est_longer {
        (short_ids, long_ids)
    } else {
        (long_ids, short_ids)
    };
    Ok(PairedPoses {
        gt: gt_indices.iter().map(|&i| gt.poses[i]).collect(),
        est: est_indices.iter().map(|&i| est.poses[i]).collect(),
        gt_indices,
        est_indices,
        pairing: Pairing::Timestamp { tolerance_s },
    })
}

/// evo's `matching_time_indices` (binary search on sorted stamps, which the trajectory reader
/// guarantees): for each stamp of `a`, the closest stamp of `b` within `max_diff`.
fn matching_time_indices(a: &[f64], b: &[f64], max_diff: f64) -> (Vec<usize>, Vec<usize>) {
    let mut ia = Vec::new();
    let mut ib = Vec::new();
    let (first, last) = (b[0], b[b.len() - 1]);
    for (i, &s) in a.iter().enumerate() {
        if s < first - max_diff || s > last + max_diff {
            continue;
        }
        // numpy.searchsorted(side="right"): the first index whose stamp is greater than s.
        let upper = b.partition_point(|&x| x <= s).min(b.len() - 1);
        let diff_ub = b[upper] - s;
        let diff_lb = if upper > 0 {
            s - b[upper - 1]
        } else {
            f64::INFINITY
        };
        let best = if diff_ub <= max_diff && diff_ub < diff_lb {
            upper
        } else if diff_lb <= max_diff && diff_lb <= diff_ub {
            upper - 1
        } else {
            continue;
        };
        ia.push(i);
        ib.push(best);
    }
    (ia, ib)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn traj(stamps: &[f64]) -> Trajectory {
        Trajectory {
            poses: stamps
                .iter()
                .map(|&s| Pose::translation(s, 0.0, 0.0))
                .collect(),
            stamps: Some(stamps.to_vec()),
        }
    }

    #[test]
    fn index_pairing_needs_equal_counts() {
        let a = Trajectory::new(vec![Pose::identity(); 3]);
        let b = Trajectory::new(vec![Pose::identity(); 2]);
        assert_eq!(
            pair_by_index(&a, &b).unwrap_err(),
            MetricsError::CountMismatch { gt: 3, est: 2 }
        );
        assert_eq!(pair_by_index(&a, &a).unwrap().len(), 3);
    }

    #[test]
    fn timestamp_pairing_takes_the_nearest_within_tolerance() {
        let gt = traj(&[0.0, 0.1, 0.2, 0.3, 0.4, 0.5]);
        // 0.104 → 0.1, 0.296 → 0.3, 0.45 has nothing within 0.01, 0.9 is past the end.
        let est = traj(&[0.104, 0.296, 0.45, 0.9]);
        let p = pair_by_timestamp(&gt, &est, 0.01).unwrap();
        assert_eq!(p.gt_indices, vec![1, 3]);
        assert_eq!(p.est_indices, vec![0, 1]);
        assert_eq!(p.gt[1].translation.vector, Vector3::new(0.3, 0.0, 0.0));
        assert!(pair_by_timestamp(&gt, &traj(&[7.0]), 0.01).is_err());
        // Without stamps there is nothing to pair by.
        let no_stamps = Trajectory::new(vec![Pose::identity()]);
        assert!(pair_by_timestamp(&gt, &no_stamps, 0.01).is_err());
    }
}
