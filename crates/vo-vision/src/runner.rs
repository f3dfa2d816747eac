//! Runs the stereo odometry over a whole dataset, one frame in memory at a time.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use vo_config::OdometryConfig;
use vo_dataset::StereoDataset;
use vo_geometry::Pose;

use crate::{FrameRecord, FrameStatus, LossCause, StereoOdometry, VisionError};

/// The outcome of a run: camera-0 poses (one per frame, comparable with KITTI ground truth)
/// and the per-frame records.
#[derive(Debug, Clone)]
pub struct RunOutput {
    pub poses_cam0: Vec<Pose>,
    pub records: Vec<FrameRecord>,
}

/// Summary figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub frames: usize,
    pub lost_frames: usize,
    /// Lost frames whose images could not be read (missing, empty, corrupt, wrong size).
    pub unreadable_frames: usize,
    /// Lost frames counted by cause (only the causes that occurred).
    pub lost_by_cause: BTreeMap<LossCause, usize>,
    pub mean_keypoints_left: f64,
    pub mean_stereo_matches: f64,
    pub mean_temporal_matches: f64,
    pub mean_pnp_inliers: f64,
    pub median_load_ms: f64,
    pub median_detect_ms: f64,
    pub median_describe_ms: f64,
    pub median_stereo_match_ms: f64,
    pub median_temporal_match_ms: f64,
    pub median_pnp_ms: f64,
    /// Median of the per-frame time after loading.
    pub median_frame_ms: f64,
}

/// Prefix of the reason recorded for a frame whose images could not be read.
pub const UNREADABLE_REASON: &str = "image unreadable";

/// Runs the odometry on every frame of `dataset`; `on_frame` sees each record as it is made.
pub fn run_sequence(
    dataset: &dyn StereoDataset,
    config: &OdometryConfig,
    mut on_frame: impl FnMut(usize, &FrameRecord),
) -> Result<RunOutput, VisionError> {
    let rig = *dataset.rig();
    let mut odometry = StereoOdometry::new(config.clone(), rig)?;
    let mut left_poses = Vec::with_capacity(dataset.len());
    let mut records = Vec::with_capacity(dataset.len());
    for i in 0..dataset.len() {
        let t = Instant::now();
        let (pose, mut record) = match dataset.load(i) {
            Ok(frame) => {
                let load_ms = t.elapsed().as_secs_f64() * 1e3;
                let (pose, mut record) = odometry.process(&frame);
                record.timings.load_ms = load_ms;
                (pose, record)
            }
            Err(e) => odometry.skip_frame(
                dataset.frame_number(i),
                dataset.timestamp(i),
                LossCause::of_load_error(&e),
                format!("{UNREADABLE_REASON}: {e}"),
            ),
        };
        record.frame = dataset.frame_number(i);
        on_frame(i, &record);
        left_poses.push(pose);
        records.push(record);
    }
    Ok(RunOutput {
        poses_cam0: rig.left_trajectory_to_cam0(&left_poses),
        records,
    })
}

/// The mean of a set of numbers (0 when empty).
pub fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// The median of a set of numbers (0 when empty).
pub fn median(mut values: Vec<f64>) -> f64 {
    values.retain(|v| v.is_finite());
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

impl RunSummary {
    pub fn from_records(records: &[FrameRecord]) -> Self {
        let med = |f: fn(&FrameRecord) -> f64| median(records.iter().map(f).collect());
        let tracked = || records.iter().filter(|r| !r.status.is_lost());
        Self {
            frames: records.len(),
            lost_frames: records.iter().filter(|r| r.status.is_lost()).count(),
            unreadable_frames: records
                .iter()
                .filter(|r| matches!(&r.status, FrameStatus::Lost { cause, .. } if cause.is_unreadable()))
                .count(),
            lost_by_cause: records.iter().fold(BTreeMap::new(), |mut counts, r| {
                if let FrameStatus::Lost { cause, .. } = &r.status {
                    *counts.entry(*cause).or_insert(0) += 1;
                }
                counts
            }),
            mean_keypoints_left: mean(tracked().map(|r| r.keypoints_left as f64)),
            mean_stereo_matches: mean(tracked().map(|r| r.stereo_matches as f64)),
            mean_temporal_matches: mean(tracked().map(|r| r.temporal_matches as f64)),
            mean_pnp_inliers: mean(tracked().map(|r| r.pnp_inliers as f64)),
            median_load_ms: med(|r| r.timings.load_ms),
            median_detect_ms: med(|r| r.timings.detect_ms),
            median_describe_ms: med(|r| r.timings.describe_ms),
            median_stereo_match_ms: med(|r| r.timings.stereo_match_ms),
            median_temporal_match_ms: med(|r| r.timings.temporal_match_ms),
            median_pnp_ms: med(|r| r.timings.pnp_ms),
            median_frame_ms: med(|r| r.timings.total_ms),
        }
    }
}
