//! Building a frame's stereo features: keypoints detected and described in both images (on two
//! threads with `parallel_extraction`), the left ones matched along the rows of the right
//! image, their disparities refined, triangulated and bucketed.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Point2, Point3};
use vo_config::OdometryConfig;
use vo_dataset::StereoFrame;
use vo_geometry::StereoRig;

use super::extraction_cache::{ExtractionCache, MeasuredDisparity, MeasuredStereo};
use super::record::{ms_since, StageTimings};
use crate::features::FeatureExtractor;
use crate::keypoint::{Descriptors, Keypoint};
use crate::matching::stereo_match;
use crate::subpixel::match_disparity;
use crate::VisionError;

/// Features of the current frame.
pub(super) struct StereoFeatures {
    pub(super) left: Vec<Keypoint>,
    pub(super) left_desc: Descriptors,
    pub(super) keypoints_right: usize,
    /// For each left keypoint: its right-image column, where stereo-matched.
    pub(super) right_x: Vec<Option<f64>>,
    /// Indices (into `left`) of the stereo features kept as the next reference.
    pub(super) kept: Vec<usize>,
    /// The kept features triangulated, in the left camera's frame.
    pub(super) points: Vec<Point3<f64>>,
    pub(super) stereo_matches: usize,
}

/// The stereo part of a frame's features (see [`StereoFeatures`]).
struct StereoMatches {
    right_x: Vec<Option<f64>>,
    kept: Vec<usize>,
    points: Vec<Point3<f64>>,
    stereo_matches: usize,
}

/// The detectors of the two images.
pub(super) struct Extractors {
    left: FeatureExtractor,
    /// The right image's own extractor when the two images are processed in parallel
    /// (`parallel_extraction`): an OpenCV detector object is not shared between threads.
    right: Option<FeatureExtractor>,
}

impl Extractors {
    /// The configured detector and descriptor (twice with `parallel_extraction`); fails when
    /// either cannot be created.
    pub(super) fn new(config: &OdometryConfig) -> Result<Self, VisionError> {
        let left = FeatureExtractor::new(
            config.detector,
            config.descriptor(),
            &config.detector_params,
        )?;
        let right = if config.parallel_extraction {
            Some(FeatureExtractor::new(
                config.detector,
                config.descriptor(),
                &config.detector_params,
            )?)
        } else {
            None
        };
        Ok(Self { left, right })
    }

