//! The measurements of one job: per-image (keypoints, timings, stereo matching, repeatability)
//! and full VO runs. OpenCV enters only through `vo-vision` and the resize. The jobs and the
//! measurements they give are defined below it ([`crate::job`], [`crate::record`]) and
//! re-exported here.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use vo_config::{BenchConfig, DetectorParams, Interpolation, OdometryConfig};
use vo_dataset::{DatasetError, GrayImage, StereoDataset, StereoFrame};
use vo_geometry::{Pose, StereoRig};
use vo_vision::convert::{gray_as_mat, mat_to_gray};
use vo_vision::matching::{descriptor_distance, stereo_match};
use vo_vision::odometry::{ExtractionCache, SharedExtraction};
use vo_vision::subpixel::refine_disparity;
use vo_vision::{FeatureExtractor, Keypoint, VisionError};

use crate::degrade::{self, noise_key, BarrelModel, Side};
pub use crate::job::{ImageJob, VoJob};
pub use crate::record::{ImageMeasurement, RunSeeds, Timing, VoAccuracy, VoMeasurement, VoSeries};
use crate::repeatability::{
    evaluate_with_grid, matching_score, Identity, KeyRegion, PointMap, Scale, Then,
    FAST_GRID_SAMPLES,
};
use crate::sysstat::ResourceMeter;

/// Resizes with OpenCV's `resize` and the named filter; the same size is a copy.
pub fn resize(
    image: &GrayImage,
    width: u32,
    height: u32,
    interpolation: Interpolation,
) -> Result<GrayImage, VisionError> {
    if (width, height) == image.size() {
        return Ok(image.clone());
    }
    let flag = match interpolation {
        Interpolation::Nearest => opencv::imgproc::INTER_NEAREST,
        Interpolation::Linear => opencv::imgproc::INTER_LINEAR,
        Interpolation::Cubic => opencv::imgproc::INTER_CUBIC,
        Interpolation::Area => opencv::imgproc::INTER_AREA,
        Interpolation::Lanczos4 => opencv::imgproc::INTER_LANCZOS4,
    };
    let src = gray_as_mat(image)?;
    let mut dst = opencv::core::Mat::default();
    opencv::imgproc::resize(
        &src,
        &mut dst,
        opencv::core::Size::new(width as i32, height as i32),
        0.0,
        0.0,
        flag,
    )?;
    mat_to_gray(&dst)
}

/// How a [`MappedDataset`] maps each image: from the frame number, the side and the image read.
type ImageMap<'a> =
    Box<dyn Fn(usize, Side, &GrayImage) -> Result<GrayImage, DatasetError> + Send + Sync + 'a>;

/// A dataset whose images are mapped as they are read (resampled to another size, degraded);
/// everything else is the inner dataset's, but the rig, which a resize scales.
pub struct MappedDataset<'a> {
    inner: &'a dyn StereoDataset,
    name: String,
    rig: Option<StereoRig>,
    map: ImageMap<'a>,
}

impl<'a> MappedDataset<'a> {
    /// `inner` resampled to `width` × `height` with `interpolation`, so VO runs at any
    /// resolution: the intrinsics scale with the image (`StereoRig::scaled_to`), the baseline
    /// not.
    pub fn resized(
        inner: &'a dyn StereoDataset,
        width: u32,
        height: u32,
        interpolation: Interpolation,
    ) -> Self {
        Self {
            inner,
            name: format!("{} at {width}x{height}", inner.name()),
            rig: Some(inner.rig().scaled_to(width, height)),
            map: Box::new(move |_, _, img| {
                resize(img, width, height, interpolation).map_err(|e| DatasetError::Invalid {
                    path: std::path::PathBuf::from(inner.name()),
                    message: format!("resize: {e}"),
                })
            }),
        }
    }

    /// `inner` degraded as it is read (a VO job's `degradation`): both images of a frame with
    /// the same parameters and independent noise streams keyed on `seed` (the trial's), the
    /// frame number, `repeat` and the side, as the per-image jobs are.
    pub fn degraded(
        inner: &'a dyn StereoDataset,
        degradation: &'a vo_config::Degradation,
        seed: u64,
        repeat: u32,
    ) -> Self {
        Self {
            inner,
            name: format!("{} degraded", inner.name()),
            rig: None,
            map: Box::new(move |frame, side, img| {
                degrade::apply(img, degradation, noise_key(seed, frame, repeat, side)).map_err(
                    |e| DatasetError::Invalid {
                        path: std::path::PathBuf::from(inner.name()),
                        message: format!("{} at frame {frame}: {e}", degradation.label()),
                    },
                )
            }),
        }
    }
}

