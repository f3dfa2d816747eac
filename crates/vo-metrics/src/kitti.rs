//! The KITTI odometry devkit's segment errors (`evaluate_odometry.cpp`).

use serde::Serialize;
use vo_geometry::{relative_pose, Pose};

use crate::angle::angle_rad;
use crate::MetricsError;

/// The devkit's segment lengths (m).
pub const SEGMENT_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];
/// The devkit starts a segment at every 10th frame.
pub const SEGMENT_START_STEP: usize = 10;

/// The errors of one segment length.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LengthErrors {
    /// Segment length (m).
    pub length_m: f64,
    /// Number of segments of this length evaluated.
    pub segments: usize,
    /// Absent when no segment of this length fits in the trajectory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_rel_percent: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    /// Mean rotation error per path length (degrees per 100 m); absent as `t_rel_percent` is.
    pub r_rel_deg_per_100m: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
/// The devkit's segment errors of a run, or why none is defined.
pub enum KittiErrors {
    /// Averages over all segments of all lengths pooled, as the devkit's summary.
    Segments {
        /// Mean translation error over the segments (percent of segment length).
        t_rel_percent: f64,
        /// Mean rotation error over the segments (degrees per 100 m).
        r_rel_deg_per_100m: f64,
        /// Segments evaluated.
        segments: usize,
        /// Segments of the ground truth left out because the estimate lacks their first or last
        /// frame (0 for a complete estimate).
        segments_missing_frames: usize,
        /// The errors of each segment length in [`SEGMENT_LENGTHS_M`].
        per_length: Vec<LengthErrors>,
    },
    /// The ground-truth path is shorter than the shortest segment (100 m): no error is defined.
    NoSegment {
        /// Length of the ground-truth path (m).
        path_length_m: f64,
    },
    /// The ground truth has segments, but the estimate lacks the first or last frame of each.
    NoCompleteSegment {
        /// Length of the ground-truth path (m).
        path_length_m: f64,
        /// Ground-truth segments whose first or last frame the estimate lacks.
        segments_missing_frames: usize,
    },
}

impl KittiErrors {
    /// The pooled translation error (percent), when segments were evaluated.
    pub fn t_rel_percent(&self) -> Option<f64> {
        match self {
            Self::Segments { t_rel_percent, .. } => Some(*t_rel_percent),
            Self::NoSegment { .. } | Self::NoCompleteSegment { .. } => None,
        }
    }

    /// The pooled rotation error (degrees per 100 m), when segments were evaluated.
    pub fn r_rel_deg_per_100m(&self) -> Option<f64> {
        match self {
            Self::Segments {
                r_rel_deg_per_100m, ..
            } => Some(*r_rel_deg_per_100m),
            Self::NoSegment { .. } | Self::NoCompleteSegment { .. } => None,
        }
    }
}

/// The ground truth's accumulated path length at each pose (m).
pub fn path_distances(poses: &[Pose]) -> Vec<f64> {
    let mut dist = Vec::with_capacity(poses.len());
    let mut total = 0.0;
    for (i, p) in poses.iter().enumerate() {
        if i > 0 {
            total += (p.translation.vector - poses[i - 1].translation.vector).norm();
        }
        dist.push(total);
    }
    dist
}

/// Segment errors as the devkit computes them: for each start frame (every 10th) and length,
/// the end frame is the first whose ground-truth path distance from the start reaches the length
/// (the issue's definition; the devkit writes `dist[i] > dist[first] + len`, which differs only
/// on exact ties, as in synthetic data with whole-metre steps); the error pose is
/// E = (P_s⁻¹·P_e)⁻¹·(G_s⁻¹·G_e), t_err = ‖t_E‖/len and r_err = angle(R_E)/len, averaged over all
/// segments pooled (t in %, r in deg per 100 m). `est[i]` is the estimate of frame i.
pub fn kitti_segment_errors(gt: &[Pose], est: &[Pose]) -> Result<KittiErrors, MetricsError> {
    if gt.len() != est.len() {
        return Err(MetricsError::CountMismatch {
            gt: gt.len(),
            est: est.len(),
        });
    }
    let frames: Vec<usize> = (0..gt.len()).collect();
    kitti_segment_errors_at(gt, &frames, est)
}