    /// Detects and describes both images, then matches them. With two-thread extraction,
    /// stereo matching goes to a second thread while this one runs `alongside` on the left
    /// features (the first temporal search, which needs those only) and returns its result;
    /// otherwise `alongside` is not run. With `shared`, the extraction is read from the cache
    /// under its key when another run stored it (then `alongside` runs after it), and stored
    /// there when not.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn extract<T>(
        &mut self,
        config: &OdometryConfig,
        rig: &StereoRig,
        learnt_offset_px: f64,
        frame: &StereoFrame,
        timings: &mut StageTimings,
        alongside: Option<impl FnOnce(&[Keypoint], &Descriptors) -> T>,
        shared: Option<(&ExtractionCache, &str)>,
    ) -> Result<(StereoFeatures, Option<T>), VisionError> {
        let mut alongside = alongside;
        let mut alongside_result = None;
        let (measured, hit) = match shared {
            None => (
                self.measure(config, frame, &mut alongside, &mut alongside_result)?,
                false,
            ),
            Some((cache, key)) => {
                let (m, hit) = cache.get_or_compute(key, || {
                    self.measure(config, frame, &mut alongside, &mut alongside_result)
                })?;
                (Arc::unwrap_or_clone(m), hit)
            }
        };
        if let Some(alongside) = alongside.take() {
            alongside_result = Some(alongside(&measured.left, &measured.left_desc));
        }
        let t = Instant::now();
        let stereo = triangulate(config, rig, learnt_offset_px, &measured);
        timings.detect_ms = measured.detect_ms;
        timings.describe_ms = measured.describe_ms;
        timings.external_detector_ms = measured.external_detector_ms;
        timings.stereo_match_ms = measured.match_ms + ms_since(t);
        timings.extraction_shared = hit;
        if hit {
            // Work this run did not do but a run computing it would have: the frame's total
            // (which its caller adds its own elapsed time to) includes it.
            timings.total_ms += measured.detect_ms + measured.describe_ms + measured.match_ms;
        }
        let features = StereoFeatures {
            keypoints_right: measured.keypoints_right,
            left: measured.left,
            left_desc: measured.left_desc,
            right_x: stereo.right_x,
            kept: stereo.kept,
            points: stereo.points,
            stereo_matches: stereo.stereo_matches,
        };
        Ok((features, alongside_result))
    }

    /// The frame's keypoints, descriptors and measured stereo disparities; runs `alongside`
    /// beside the disparity measurement with two-thread extraction (taking it out of the
    /// option and leaving its result).
    fn measure<A: FnOnce(&[Keypoint], &Descriptors) -> T, T>(
        &mut self,
        config: &OdometryConfig,
        frame: &StereoFrame,
        alongside: &mut Option<A>,
        alongside_result: &mut Option<T>,
    ) -> Result<MeasuredStereo, VisionError> {
        let mut timings = StageTimings::default();
        let (left, left_desc, right, right_desc) = self.detect_both(frame, &mut timings)?;
        let t = Instant::now();
        let measure_disparities =
            || measure_disparities(config, frame, &left, &left_desc, &right, &right_desc);
        let disparities = match (&self.right, alongside.take()) {
            (Some(_), Some(alongside)) => {
                let (disparities, result) = std::thread::scope(|scope| {
                    let disparities = scope.spawn(measure_disparities);
                    let result = alongside(&left, &left_desc);
                    (disparities.join(), result)
                });
                *alongside_result = Some(result);
                disparities.map_err(|_| VisionError::WorkerPanicked {
                    stage: "stereo matching",
                })?
            }
            (_, not_run) => {
                *alongside = not_run;
                measure_disparities()
            }
        };
        Ok(MeasuredStereo {
            keypoints_right: right.len(),
            left,
            left_desc,
            disparities,
            detect_ms: timings.detect_ms,
            describe_ms: timings.describe_ms,
            external_detector_ms: timings.external_detector_ms,
            match_ms: ms_since(t),
        })
    }

    /// Keypoints and descriptors of the left and the right image.
    #[allow(clippy::type_complexity)]
    fn detect_both(
        &mut self,
        frame: &StereoFrame,
        timings: &mut StageTimings,
    ) -> Result<(Vec<Keypoint>, Descriptors, Vec<Keypoint>, Descriptors), VisionError> {
        let t = Instant::now();
        let ((left, left_desc), (right, right_desc)) =
            if let Some(right_extractor) = self.right.as_mut() {
                // Both images at once; the wall time of the pair is reported as detection.
                let left_extractor = &mut self.left;
                let (l, r) = std::thread::scope(|scope| {
                    let right = scope.spawn(|| right_extractor.detect_and_describe(&frame.right));
                    let left = left_extractor.detect_and_describe(&frame.left);
                    (left, right.join())
                });
                let r = r.map_err(|_| VisionError::WorkerPanicked {
                    stage: "right image's extraction",
                })?;
                timings.detect_ms = ms_since(t);
                (l?, r?)
            } else {
                // One image after the other; with a native descriptor (one OpenCV call per
                // image) all the time is detection and `describe_ms` stays 0.
                let l = self.left.extract(&frame.left)?;
                let r = self.left.extract(&frame.right)?;
                timings.detect_ms = l.detect_ms + r.detect_ms;
                timings.describe_ms = l.describe_ms + r.describe_ms;
                ((l.keypoints, l.descriptors), (r.keypoints, r.descriptors))
            };
        let reported = [Some(&mut self.left), self.right.as_mut()]
            .into_iter()
            .flatten()
            .filter_map(|x| x.take_external_detector_ms())
            .reduce(|a, b| a + b);
        timings.external_detector_ms = reported;
        Ok((left, left_desc, right, right_desc))
    }
}

