//! The speed benchmark behind `vobench bench`: the odometry's time per frame against the floor
//! that OpenCV's own kernels set, detect + describe of both images alone.
//!
//! Each frame is timed twice in a row, floor first, so both figures of a frame see the same
//! machine state; the ratio is formed per repeat from the medians over frames.

use std::time::Instant;

use serde::{Deserialize, Serialize};
use vo_config::OdometryConfig;
use vo_dataset::{GrayImage, StereoFrame};
use vo_geometry::StereoRig;

use crate::runner::median;
use crate::{FeatureExtractor, StereoOdometry, VisionError};

/// Medians over the timed frames of one repeat, milliseconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RepeatTimes {
    /// The odometry's whole step per frame (image load excluded).
    pub frame_ms: f64,
    /// Detect + describe of the left and right image alone, by a separate extractor.
    pub floor_ms: f64,
    /// `frame_ms / floor_ms`.
    pub ratio: f64,
    /// The odometry's detection ([`StageTimings::detect_ms`](crate::StageTimings::detect_ms)).
    pub detect_ms: f64,
    /// The odometry's description.
    pub describe_ms: f64,
    /// The odometry's stereo matching.
    pub stereo_match_ms: f64,
    /// The odometry's temporal matching.
    pub temporal_match_ms: f64,
    /// The odometry's motion estimation.
    pub pnp_ms: f64,
    /// The sliding window's adjustment (0 without a back-end).
    #[serde(default)]
    pub window_ms: f64,
    /// What the stages leave of the frame: hashing, bucketing, bookkeeping.
    pub other_ms: f64,
}

/// All repeats of one configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BenchResult {
    /// The figures of each repeat, in order.
    pub repeats: Vec<RepeatTimes>,
    /// Frames timed per repeat (the first frame of a repeat has nothing to track and is left
    /// out).
    pub timed_frames: usize,
}

impl BenchResult {
    /// The median over repeats of one figure.
    pub fn median_of(&self, figure: fn(&RepeatTimes) -> f64) -> f64 {
        median(self.repeats.iter().map(figure).collect())
    }
}

/// Times the odometry and the floor on `frames`, `repeats` times, each repeat with a fresh
/// odometry (the same work every time).
pub fn bench_odometry(
    frames: &[StereoFrame],
    rig: &StereoRig,
    config: &OdometryConfig,
    repeats: usize,
) -> Result<BenchResult, VisionError> {
    let mut floor_extractor = FeatureExtractor::new(
        config.detector,
        config.descriptor(),
        &config.detector_params,
    )?;
    let mut result = BenchResult {
        repeats: Vec::with_capacity(repeats),
        timed_frames: frames.len().saturating_sub(1),
    };
    for _ in 0..repeats {
        let mut odometry = StereoOdometry::new(config.clone(), *rig)?;
        let mut floor = Vec::with_capacity(frames.len());
        let mut records = Vec::with_capacity(frames.len());
        for (i, frame) in frames.iter().enumerate() {
            let f = floor_ms(&mut floor_extractor, &frame.left, &frame.right)?;
            let (_, record) = odometry.process(frame);
            if let Some(fatal) = odometry.take_fatal_error() {
                return Err(fatal);
            }
            if i > 0 {
                floor.push(f);
                records.push(record);
            }
        }
        let stage = |f: fn(&crate::StageTimings) -> f64| {
            median(records.iter().map(|r| f(&r.timings)).collect())
        };
        let other = median(
            records
                .iter()
                .map(|r| {
                    let t = &r.timings;
                    t.total_ms
                        - t.detect_ms
                        - t.describe_ms
                        - t.stereo_match_ms
                        - t.temporal_match_ms
                        - t.pnp_ms
                        - t.window_ms.unwrap_or(0.0)
                })
                .collect(),
        );
        let frame_ms = stage(|t| t.total_ms);
        let floor_ms = median(floor);
        result.repeats.push(RepeatTimes {
            frame_ms,
            floor_ms,
            ratio: if floor_ms > 0.0 {
                frame_ms / floor_ms
            } else {
                f64::NAN
            },
            detect_ms: stage(|t| t.detect_ms),
            describe_ms: stage(|t| t.describe_ms),
            stereo_match_ms: stage(|t| t.stereo_match_ms),
            temporal_match_ms: stage(|t| t.temporal_match_ms),
            pnp_ms: stage(|t| t.pnp_ms),
            window_ms: stage(|t| t.window_ms.unwrap_or(0.0)),
            other_ms: other,
        });
    }
    Ok(result)
}

/// Detect + describe of both images, milliseconds: the least any feature-based stereo
/// odometry with this detector and descriptor must spend on a frame.
fn floor_ms(
    extractor: &mut FeatureExtractor,
    left: &GrayImage,
    right: &GrayImage,
) -> Result<f64, VisionError> {
    let t = Instant::now();
    let l = extractor.detect_and_describe(left)?;
    let r = extractor.detect_and_describe(right)?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    std::hint::black_box((l, r));
    Ok(ms)
}