impl StereoDataset for MappedDataset<'_> {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn rig(&self) -> &StereoRig {
        self.rig.as_ref().unwrap_or_else(|| self.inner.rig())
    }
    fn len(&self) -> usize {
        self.inner.len()
    }
    fn frame_number(&self, i: usize) -> usize {
        self.inner.frame_number(i)
    }
    fn timestamp(&self, i: usize) -> f64 {
        self.inner.timestamp(i)
    }
    fn load(&self, i: usize) -> Result<StereoFrame, DatasetError> {
        let mut f = self.inner.load(i)?;
        let frame = self.inner.frame_number(i);
        f.left = (self.map)(frame, Side::Left, &f.left)?;
        f.right = (self.map)(frame, Side::Right, &f.right)?;
        Ok(f)
    }
    fn ground_truth(&self) -> Option<&[Pose]> {
        self.inner.ground_truth()
    }
    fn notes(&self) -> &[String] {
        self.inner.notes()
    }
}

/// Frames `[start, start + frames)` of a dataset as a dataset of their own, for a VO job on one
/// window of a range.
pub struct WindowedDataset<'a> {
    inner: &'a dyn StereoDataset,
    start: usize,
    frames: usize,
}

impl<'a> WindowedDataset<'a> {
    /// The window of `inner`, clamped to its length.
    pub fn new(inner: &'a dyn StereoDataset, start: usize, frames: usize) -> Self {
        let start = start.min(inner.len());
        let frames = frames.min(inner.len() - start);
        Self {
            inner,
            start,
            frames,
        }
    }
}

/// A first ground-truth pose this close to the identity (metres, radians) is taken as it is:
/// KITTI's frame 0 is the identity to 1e-10, and runs from it keep their numbers bit for bit.
const IDENTITY_TOLERANCE: f64 = 1e-6;

/// `poses` expressed in the frame of the first: the odometry's estimate starts at the identity,
/// and the end-point error and the paper's drift compare it unaligned with a ground truth that
/// must too ([`vo_metrics::RunAccuracy`]). A range or window starting after a sequence's frame
/// 0 does not.
fn from_first_pose(poses: &[Pose]) -> Vec<Pose> {
    match poses.first() {
        Some(first)
            if first.translation.vector.norm() > IDENTITY_TOLERANCE
                || first.rotation.angle() > IDENTITY_TOLERANCE =>
        {
            let origin = first.inverse();
            poses.iter().map(|p| origin * p).collect()
        }
        _ => poses.to_vec(),
    }
}

impl StereoDataset for WindowedDataset<'_> {
    fn name(&self) -> String {
        format!(
            "{} frames {}–{}",
            self.inner.name(),
            self.frame_number(0),
            self.frame_number(self.frames.saturating_sub(1))
        )
    }
    fn rig(&self) -> &StereoRig {
        self.inner.rig()
    }
    fn len(&self) -> usize {
        self.frames
    }
    fn frame_number(&self, i: usize) -> usize {
        self.inner.frame_number(self.start + i)
    }
    fn timestamp(&self, i: usize) -> f64 {
        self.inner.timestamp(self.start + i)
    }
    fn load(&self, i: usize) -> Result<StereoFrame, DatasetError> {
        self.inner.load(self.start + i)
    }
    fn ground_truth(&self) -> Option<&[Pose]> {
        self.inner
            .ground_truth()
            .and_then(|gt| gt.get(self.start..self.start + self.frames))
    }
    fn notes(&self) -> &[String] {
        self.inner.notes()
    }
}

/// The clean native left image's features of one frame × detector × descriptor.
pub struct CleanFeatures {
    /// Keypoints detected.
    pub detected: Vec<Keypoint>,
    /// Keypoints kept by the descriptor.
    pub described: Vec<Keypoint>,
    /// Their descriptors.
    pub descriptors: vo_vision::Descriptors,
}

/// Clean features shared by the jobs of a sweep.
pub type CleanCache =
    std::sync::Mutex<std::collections::HashMap<String, std::sync::Arc<CleanFeatures>>>;

