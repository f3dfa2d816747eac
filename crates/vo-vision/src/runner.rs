//! Runs the stereo odometry over a whole dataset, one frame in memory at a time.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use vo_config::OdometryConfig;
use vo_dataset::{StereoDataset, StereoFrame};
use vo_geometry::Pose;

use crate::odometry::{OdometryCheckpoint, SharedExtraction};
use crate::{FrameRecord, FrameStatus, FrameView, LossCause, StereoOdometry, VisionError};

/// The outcome of a run: camera-0 poses (one per frame, comparable with KITTI ground truth)
/// and the per-frame records.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// World pose of camera 0 for each frame (world = camera 0 at the first frame).
    pub poses_cam0: Vec<Pose>,
    /// One record per frame, in order.
    pub records: Vec<FrameRecord>,
}

/// Summary figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Frames processed.
    pub frames: usize,
    /// Frames lost, whatever the cause.
    pub lost_frames: usize,
    /// Lost frames whose images could not be read (missing, empty, corrupt, wrong size).
    pub unreadable_frames: usize,
    /// Lost frames counted by cause (only the causes that occurred).
    pub lost_by_cause: BTreeMap<LossCause, usize>,
    /// Mean left-image keypoints of the frames not lost.
    pub mean_keypoints_left: f64,
    /// Mean stereo matches of the frames not lost.
    pub mean_stereo_matches: f64,
    /// Mean temporal matches of the frames not lost.
    pub mean_temporal_matches: f64,
    /// Mean PnP inliers of the frames not lost.
    pub mean_pnp_inliers: f64,
    /// Median of [`StageTimings::load_ms`](crate::StageTimings::load_ms) over the frames whose
    /// images were read, lost ones included (ms); the medians below likewise.
    pub median_load_ms: f64,
    /// Median detection time (ms).
    pub median_detect_ms: f64,
    /// Median description time (ms).
    pub median_describe_ms: f64,
    /// Median stereo matching time (ms).
    pub median_stereo_match_ms: f64,
    /// Median temporal matching time (ms).
    pub median_temporal_match_ms: f64,
    /// Median motion estimation time (ms).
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
    on_frame: impl FnMut(usize, &FrameRecord),
) -> Result<RunOutput, VisionError> {
    run_sequence_checkpointed(dataset, config, None, 0, on_frame, |_| Ok(()))
}

/// A run interrupted after `next_index` frames: what it had produced and the odometry's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunCheckpoint {
    /// What the run was: a checkpoint only continues the same run.
    pub dataset: String,
    /// The sequence frame numbers of the dataset's selected frames.
    pub frames: Vec<usize>,
    /// The run's configuration.
    pub config: OdometryConfig,
    /// Index (into the dataset's selected frames) of the next frame to process.
    pub next_index: usize,
    /// World pose of the left camera for each frame processed.
    pub left_poses: Vec<Pose>,
    /// The record of each frame processed.
    pub records: Vec<FrameRecord>,
    /// The odometry's state after the last frame processed.
    pub odometry: OdometryCheckpoint,
}

impl RunCheckpoint {
    /// Writes the checkpoint as JSON to `path`, atomically: a crash mid-write keeps the last one.
    pub fn save(&self, path: &std::path::Path) -> Result<(), VisionError> {
        let failed =
            |source: Box<dyn std::error::Error + Send + Sync>| VisionError::CheckpointWrite {
                path: path.to_path_buf(),
                source,
            };
        let json = serde_json::to_vec(self).map_err(|e| failed(e.into()))?;
        vo_dataset::write_atomic(path, &json).map_err(|e| failed(e.into()))
    }

    /// Why this checkpoint cannot continue a run of `config` on `dataset`, if it cannot.
    pub fn mismatch(&self, dataset: &dyn StereoDataset, config: &OdometryConfig) -> Option<String> {
        let frames: Vec<usize> = (0..dataset.len())
            .map(|i| dataset.frame_number(i))
            .collect();
        if self.dataset != dataset.name() || self.frames != frames {
            Some(format!(
                "it was made on {} ({} frames), not on {} ({} frames)",
                self.dataset,
                self.frames.len(),
                dataset.name(),
                frames.len()
            ))
        } else if &self.config != config {
            Some("it was made with another configuration".into())
        } else if self.next_index > frames.len()
            || self.left_poses.len() != self.next_index
            || self.records.len() != self.next_index
        {
            Some(format!(
                "it is inconsistent ({} poses and {} records for {} frames)",
                self.left_poses.len(),
                self.records.len(),
                self.next_index
            ))
        } else {
            None
        }
    }
}

/// [`run_sequence`] that starts from `resume` when given (a checkpoint of the same run, see
/// [`RunCheckpoint::mismatch`]) and hands `on_checkpoint` a checkpoint after every
/// `checkpoint_every` frames (0: never). The frames after a restored checkpoint are processed
/// exactly as in an uninterrupted run, so the poses and records (timings aside) are identical.
pub fn run_sequence_checkpointed(
    dataset: &dyn StereoDataset,
    config: &OdometryConfig,
    resume: Option<RunCheckpoint>,
    checkpoint_every: usize,
    on_frame: impl FnMut(usize, &FrameRecord),
    on_checkpoint: impl FnMut(&RunCheckpoint) -> Result<(), VisionError>,
) -> Result<RunOutput, VisionError> {
    run_sequence_viewed(
        dataset,
        config,
        resume,
        checkpoint_every,
        on_frame,
        on_checkpoint,
        None,
    )
}