/// [`kitti_segment_errors`] for an estimate of some ground-truth frames only: `est[k]` is the
/// estimate of ground-truth frame `frames[k]` (strictly increasing). The segments, and their
/// path distances, are the full ground truth's; a segment counts only when the estimate has
/// both its first and its last frame, the others are counted as missing frames. (The devkit
/// refuses an estimate without a pose for every frame.)
pub fn kitti_segment_errors_at(
    gt: &[Pose],
    frames: &[usize],
    est: &[Pose],
) -> Result<KittiErrors, MetricsError> {
    if frames.len() != est.len() {
        return Err(MetricsError::Parameter(format!(
            "{} frame numbers for {} estimated poses",
            frames.len(),
            est.len()
        )));
    }
    // The estimate of each ground-truth frame, where there is one.
    let mut est_of_frame: Vec<Option<&Pose>> = vec![None; gt.len()];
    for (k, (&frame, pose)) in frames.iter().zip(est).enumerate() {
        if frame >= gt.len() || (k > 0 && frame <= frames[k - 1]) {
            return Err(MetricsError::Parameter(format!(
                "frame {frame} (pose {k}) is not an increasing ground-truth frame below {}",
                gt.len()
            )));
        }
        est_of_frame[frame] = Some(pose);
    }
    let dist = path_distances(gt);
    let mut per_length: Vec<(usize, f64, f64)> = vec![(0, 0.0, 0.0); SEGMENT_LENGTHS_M.len()];
    let mut missing = 0;
    for first in (0..gt.len()).step_by(SEGMENT_START_STEP) {
        for (k, &len) in SEGMENT_LENGTHS_M.iter().enumerate() {
            // Distances only grow, so a binary search finds the first frame reaching the length.
            let target = dist[first] + len;
            let last = first + dist[first..].partition_point(|&d| d < target);
            if last >= gt.len() {
                continue;
            }
            let (Some(est_first), Some(est_last)) = (est_of_frame[first], est_of_frame[last])
            else {
                missing += 1;
                continue;
            };
            let error = relative_pose(
                &relative_pose(est_first, est_last),
                &relative_pose(&gt[first], &gt[last]),
            );
            let entry = &mut per_length[k];
            entry.0 += 1;
            entry.1 += error.translation.vector.norm() / len;
            entry.2 += angle_rad(&error.rotation) / len;
        }
    }
    let segments: usize = per_length.iter().map(|e| e.0).sum();
    let path_length_m = dist.last().copied().unwrap_or(0.0);
    if segments == 0 {
        return Ok(if missing == 0 {
            KittiErrors::NoSegment { path_length_m }
        } else {
            KittiErrors::NoCompleteSegment {
                path_length_m,
                segments_missing_frames: missing,
            }
        });
    }
    let to_percent = |t_per_m: f64| t_per_m * 100.0;
    let to_deg_per_100m = |r_rad_per_m: f64| r_rad_per_m.to_degrees() * 100.0;
    let (t_sum, r_sum) = per_length
        .iter()
        .fold((0.0, 0.0), |(t, r), e| (t + e.1, r + e.2));
    let n = segments as f64;
    Ok(KittiErrors::Segments {
        t_rel_percent: to_percent(t_sum / n),
        r_rel_deg_per_100m: to_deg_per_100m(r_sum / n),
        segments,
        segments_missing_frames: missing,
        per_length: SEGMENT_LENGTHS_M
            .iter()
            .zip(&per_length)
            .map(|(&length_m, &(count, t, r))| LengthErrors {
                length_m,
                segments: count,
                t_rel_percent: (count > 0).then(|| to_percent(t / count as f64)),
                r_rel_deg_per_100m: (count > 0).then(|| to_deg_per_100m(r / count as f64)),
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn line(n: usize, step: f64) -> Vec<Pose> {
        (0..n)
            .map(|i| Pose::translation(0.0, 0.0, step * i as f64))
            .collect()
    }

    #[test]
    fn straight_line_with_scale_error() {
        // 1000 m in 1 m steps; the estimate is 3 % too long: every segment's error is 3 % of its
        // length, whatever the start, and there is no rotation error.
        let gt = line(1001, 1.0);
        for s in [1.03, 0.9] {
            let est = line(1001, s);
            let KittiErrors::Segments {
                t_rel_percent,
                r_rel_deg_per_100m,
                segments,
                segments_missing_frames,
                per_length,
            } = kitti_segment_errors(&gt, &est).unwrap()
            else {
                panic!("1000 m has segments");
            };
            assert!(
                (t_rel_percent - (s - 1.0f64).abs() * 100.0).abs() < 1e-9,
                "{t_rel_percent}"
            );
            assert_eq!(r_rel_deg_per_100m, 0.0);
            // Starts 0, 10, …: a 100 m segment ends at start + 100, so it fits for starts
            // 0..=900 (91 starts); an 800 m one for starts 0..=200 (21).
            assert_eq!(per_length[0].segments, 91);
            assert_eq!(per_length[7].segments, 21);
            assert_eq!(segments, (1..=8).map(|k| 101 - 10 * k).sum::<usize>());
            assert_eq!(segments_missing_frames, 0);
        }
    }

    #[test]
    fn partial_estimate_uses_only_segments_with_both_frames() {
        // 1000 m in 1 m steps. The estimate has frames 25..=1000 only, and its heading turns by
        // ω per frame from frame 0 (so a segment's rotation error is len·ω, whatever its start).
        let gt = line(1001, 1.0);
        let omega_deg = 0.002;
        let frames: Vec<usize> = (25..=1000).collect();
        let est: Vec<Pose> = frames
            .iter()
            .map(|&f| {
                Pose::translation(0.0, 0.0, f as f64)
                    * Pose::rotation(Vector3::y() * (omega_deg * f as f64).to_radians())
            })
            .collect();
        let KittiErrors::Segments {
            segments,
            segments_missing_frames,
            per_length,
            r_rel_deg_per_100m,
            ..
        } = kitti_segment_errors_at(&gt, &frames, &est).unwrap()
        else {
            panic!("the estimate covers 975 m");
        };
        // Starts 0, 10 and 20 lack their first frame: 3 per length that fits, and the 800 m
        // length fits from starts 0..=200 only. Their end frames (start + len) are all present.
        assert_eq!(segments_missing_frames, 3 * 8);
        assert_eq!(per_length[0].segments, 91 - 3);
        assert_eq!(per_length[7].segments, 21 - 3);
        assert_eq!(
            segments + segments_missing_frames,
            (1..=8).map(|k| 101 - 10 * k).sum::<usize>()
        );
        assert!((r_rel_deg_per_100m - omega_deg * 100.0).abs() < 1e-9);

        // Frames 0..=199 only: just the segments inside them count.
        let short: Vec<usize> = (0..200).collect();
        let r = kitti_segment_errors_at(&gt, &short, &gt[..200]).unwrap();
        let KittiErrors::Segments { per_length, .. } = &r else {
            panic!("{r:?}");
        };
        // 100 m segments from starts 0..=90 end at ≤ 190; the start 100 ends at 200 (absent).
        assert_eq!(per_length[0].segments, 10);
        assert_eq!(per_length[1].segments, 0);
        // A single frame: every segment lacks its first or its last frame.
        let r = kitti_segment_errors_at(&gt, &[500], &gt[500..501]).unwrap();
        assert!(
            matches!(
                r,
                KittiErrors::NoCompleteSegment {
                    segments_missing_frames: 448,
                    ..
                }
            ),
            "{r:?}"
        );
        // Frames out of order or past the ground truth are refused, not indexed.
        assert!(kitti_segment_errors_at(&gt, &[3, 2], &gt[..2]).is_err());
        assert!(kitti_segment_errors_at(&gt, &[1001], &gt[..1]).is_err());
    }

    #[test]
    fn known_rotation_error_per_length() {
        // Same positions, but the estimate's heading turns by ω per frame: a segment from s to
        // e = s + len has the rotation error len·ω, so r_rel = ω per metre.
        let gt = line(300, 1.0);
        let omega_deg = 0.001;
        let est: Vec<Pose> = gt
            .iter()
            .enumerate()
            .map(|(i, p)| p * Pose::rotation(Vector3::y() * (omega_deg * i as f64).to_radians()))
            .collect();
        let r = kitti_segment_errors(&gt, &est).unwrap();
        let KittiErrors::Segments { per_length, .. } = &r else {
            panic!("300 m has segments");
        };
        let expected = omega_deg * 100.0;
        let got = per_length[0].r_rel_deg_per_100m.unwrap();
        assert!((got - expected).abs() < 1e-9, "{got} vs {expected}");
        assert_eq!(per_length[3].segments, 0);
        assert_eq!(per_length[3].r_rel_deg_per_100m, None);
    }

    #[test]
    fn shorter_than_100_m_has_no_segment() {
        let gt = line(60, 1.0);
        let r = kitti_segment_errors(&gt, &line(60, 1.2)).unwrap();
        assert_eq!(
            r,
            KittiErrors::NoSegment {
                path_length_m: 59.0
            }
        );
        assert_eq!(r.t_rel_percent(), None);
        let json = serde_json::to_string(&r).unwrap();
        assert_eq!(json, r#"{"status":"no_segment","path_length_m":59.0}"#);
    }
}