/// The index among `all` of each keypoint of `sub` (same position and size), if every one is
/// found once and `all` has no duplicates.
fn subset_indices(all: &[Keypoint], sub: &[Keypoint]) -> Option<Vec<usize>> {
    let key = |k: &Keypoint| (k.x.to_bits(), k.y.to_bits(), k.size.to_bits());
    let mut index = std::collections::HashMap::with_capacity(all.len());
    for (i, k) in all.iter().enumerate() {
        index.entry(key(k)).or_insert(i);
    }
    let found: Vec<usize> = sub
        .iter()
        .map(|k| index.get(&key(k)).copied())
        .collect::<Option<_>>()?;
    // Duplicate keypoints (BRISK gives some) would collapse: evaluate afresh then.
    let distinct: std::collections::HashSet<usize> = found.iter().copied().collect();
    (distinct.len() == found.len() && index.len() == all.len()).then_some(found)
}

/// The keypoints as the repeatability protocol's regions.
pub fn regions(kps: &[Keypoint]) -> Vec<KeyRegion> {
    kps.iter()
        .map(|k| KeyRegion {
            x: f64::from(k.x),
            y: f64::from(k.y),
            size: f64::from(k.size),
        })
        .collect()
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The job's degradation, from the config's list.
fn degradation_of<'c>(
    config: &'c BenchConfig,
    job: &ImageJob,
) -> Result<&'c vo_config::Degradation, VisionError> {
    config
        .degradations
        .get(job.degradation_index)
        .ok_or(VisionError::DegradationIndex {
            index: job.degradation_index,
        })
}

/// The job's left and right images: resized to its resolution, then degraded.
pub(crate) fn prepare_pair(
    config: &BenchConfig,
    job: &ImageJob,
    frame: &StereoFrame,
) -> Result<(GrayImage, GrayImage), VisionError> {
    let degradation = degradation_of(config, job)?;
    let (w, h) = job.resolution.size_for(frame.left.size());
    let prepare = |img: &GrayImage, side: Side| -> Result<GrayImage, VisionError> {
        let r = resize(img, w, h, config.interpolation)?;
        degrade::apply(
            &r,
            degradation,
            noise_key(config.seed, job.frame, job.repeat, side),
        )
    };
    Ok((
        prepare(&frame.left, Side::Left)?,
        prepare(&frame.right, Side::Right)?,
    ))
}

/// What the timed section of a per-image job computes: detection, description and stereo
/// matching of one stereo pair, with the time of each stage.
pub(crate) struct StereoSection {
    pub kl: Vec<Keypoint>,
    pub kr: Vec<Keypoint>,
    pub dl_kps: Vec<Keypoint>,
    pub dl: vo_vision::Descriptors,
    pub dr_kps: Vec<Keypoint>,
    pub matches: Vec<vo_vision::matching::StereoMatch>,
    pub detect_ms: f64,
    pub describe_ms: f64,
    pub match_ms: f64,
    /// An external detector's own time, both images (ms).
    pub external_detector_ms: Option<f64>,
}

/// The timed section: the same work whether measured in the sweep or alone in a process of
/// its own ([`crate::isolated`]).
pub(crate) fn stereo_section(
    config: &BenchConfig,
    fx: &mut FeatureExtractor,
    left: &GrayImage,
    right: &GrayImage,
) -> Result<StereoSection, VisionError> {
    let t = Instant::now();
    let kl = fx.detect(left)?;
    let kr = fx.detect(right)?;
    let detect_ms = ms(t);
    let external_detector_ms = fx.take_external_detector_ms();
    let t = Instant::now();
    let (dl_kps, dl) = fx.describe(left, &kl)?;
    let (dr_kps, dr) = fx.describe(right, &kr)?;
    let describe_ms = ms(t);
    let t = Instant::now();
    let matches = stereo_match(&dl_kps, &dl, &dr_kps, &dr, &config.stereo.matching);
    let match_ms = ms(t);
    Ok(StereoSection {
        kl,
        kr,
        dl_kps,
        dl,
        dr_kps,
        matches,
        detect_ms,
        describe_ms,
        match_ms,
        external_detector_ms,
    })
}