/// The left keypoints matched along the rows of the right image, with the disparity measured
/// for each match where it can be (sub-pixel, or by block matching).
fn measure_disparities(
    config: &OdometryConfig,
    frame: &StereoFrame,
    left: &[Keypoint],
    left_desc: &Descriptors,
    right: &[Keypoint],
    right_desc: &Descriptors,
) -> Vec<MeasuredDisparity> {
    let matches = stereo_match(left, left_desc, right, right_desc, &config.stereo);
    let block_matching = config.refines_disparity_by_block_matching();
    matches
        .iter()
        .filter_map(|m| {
            let (kl, kr) = (&left[m.left], &right[m.right]);
            match_disparity(&frame.left, &frame.right, kl, kr, block_matching).map(|d| {
                MeasuredDisparity {
                    left: m.left,
                    disparity_px: d,
                }
            })
        })
        .collect()
}

/// The measured stereo matches triangulated with the configured correction and the offset
/// learnt so far (px), and bucketed.
fn triangulate(
    config: &OdometryConfig,
    rig: &StereoRig,
    learnt_offset_px: f64,
    measured: &MeasuredStereo,
) -> StereoMatches {
    let params = &config.stereo;
    let left = &measured.left;
    let mut right_x = vec![None; left.len()];
    let mut candidates = Vec::with_capacity(measured.disparities.len());
    for m in &measured.disparities {
        let kl = &left[m.left];
        // The observed right column keeps the configured correction only; the triangulated
        // depth also takes the offset learnt from the sequence.
        let observed = m.disparity_px + params.disparity_offset_px as f32;
        let disparity = observed + learnt_offset_px as f32;
        if f64::from(disparity) < params.min_disparity_px
            || f64::from(disparity) > params.max_disparity_px
        {
            continue;
        }
        let pixel = Point2::new(f64::from(kl.x), f64::from(kl.y));
        let Some(point) = rig.triangulate(&pixel, f64::from(disparity)) else {
            continue;
        };
        right_x[m.left] = Some(f64::from(kl.x - observed));
        candidates.push((m.left, point));
    }
    let stereo_matches = candidates.len();
    let kept = if config.bucketing.enabled {
        bucket(config, rig, left, &candidates)
    } else {
        (0..candidates.len()).collect()
    };
    let (kept, points): (Vec<usize>, Vec<Point3<f64>>) =
        kept.iter().map(|&c| candidates[c]).unzip();
    StereoMatches {
        right_x,
        kept,
        points,
        stereo_matches,
    }
}

/// Keeps at most `max_per_cell` of the strongest candidates in each grid cell.
fn bucket(
    config: &OdometryConfig,
    rig: &StereoRig,
    left: &[Keypoint],
    candidates: &[(usize, Point3<f64>)],
) -> Vec<usize> {
    let b = &config.bucketing;
    let cols = rig.width.div_ceil(b.cell_width_px) as usize;
    let rows = rig.height.div_ceil(b.cell_height_px) as usize;
    let mut cells: Vec<Vec<usize>> = vec![Vec::new(); cols * rows];
    for (c, (i, _)) in candidates.iter().enumerate() {
        let k = &left[*i];
        let cx = ((k.x.max(0.0) as u32) / b.cell_width_px) as usize;
        let cy = ((k.y.max(0.0) as u32) / b.cell_height_px) as usize;
        if cx < cols && cy < rows {
            cells[cy * cols + cx].push(c);
        }
    }
    let mut kept = Vec::new();
    for cell in &mut cells {
        cell.sort_by(|&a, &b| {
            left[candidates[b].0]
                .response
                .total_cmp(&left[candidates[a].0].response)
        });
        kept.extend(cell.iter().take(b.max_per_cell));
    }
    kept.sort_unstable();
    kept
}

/// A keypoint's position as a pixel.
pub(super) fn keypoint_pixel(k: &Keypoint) -> Point2<f64> {
    Point2::new(f64::from(k.x), f64::from(k.y))
}
