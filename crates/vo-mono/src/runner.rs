//! Runs the monocular pipeline over a sequence, one image in memory at a time.

use std::time::Instant;

use serde::Serialize;
use vo_config::MonoConfig;
use vo_dataset::GrayImage;
use vo_geometry::Pose;
use vo_vision::runner::mean;
use vo_vision::VisionError;

use crate::{MonoFrameRecord, MonoOdometry, MonoSequence, MonoStatus, ScaleSource};

/// Prefix of the reason recorded for a frame whose image could not be read.
pub const UNREADABLE_REASON: &str = "image unreadable";

/// One pose per frame (`w_from_c`, the first frame the world) and the per-frame records.
#[derive(Debug, Clone)]
pub struct MonoRunOutput {
    /// One pose per frame, `w_from_c`.
    pub poses: Vec<Pose>,
    /// One record per frame.
    pub records: Vec<MonoFrameRecord>,
    /// Successful bootstraps (1: never re-bootstrapped).
    pub bootstraps: usize,
}

/// Summary figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonoSummary {
    /// Frames run.
    pub frames: usize,
    /// Frames on which tracking failed.
    pub lost_frames: usize,
    /// Successful bootstraps (1: never re-bootstrapped).
    pub bootstraps: usize,
    /// Frames between SIFT detections of new candidates (the config's).
    pub detection_interval: usize,
    /// Whether bootstrap baselines took their length from the ground truth.
    pub gt_scale: bool,
    /// Mean landmarks tracked into a frame by KLT, over the tracked (`ok`) frames.
    pub mean_tracked_landmarks: f64,
    /// Mean P3P RANSAC inliers, over the tracked frames.
    pub mean_pnp_inliers: f64,
    /// Mean candidates in the state after a frame, over the tracked frames.
    pub mean_candidates: f64,
    /// Mean wall time per frame after loading (ms), every frame counted.
    pub mean_frame_ms: f64,
    /// Mean SIFT detection time per frame (ms), every frame counted.
    pub mean_detect_ms: f64,
    /// Mean KLT time per frame (ms).
    pub mean_klt_ms: f64,
    /// Mean P3P RANSAC and refinement time per frame (ms).
    pub mean_pnp_ms: f64,
}

/// Runs the pipeline on every frame. `gt_scale`: bootstrap baselines from the ground truth
/// (an error when the sequence has none).
pub fn run_mono(
    seq: &MonoSequence,
    config: &MonoConfig,
    gt_scale: bool,
    on_frame: impl FnMut(usize, &MonoFrameRecord),
) -> Result<MonoRunOutput, VisionError> {
    run_mono_viewed(seq, config, gt_scale, on_frame, None)
}

/// What a viewer is handed of each frame that could be read: the image, the record and the
/// odometry after it (its poses, landmarks and candidates); an error stops the run.
pub type MonoViewer<'a> =
    dyn FnMut(&GrayImage, &MonoFrameRecord, &MonoOdometry) -> Result<(), VisionError> + 'a;

/// [`run_mono`] that, with a `viewer`, shows it each frame that could be read. Poses and
/// records are the same with and without one.
pub fn run_mono_viewed(
    seq: &MonoSequence,
    config: &MonoConfig,
    gt_scale: bool,
    mut on_frame: impl FnMut(usize, &MonoFrameRecord),
    mut viewer: Option<&mut MonoViewer<'_>>,
) -> Result<MonoRunOutput, VisionError> {
    let scale = if gt_scale {
        match seq.ground_truth() {
            Some(gt) => ScaleSource::GroundTruth(gt.to_vec()),
            None => {
                return Err(VisionError::NoGroundTruth {
                    sequence: seq.name.clone(),
                })
            }
        }
    } else {
        ScaleSource::Unit
    };
    let mut vo = MonoOdometry::new(
        config.clone(),
        seq.camera,
        seq.layout.report_bootstrap_baseline(),
        scale,
    )?;
    let mut records = Vec::with_capacity(seq.len());
    for i in 0..seq.len() {
        let t = Instant::now();
        let mut record = match seq.load(i) {
            Ok(image) => {
                let load_ms = t.elapsed().as_secs_f64() * 1e3;
                let mut r = vo.process(seq.frame_number(i), seq.timestamp(i), &image)?;
                r.timings.load_ms = load_ms;
                r.frame = seq.frame_number(i);
                if let Some(show) = viewer.as_mut() {
                    show(&image, &r, &vo)?;
                }
                r
            }
            Err(e) => vo.skip_frame(
                seq.frame_number(i),
                seq.timestamp(i),
                format!("{UNREADABLE_REASON}: {e}"),
            ),
        };
        record.frame = seq.frame_number(i);
        on_frame(i, &record);
        records.push(record);
    }
    let bootstraps = vo.bootstraps();
    Ok(MonoRunOutput {
        poses: vo.into_poses(),
        records,
        bootstraps,
    })
}

impl MonoSummary {
    /// The summary of a run with `config`.
    pub fn new(out: &MonoRunOutput, config: &MonoConfig, gt_scale: bool) -> Self {
        let r = &out.records;
        let ok = || r.iter().filter(|r| r.status == MonoStatus::Ok);
        Self {
            frames: r.len(),
            lost_frames: r.iter().filter(|r| r.status.is_lost()).count(),
            bootstraps: out.bootstraps,
            detection_interval: config.candidates.detection_interval,
            gt_scale,
            mean_tracked_landmarks: mean(ok().map(|r| r.tracked_landmarks as f64)),
            mean_pnp_inliers: mean(ok().map(|r| r.pnp_inliers as f64)),
            mean_candidates: mean(ok().map(|r| r.candidates as f64)),
            mean_frame_ms: mean(r.iter().map(|r| r.timings.total_ms)),
            mean_detect_ms: mean(r.iter().map(|r| r.timings.detect_ms)),
            mean_klt_ms: mean(r.iter().map(|r| r.timings.klt_ms)),
            mean_pnp_ms: mean(r.iter().map(|r| r.timings.pnp_ms)),
        }
    }
}
