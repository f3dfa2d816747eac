//! The headline accuracy figures of one odometry run, as the stereo pipeline's bar states them.

use serde::Serialize;
use vo_geometry::Pose;

use crate::{
    align, ape, kitti_segment_errors, paper_drift, rpe, AlignMode, Delta, KittiErrors, MetricsError,
};

/// Accuracy of an estimate paired frame by frame with its ground truth (both camera-0 poses,
/// first = identity).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunAccuracy {
    /// Mean per-frame relative translation error, RPE with Δ = 1 frame (m). Invariant to a
    /// rigid alignment, so computed on the estimate as given.
    pub rpe_translation_mean_m: f64,
    /// Mean per-frame relative rotation error, RPE with Δ = 1 frame (degrees).
    pub rpe_rotation_mean_deg: f64,
    /// ‖p_N − g_N‖ at the last frame, unaligned, as a percentage of the ground-truth path length.
    pub end_point_error_percent: f64,
    /// APE translation RMSE after SE(3) Umeyama alignment on all poses (m).
    pub ape_se3_rmse_m: f64,
    /// KITTI devkit segment errors, unaligned.
    pub kitti: KittiErrors,
    /// The paper's drift D(N) at the last frame, unaligned (m).
    pub final_drift_m: f64,
    /// Length of the ground-truth path (m).
    pub gt_path_length_m: f64,
}

impl RunAccuracy {
    /// The figures of an estimate paired pose by pose with the ground truth (equal counts).
    pub fn compute(gt: &[Pose], est: &[Pose]) -> Result<Self, MetricsError> {
        if gt.len() != est.len() {
            return Err(MetricsError::CountMismatch {
                gt: gt.len(),
                est: est.len(),
            });
        }
        let rel = rpe(gt, est, Delta::Frames(1))?;
        let length: f64 = gt
            .windows(2)
            .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
            .sum();
        let end = match (gt.last(), est.last()) {
            (Some(g), Some(p)) => (g.translation.vector - p.translation.vector).norm(),
            _ => 0.0,
        };
        let alignment = align(est, gt, AlignMode::Se3, None)?;
        let aligned = alignment.apply(est);
        let ape_result = ape(gt, &aligned)?;
        let drift = paper_drift(gt, est)?;
        Ok(Self {
            rpe_translation_mean_m: rel.translation_m.map(|s| s.mean).unwrap_or(0.0),
            rpe_rotation_mean_deg: rel.rotation_deg.map(|s| s.mean).unwrap_or(0.0),
            end_point_error_percent: if length > 0.0 {
                100.0 * end / length
            } else {
                0.0
            },
            ape_se3_rmse_m: ape_result.translation_m.rmse,
            kitti: kitti_segment_errors(gt, est)?,
            final_drift_m: drift.last().copied().unwrap_or(0.0),
            gt_path_length_m: length,
        })
    }
}