/// Measures one per-image job on `frame`. `timed` wraps the timed section (a lock for
/// exclusive timing).
pub fn measure_image(
    config: &BenchConfig,
    job: &ImageJob,
    params: &DetectorParams,
    frame: &StereoFrame,
    cache: &CleanCache,
    timed: &dyn Fn(&mut dyn FnMut()),
) -> Result<ImageMeasurement, VisionError> {
    let degradation = degradation_of(config, job)?;
    let native = frame.left.size();
    let (w, h) = job.resolution.size_for(native);
    let (left, right) = prepare_pair(config, job, frame)?;

    let mut fx = FeatureExtractor::new(job.detector, job.descriptor, params)?;
    let mut result: Option<Result<_, VisionError>> = None;
    let mut meter = ResourceMeter::default();
    timed(&mut || {
        crate::sysstat::reset_peak_memory();
        meter = ResourceMeter::start();
        let run = stereo_section(config, &mut fx, &left, &right);
        meter.stop();
        result = Some(run);
    });
    let StereoSection {
        kl,
        kr,
        dl_kps,
        dl,
        dr_kps,
        matches,
        detect_ms,
        describe_ms,
        match_ms,
        external_detector_ms,
    } = result.unwrap_or_else(|| Err(VisionError::TimedSectionDidNotRun))?;

    let tol_y = config.stereo.inlier_row_tolerance_px as f32;
    let tol_d = config.stereo.inlier_disparity_tolerance_px as f32;
    let stereo_inliers = matches
        .iter()
        .filter(|m| {
            let (a, b) = (&dl_kps[m.left], &dr_kps[m.right]);
            let d = a.x - b.x;
            (a.y - b.y).abs() <= tol_y
                && refine_disparity(&left, &right, a.x, a.y, d)
                    .is_some_and(|r| (r - d).abs() <= tol_d)
        })
        .count();
    let n_m = matches.len();
    let ratio = |d: usize| if d == 0 { 0.0 } else { n_m as f64 / d as f64 };

    // Repeatability: clean native left image → degraded (resized) left image. The clean
    // features are the same for every degradation and resolution: computed once per frame.
    let clean_key = format!(
        "{}/{}/{}/{}/{}",
        job.dataset,
        job.frame,
        job.detector,
        job.descriptor,
        serde_json::to_string(params).unwrap_or_default()
    );
    let cached = cache
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .get(&clean_key)
        .cloned();
    let clean = match cached {
        Some(c) => c,
        None => {
            let detected = fx.detect(&frame.left)?;
            let (described, descriptors) = fx.describe(&frame.left, &detected)?;
            let c = std::sync::Arc::new(CleanFeatures {
                detected,
                described,
                descriptors,
            });
            cache
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .insert(clean_key, c.clone());
            c
        }
    };
    let (c_detected, c_kps, c_desc) = (&clean.detected, &clean.described, &clean.descriptors);
    let scale = Scale {
        sx: f64::from(w) / f64::from(native.0),
        sy: f64::from(h) / f64::from(native.1),
    };
    let map: Box<dyn PointMap> = match degradation {
        vo_config::Degradation::Barrel(p) => {
            Box::new(Then(scale, BarrelModel::new(w, h, p.k1, p.k2)))
        }
        _ if (w, h) == native => Box::new(Identity),
        _ => Box::new(scale),
    };
    let rep = evaluate_with_grid(
        &regions(c_detected),
        native,
        &regions(&kl),
        (w, h),
        map.as_ref(),
        FAST_GRID_SAMPLES,
    );
    // The described keypoints are a subset of the detected ones (the descriptor drops some
    // near the border): restrict the evaluation rather than redo it.
    let rep_desc = match (
        subset_indices(c_detected, c_kps),
        subset_indices(&kl, &dl_kps),
    ) {
        (Some(s1), Some(s2)) => rep.restrict(&s1, &s2),
        _ => evaluate_with_grid(
            &regions(c_kps),
            native,
            &regions(&dl_kps),
            (w, h),
            map.as_ref(),
            FAST_GRID_SAMPLES,
        ),
    };
    let (ms_score, correct, _) =
        matching_score(&rep_desc, |i, j| descriptor_distance(c_desc, i, &dl, j));

    Ok(ImageMeasurement {
        width: w,
        height: h,
        keypoints_left: kl.len(),
        keypoints_right: kr.len(),
        detect_ms,
        describe_ms,
        match_ms,
        external_detector_ms,
        described_left: dl_kps.len(),
        described_right: dr_kps.len(),
        stereo_matches: n_m,
        matched_ratio_detected_left: ratio(kl.len()),
        matched_ratio_detected_right: ratio(kr.len()),
        matched_ratio_min: ratio(kl.len().min(kr.len())),
        stereo_inliers,
        stereo_outliers: n_m - stereo_inliers,
        precision: if n_m == 0 {
            0.0
        } else {
            stereo_inliers as f64 / n_m as f64
        },
        repeatability: rep.repeatability,
        correspondences: rep.correspondences,
        matching_score: ms_score,
        correct_matches: correct,
        cpu_percent: meter.cpu_percent(),
        peak_memory_mb: crate::sysstat::peak_memory_mb(),
        isolated_memory: None,
    })
}

