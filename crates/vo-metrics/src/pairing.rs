//! Pairing estimate poses with ground-truth poses as the evaluation tools do: by frame index
//! (13-column KITTI files; a 12-column file's line number is its frame index), line by line
//! (two 12-column files), or by timestamp (TUM, or KITTI with `times.txt`), as evo associates.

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
    /// Line i with line i: two files without frame indices or timestamps (equal counts).
    Index,
    /// Equal frame numbers: a 13-column file's first column, a file's line number otherwise.
    FrameIndex,
    /// Nearest timestamps, within a tolerance.
    Timestamp {
        /// Largest time difference allowed between paired stamps (s).
        tolerance_s: f64,
    },
}

/// Ground-truth and estimated poses of the same instants, in the same order.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedPoses {
    /// The paired ground-truth poses.
    pub gt: Vec<Pose>,
    /// The paired estimated poses, in the same order.
    pub est: Vec<Pose>,
    /// For each pair, the index of the pose in the ground-truth file.
    pub gt_indices: Vec<usize>,
    /// For each pair, the index of the pose in the estimate file.
    pub est_indices: Vec<usize>,
    /// How the poses were paired.
    pub pairing: Pairing,
}

impl PairedPoses {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.gt.len()
    }

    /// Whether no pose was paired.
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

/// Pairs the poses of equal frame numbers ([`Trajectory::frame_numbers`]: the 13-column index,
/// or the line number in a file without one), as kitti-odom-eval reads 13-column files. Frames
/// present in one file only are left out; at least one frame must be common.
pub fn pair_by_frame_index(gt: &Trajectory, est: &Trajectory) -> Result<PairedPoses, MetricsError> {
    for (traj, what) in [(gt, "the ground truth"), (est, "the estimate")] {
        if traj.is_empty() {
            return Err(MetricsError::Empty { what });
        }
        if let Some(indices) = &traj.frame_indices {
            if indices.len() != traj.len() {
                return Err(MetricsError::FrameIndexCount {
                    what,
                    indices: indices.len(),
                    poses: traj.len(),
                });
            }
            // The reader guarantees this; a trajectory built in code might not.
            if let Some(k) = indices.windows(2).position(|w| w[1] <= w[0]) {
                return Err(MetricsError::FrameIndicesNotIncreasing {
                    what,
                    position: k + 1,
                });
            }
        }
    }
    let gt_frames = gt.frame_numbers();
    let est_frames = est.frame_numbers();
    // Both lists increase strictly: a merge walk finds the common frames.
    let (mut gt_indices, mut est_indices) = (Vec::new(), Vec::new());
    let (mut i, mut j) = (0, 0);
    while i < gt_frames.len() && j < est_frames.len() {
        match gt_frames[i].cmp(&est_frames[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                gt_indices.push(i);
                est_indices.push(j);
                i += 1;
                j += 1;
            }
        }
    }
    if gt_indices.is_empty() {
        return Err(MetricsError::NoCommonFrames {
            gt_first: gt_frames[0],
            gt_last: gt_frames[gt_frames.len() - 1],
            est_first: est_frames[0],
            est_last: est_frames[est_frames.len() - 1],
        });
    }
    Ok(PairedPoses {
        gt: gt_indices.iter().map(|&i| gt.poses[i]).collect(),
        est: est_indices.iter().map(|&j| est.poses[j]).collect(),
        gt_indices,
        est_indices,
        pairing: Pairing::FrameIndex,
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
        Trajectory::with_stamps(
            stamps
                .iter()
                .map(|&s| Pose::translation(s, 0.0, 0.0))
                .collect(),
            stamps.to_vec(),
        )
    }

    /// Poses at x = frame number, so a pair's poses are equal exactly when the frames match.
    fn indexed(frames: &[usize]) -> Trajectory {
        Trajectory {
            frame_indices: Some(frames.to_vec()),
            ..Trajectory::new(
                frames
                    .iter()
                    .map(|&f| Pose::translation(f as f64, 0.0, 0.0))
                    .collect(),
            )
        }
    }

    fn plain(n: usize) -> Trajectory {
        Trajectory::new(
            (0..n)
                .map(|f| Pose::translation(f as f64, 0.0, 0.0))
                .collect(),
        )
    }

    #[test]
    fn frame_index_pairing_matches_indices_with_line_numbers() {
        // A 13-column estimate that skips frames 0, 1 and 5 and runs past the ground truth's end.
        let est = indexed(&[2, 3, 4, 6, 7, 9, 10]);
        let gt = plain(10);
        let p = pair_by_frame_index(&gt, &est).unwrap();
        assert_eq!(p.pairing, Pairing::FrameIndex);
        assert_eq!(p.gt_indices, vec![2, 3, 4, 6, 7, 9]);
        assert_eq!(p.est_indices, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(p.gt, p.est);
        // Against another 13-column file: only the frames both have.
        let gt13 = indexed(&[0, 2, 4, 6, 8, 10]);
        let p = pair_by_frame_index(&gt13, &est).unwrap();
        assert_eq!(p.gt_indices, vec![1, 2, 3, 5]);
        assert_eq!(p.est_indices, vec![0, 2, 3, 6]);
        assert_eq!(p.gt, p.est);
        // No common frame.
        let err = pair_by_frame_index(&plain(2), &indexed(&[5, 6])).unwrap_err();
        assert_eq!(
            err.to_string(),
            "no frame is in both files: the ground truth has frames 0–1, the estimate 5–6"
        );
        // Indices built in code are checked as the reader checks a file's.
        let mut bad = indexed(&[1, 3, 3]);
        let err = pair_by_frame_index(&gt, &bad).unwrap_err();
        assert!(
            matches!(
                err,
                MetricsError::FrameIndicesNotIncreasing { position: 2, .. }
            ),
            "{err}"
        );
        bad.frame_indices = Some(vec![1]);
        assert!(matches!(
            pair_by_frame_index(&gt, &bad),
            Err(MetricsError::FrameIndexCount {
                indices: 1,
                poses: 3,
                ..
            })
        ));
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