/// [`run_sequence_checkpointed`] whose frames' extractions are shared through `shared` (see
/// [`StereoOdometry::sharing_extraction`]): the poses and records are the same, timings aside.
pub fn run_sequence_shared(
    dataset: &dyn StereoDataset,
    config: &OdometryConfig,
    resume: Option<RunCheckpoint>,
    checkpoint_every: usize,
    shared: Option<&SharedExtraction>,
    on_checkpoint: impl FnMut(&RunCheckpoint) -> Result<(), VisionError>,
) -> Result<RunOutput, VisionError> {
    run_frames(
        dataset,
        config,
        resume,
        checkpoint_every,
        |_, _| {},
        on_checkpoint,
        None,
        shared,
    )
}

/// What a viewer is handed of each frame that could be read: the images, the record and
/// what the odometry saw (see [`FrameView`]); an error stops the run.
pub type FrameViewer<'a> =
    dyn FnMut(&StereoFrame, &FrameRecord, &FrameView) -> Result<(), VisionError> + 'a;

/// [`run_sequence_checkpointed`] that, with a `viewer`, shows it each frame that could be
/// read. Poses and records are the same with and without one.
pub fn run_sequence_viewed(
    dataset: &dyn StereoDataset,
    config: &OdometryConfig,
    resume: Option<RunCheckpoint>,
    checkpoint_every: usize,
    on_frame: impl FnMut(usize, &FrameRecord),
    on_checkpoint: impl FnMut(&RunCheckpoint) -> Result<(), VisionError>,
    viewer: Option<&mut FrameViewer<'_>>,
) -> Result<RunOutput, VisionError> {
    run_frames(
        dataset,
        config,
        resume,
        checkpoint_every,
        on_frame,
        on_checkpoint,
        viewer,
        None,
    )
}

/// The run behind every `run_sequence*` function.
#[allow(clippy::too_many_arguments)]
fn run_frames(
    dataset: &dyn StereoDataset,
    config: &OdometryConfig,
    resume: Option<RunCheckpoint>,
    checkpoint_every: usize,
    mut on_frame: impl FnMut(usize, &FrameRecord),
    mut on_checkpoint: impl FnMut(&RunCheckpoint) -> Result<(), VisionError>,
    mut viewer: Option<&mut FrameViewer<'_>>,
    shared: Option<&SharedExtraction>,
) -> Result<RunOutput, VisionError> {
    // Reused from frame to frame; only filled when there is a viewer.
    let mut view = FrameView::default();
    let rig = *dataset.rig();
    let frames: Vec<usize> = (0..dataset.len())
        .map(|i| dataset.frame_number(i))
        .collect();
    let (mut odometry, mut left_poses, mut records, start) = match resume {
        None => (
            StereoOdometry::new(config.clone(), rig)?,
            Vec::with_capacity(dataset.len()),
            Vec::with_capacity(dataset.len()),
            0,
        ),
        Some(c) => {
            if let Some(why) = c.mismatch(dataset, config) {
                return Err(VisionError::CheckpointMismatch { why });
            }
            let reference_image = match c.odometry.reference_frame() {
                None => None,
                Some(frame) => {
                    let index = frames
                        .iter()
                        .position(|&f| f == frame)
                        .ok_or(VisionError::CheckpointFrameMissing { frame })?;
                    let image = dataset
                        .load(index)
                        .map_err(VisionError::CheckpointFrameRead)?;
                    Some(image.left)
                }
            };
            let odometry =
                StereoOdometry::restore(config.clone(), rig, c.odometry, reference_image)?;
            (odometry, c.left_poses, c.records, c.next_index)
        }
    };
    if let Some(shared) = shared {
        odometry = odometry.sharing_extraction(shared.clone());
    }
    for i in start..dataset.len() {
        let t = Instant::now();
        let loaded = match shared {
            Some(shared) => shared.load(dataset, i),
            None => dataset.load(i).map(Arc::new),
        };
        let (pose, mut record) = match loaded {
            Ok(frame) => {
                let load_ms = t.elapsed().as_secs_f64() * 1e3;
                let wanted = viewer.is_some().then_some(&mut view);
                let (pose, mut record) = odometry.process_viewed(&frame, wanted);
                if let Some(mut fatal) = odometry.take_fatal_error() {
                    if let VisionError::External { image, .. } = &mut fatal {
                        *image = format!("frame {}, {image}", dataset.frame_number(i));
                    }
                    return Err(fatal);
                }
                record.timings.load_ms = load_ms;
                record.frame = dataset.frame_number(i);
                if let Some(show) = viewer.as_mut() {
                    show(&frame, &record, &view)?;
                }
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
        let done = i + 1;
        if checkpoint_every > 0 && done % checkpoint_every == 0 && done < dataset.len() {
            on_checkpoint(&RunCheckpoint {
                dataset: dataset.name(),
                frames: frames.clone(),
                config: config.clone(),
                next_index: done,
                left_poses: left_poses.clone(),
                records: records.clone(),
                odometry: odometry.checkpoint(),
            })?;
        }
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
    /// The summary of a run's records.
    pub fn from_records(records: &[FrameRecord]) -> Self {
        // A frame whose images could not be read did no work: its zero timings are left out.
        let med = |f: fn(&FrameRecord) -> f64| {
            median(
                records
                    .iter()
                    .filter(|r| !r.status.is_unreadable())
                    .map(f)
                    .collect(),
            )
        };
        let tracked = || records.iter().filter(|r| !r.status.is_lost());
        Self {
            frames: records.len(),
            lost_frames: records.iter().filter(|r| r.status.is_lost()).count(),
            unreadable_frames: records.iter().filter(|r| r.status.is_unreadable()).count(),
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