/// Where a VO job keeps its checkpoint, and how often it writes it.
#[derive(Debug, Clone)]
pub struct VoCheckpointing {
    /// The checkpoint file.
    pub path: PathBuf,
    /// Frames between checkpoints.
    pub every: usize,
}

/// What names a VO job's images for the extraction cache ([`vo_vision::odometry::SharedExtraction`]):
/// the job without what does not change its images — its trial (which changes only what
/// follows extraction, unless the degradation is random), its window (a window's frames are the range's), its detector and
/// descriptor (the cache keys extractions by those itself) — with the dataset read and the
/// resampling filter. Every other field of the job counts, so one added later that changes the
/// images keeps their entries apart. Two jobs with the same source read the same images under
/// the same frame numbers.
pub(crate) fn extraction_source(config: &BenchConfig, job: &VoJob, dataset: &str) -> String {
    let images = VoJob {
        // Random degradations draw their noise from the trial's seed: each trial its images.
        trial: if job.degradation.as_ref().is_some_and(|d| d.is_random()) {
            job.trial
        } else {
            0
        },
        window: None,
        detector: vo_config::DetectorKind::Orb,
        descriptor: vo_config::DescriptorKind::Orb,
        // A grid's setting changes the parameters, which the fingerprint holds, not the images.
        setting: None,
        // The back-end changes nothing of a frame's extraction.
        backend: vo_config::Backend::None,
        ..job.clone()
    };
    format!(
        "{}\n{dataset}\n{:?}",
        serde_json::to_string(&images).unwrap_or_else(|_| format!("{images:?}")),
        config.interpolation
    )
}

/// The odometry a VO job runs: the job's detector, descriptor and parameters, its trial's
/// RANSAC seed, defaults otherwise.
fn vo_odometry_config(job: &VoJob, params: &DetectorParams) -> OdometryConfig {
    let mut odo = OdometryConfig {
        detector: job.detector,
        descriptor: Some(job.descriptor),
        detector_params: params.clone(),
        backend: job.backend.clone(),
        ..OdometryConfig::default()
    };
    odo.pnp.seed = vo_config::trial_seed(vo_config::DEFAULT_PNP_SEED, job.trial);
    odo
}

/// What a VO job's frames are extracted from and with: its images' source and the extraction
/// fingerprint of its odometry. Two jobs whose keys are equal compute the same extraction of
/// every frame both run, so the sweep keeps a cache only when two such jobs share a frame.
pub(crate) fn extraction_key(
    config: &BenchConfig,
    job: &VoJob,
    params: &DetectorParams,
    dataset: &str,
) -> String {
    format!(
        "{}
{}",
        extraction_source(config, job, dataset),
        vo_vision::odometry::extraction_fingerprint(&vo_odometry_config(job, params))
    )
}

/// A VO run that writes a checkpoint every `c.every` frames and, when `c.path` holds one of
/// this very run (a task killed and run again), continues from it; the result is the
/// uninterrupted run's. A checkpoint of another run (or unreadable) is ignored: it is only a
/// shortcut.
fn run_checkpointed(
    ds: &dyn StereoDataset,
    odo: &OdometryConfig,
    c: &VoCheckpointing,
    shared: Option<&SharedExtraction>,
) -> Result<vo_vision::runner::RunOutput, VisionError> {
    let resume = std::fs::read_to_string(&c.path)
        .ok()
        .and_then(|t| serde_json::from_str::<vo_vision::runner::RunCheckpoint>(&t).ok())
        .filter(|cp| cp.mismatch(ds, odo).is_none());
    vo_vision::runner::run_sequence_shared(ds, odo, resume, c.every, shared, |cp| cp.save(&c.path))
}

/// Runs the odometry over `dataset` at the job's resolution; with `cache`, the frames'
/// extractions are shared with the other jobs of the same images (the record is the same,
/// timings aside).
#[allow(clippy::too_many_arguments)]
pub fn measure_vo(
    config: &BenchConfig,
    job: &VoJob,
    params: &DetectorParams,
    dataset: &dyn StereoDataset,
    timed: &dyn Fn(&mut dyn FnMut()),
    checkpoint: Option<&VoCheckpointing>,
    cache: Option<&Arc<ExtractionCache>>,
) -> Result<VoMeasurement, VisionError> {
    let shared = cache.map(|cache| SharedExtraction {
        cache: cache.clone(),
        source: extraction_source(config, job, &dataset.name()),
    });
    let windowed = job
        .window
        .map(|w| WindowedDataset::new(dataset, w.start, w.frames));
    let dataset: &dyn StereoDataset = match &windowed {
        Some(w) => w,
        None => dataset,
    };
    let rig = dataset.rig();
    let (w, h) = job.resolution.size_for((rig.width, rig.height));
    let resized = MappedDataset::resized(dataset, w, h, config.interpolation);
    let ds: &dyn StereoDataset = if (w, h) == (rig.width, rig.height) {
        dataset
    } else {
        &resized
    };
    // Degraded at the run's size, as the per-image jobs are; the noise follows the trial.
    let noise_seed = vo_config::trial_seed(config.seed, job.trial);
    let degraded = job
        .degradation
        .as_ref()
        .map(|degradation| MappedDataset::degraded(ds, degradation, noise_seed, job.repeat));
    let ds: &dyn StereoDataset = match &degraded {
        Some(d) => d,
        None => ds,
    };
    let odo = vo_odometry_config(job, params);
    let mut out = None;
    let mut meter = ResourceMeter::default();
    timed(&mut || {
        crate::sysstat::reset_peak_memory();
        meter = ResourceMeter::start();
        out = Some(match checkpoint {
            None => {
                vo_vision::runner::run_sequence_shared(ds, &odo, None, 0, shared.as_ref(), |_| {
                    Ok(())
                })
            }
            Some(c) => run_checkpointed(ds, &odo, c, shared.as_ref()),
        });
        meter.stop();
    });
    let output = out.unwrap_or_else(|| Err(VisionError::TimedSectionDidNotRun))?;
    let summary = vo_vision::runner::RunSummary::from_records(&output.records);
    let ground_truth = dataset.ground_truth().map(from_first_pose);
    let series = match &ground_truth {
        Some(gt) if gt.len() == output.poses_cam0.len() => {
            VoSeries::compute(gt, &output.poses_cam0).ok()
        }
        _ => None,
    };
    let accuracy = match &ground_truth {
        Some(gt) if gt.len() == output.poses_cam0.len() => {
            vo_metrics::RunAccuracy::compute(gt, &output.poses_cam0)
                .ok()
                .map(|a| VoAccuracy {
                    rpe_translation_mean_m: a.rpe_translation_mean_m,
                    rpe_rotation_mean_deg: a.rpe_rotation_mean_deg,
                    end_point_error_percent: a.end_point_error_percent,
                    ape_se3_rmse_m: a.ape_se3_rmse_m,
                    kitti_t_rel_percent: a.kitti.t_rel_percent(),
                    kitti_r_rel_deg_per_100m: a.kitti.r_rel_deg_per_100m(),
                    final_drift_m: a.final_drift_m,
                    gt_path_length_m: a.gt_path_length_m,
                })
        }
        _ => None,
    };
    Ok(VoMeasurement {
        width: w,
        height: h,
        frames: summary.frames,
        lost_frames: summary.lost_frames,
        mean_keypoints_left: summary.mean_keypoints_left,
        mean_stereo_matches: summary.mean_stereo_matches,
        mean_pnp_inliers: summary.mean_pnp_inliers,
        accuracy,
        median_frame_ms: summary.median_frame_ms,
        cpu_percent: meter.cpu_percent(),
        peak_memory_mb: crate::sysstat::peak_memory_mb(),
        frame_timings: output.records.iter().map(|r| r.timings).collect(),
        series,
        seeds: Some(match job.degradation.as_ref().filter(|d| d.is_random()) {
            Some(_) => RunSeeds::new(odo.pnp.seed).with_degradation_noise(noise_seed),
            None => RunSeeds::new(odo.pnp.seed),
        }),
    })
}
