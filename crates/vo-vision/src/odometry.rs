//! The stereo odometry, frame by frame (Budzan et al., Sensors 2025, Section 2.1).

use std::time::Instant;

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};
use vo_config::{OdometryConfig, OffsetLearningParams};
use vo_dataset::{GrayImage, StereoFrame};
use vo_geometry::{Pose, StereoRig};

use crate::klt::refine_matches;
use crate::matching::{radius_match, stereo_match, KeypointGrid, RadiusMatch};
use crate::pnp::{refine_lm, solve_pnp_ransac};
use crate::refine::{
    refine_two_frame_with, residuals, DisparityOffsetPrior, StereoObservation, TwoFrameObservation,
    TwoFrameOptions,
};
use crate::subpixel::match_disparity;
use crate::{Descriptors, FeatureExtractor, Keypoint, VisionError};

/// Wall time of each stage of one frame, milliseconds, from a monotonic clock.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Reading and decoding the frame's images.
    pub load_ms: f64,
    /// Detection in both images; for detectors with their native descriptor (one OpenCV
    /// `detectAndCompute` call per image) description is included here and `describe_ms` is 0.
    pub detect_ms: f64,
    /// Description in both images, for a descriptor other than the detector's own.
    pub describe_ms: f64,
    /// Matching the left image's features in the right image and triangulating them.
    pub stereo_match_ms: f64,
    /// Matching in time and the KLT refinement of the matches, over every search of the frame.
    pub temporal_match_ms: f64,
    /// Motion estimation (PnP RANSAC, the pose refinement, the plausibility check), over every
    /// search of the frame.
    pub pnp_ms: f64,
    /// Everything after loading, bookkeeping included.
    pub total_ms: f64,
}

/// Whether the frame was tracked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum FrameStatus {
    /// The first frame: the origin of the trajectory.
    Initial,
    /// Tracked: the pose was estimated from the frame's matches.
    Ok,
    /// Tracking failed; the pose came from `fallback` and tracking restarts.
    Lost {
        /// What kind of failure, for counting in the run's summary.
        cause: LossCause,
        /// The failure in words (file names, counts).
        reason: String,
        /// The motion the pose was carried on with: `constant_velocity` (the last tracked
        /// motion) or `identity`.
        fallback: String,
    },
}

/// Why a frame was lost: the categories a run's summary counts frames by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossCause {
    /// An image file of the frame does not exist.
    MissingImage,
    /// An image file has 0 bytes.
    EmptyImage,
    /// An image file is not a readable PNG (truncated, corrupt, not a PNG).
    CorruptImage,
    /// The frame's images are not the sequence's size (or left and right differ).
    WrongImageSize,
    /// Any other failure to read the frame.
    UnreadableImage,
    /// An image has one value in every pixel (all black, saturated, a blank frame).
    UniformImage,
    /// The left image is the previous frame's again (no motion can be seen).
    RepeatedImage,
    /// No earlier frame has features to track from.
    NoReference,
    /// Too few temporal matches to estimate the motion.
    TooFewMatches,
    /// PnP found no motion, or one supported by too few inliers.
    TooFewInliers,
    /// The estimated motion is not finite or implausibly large.
    ImplausibleMotion,
    /// OpenCV failed (feature extraction, PnP or refinement).
    #[serde(rename = "opencv_error")]
    OpenCvError,
}

impl LossCause {
    /// The cause of a frame that could not be loaded.
    pub fn of_load_error(error: &vo_dataset::DatasetError) -> Self {
        use vo_dataset::DatasetError as E;
        match error {
            E::MissingImage { .. } | E::MissingRightImage { .. } => Self::MissingImage,
            E::Io { error, .. } if error.kind() == std::io::ErrorKind::NotFound => {
                Self::MissingImage
            }
            E::EmptyImage { .. } => Self::EmptyImage,
            E::Image { .. } => Self::CorruptImage,
            E::SizeMismatch { .. } | E::FrameSizeChanged { .. } => Self::WrongImageSize,
            _ => Self::UnreadableImage,
        }
    }

    /// The name used in records and summaries (`missing_image`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::MissingImage => "missing_image",
            Self::EmptyImage => "empty_image",
            Self::CorruptImage => "corrupt_image",
            Self::WrongImageSize => "wrong_image_size",
            Self::UnreadableImage => "unreadable_image",
            Self::UniformImage => "uniform_image",
            Self::RepeatedImage => "repeated_image",
            Self::NoReference => "no_reference",
            Self::TooFewMatches => "too_few_matches",
            Self::TooFewInliers => "too_few_inliers",
            Self::ImplausibleMotion => "implausible_motion",
            Self::OpenCvError => "opencv_error",
        }
    }

    /// Whether the frame's images could not be read (as opposed to read but not tracked).
    pub fn is_unreadable(self) -> bool {
        matches!(
            self,
            Self::MissingImage
                | Self::EmptyImage
                | Self::CorruptImage
                | Self::WrongImageSize
                | Self::UnreadableImage
        )
    }
}

/// A lost frame's cause and reason, as tracking reports it.
type Loss = (LossCause, String);

impl FrameStatus {
    /// Whether tracking failed in this frame.
    pub fn is_lost(&self) -> bool {
        matches!(self, Self::Lost { .. })
    }

    /// Whether this frame's images could not be read (a lost frame that did no work).
    pub fn is_unreadable(&self) -> bool {
        matches!(self, Self::Lost { cause, .. } if cause.is_unreadable())
    }
}

/// What happened in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The frame's number in its sequence.
    pub frame: usize,
    /// The frame's time (s).
    pub timestamp: f64,
    /// Keypoints detected in the left image.
    pub keypoints_left: usize,
    /// Keypoints detected in the right image.
    pub keypoints_right: usize,
    /// Stereo matches (after the ratio test, left–right check and sub-pixel refinement).
    pub stereo_matches: usize,
    /// `stereo_matches / keypoints_left`.
    pub stereo_match_ratio: f64,
    /// Stereo features kept (after bucketing) as the next frame's reference.
    pub reference_features: usize,
    /// Matches between the reference frame's features and this frame's, in the search whose
    /// motion was taken.
    pub temporal_matches: usize,
    /// Temporal matches that support the estimated motion.
    pub pnp_inliers: usize,
    /// Temporal matches that do not (`temporal_matches - pnp_inliers`).
    pub pnp_outliers: usize,
    /// The learnt disparity offset this frame's depths were corrected by (px, beyond the
    /// configured `stereo.disparity_offset_px`).
    pub disparity_offset_px: f64,
    /// Whether the frame was tracked, and if not, why.
    #[serde(flatten)]
    pub status: FrameStatus,
    /// Wall time of each stage (ms).
    pub timings: StageTimings,
}

/// The disparity offset learnt along the sequence: the information-weighted mean of the
/// frames' estimates and a prior at the configured value, older frames fading out
/// (`stereo.offset_learning`). The frames' information is at the noise their residuals show,
/// so a few frames outweigh the prior; during the warm-up (`warmup_frames`) the pose is
/// adjusted jointly with δ under the running estimate (warm start), so the first motions
/// already use the offset their own pairs show rather than the prior's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct OffsetEstimate {
    enabled: bool,
    weighted_sum: f64,
    information: f64,
    /// Frames whose estimate has been taken in (a checkpoint from before counts as warm).
    #[serde(default = "warm_checkpoint_frames")]
    frames_learnt: usize,
}

/// A checkpoint written before the warm start existed continues without one, whatever the
/// configured warm-up.
fn warm_checkpoint_frames() -> usize {
    usize::MAX
}

impl OffsetEstimate {
    fn new(params: &vo_config::StereoMatchParams) -> Self {
        Self {
            enabled: params.estimate_disparity_offset,
            weighted_sum: 0.0,
            information: prior_information(&params.offset_learning),
            frames_learnt: 0,
        }
    }

    /// The offset to add to measured disparities, beyond the configured one (px).
    fn value(&self) -> f64 {
        if self.enabled {
            self.weighted_sum / self.information
        } else {
            0.0
        }
    }

    /// The prior δ is held to while a pose is estimated: during the warm-up the running
    /// estimate with its own σ (δ adjusted with the motion), then a (practically) fixed value.
    fn held(&self, learning: &OffsetLearningParams) -> Option<DisparityOffsetPrior> {
        self.enabled.then(|| DisparityOffsetPrior {
            mean_px: self.value(),
            sigma_px: if self.frames_learnt < learning.warmup_frames {
                self.information.sqrt().recip()
            } else {
                learning.held_sigma_px
            },
        })
    }

    fn prior(&self, learning: &OffsetLearningParams) -> Option<DisparityOffsetPrior> {
        self.enabled.then(|| DisparityOffsetPrior {
            mean_px: self.value(),
            sigma_px: learning.frame_sigma_px,
        })
    }

    fn add(&mut self, offset: f64, information: f64, learning: &OffsetLearningParams) {
        if !(offset.is_finite() && information.is_finite() && information > 0.0) {
            return;
        }
        let prior_information = prior_information(learning);
        // Decay the data's share, never the prior's.
        let data = (self.information - prior_information) * learning.forgetting;
        self.weighted_sum = self.weighted_sum * learning.forgetting + offset * information;
        self.information = prior_information + data + information;
        self.frames_learnt = self.frames_learnt.saturating_add(1);
    }
}

/// The information (1/px²) of the prior on the learnt offset.
fn prior_information(learning: &OffsetLearningParams) -> f64 {
    1.0 / (learning.prior_sigma_px * learning.prior_sigma_px)
}

impl FrameRecord {
    /// A record with no features counted yet.
    pub fn empty(frame: usize, timestamp: f64, status: FrameStatus) -> Self {
        Self {
            frame,
            timestamp,
            keypoints_left: 0,
            keypoints_right: 0,
            stereo_matches: 0,
            stereo_match_ratio: 0.0,
            reference_features: 0,
            temporal_matches: 0,
            pnp_inliers: 0,
            pnp_outliers: 0,
            disparity_offset_px: 0.0,
            status,
            timings: StageTimings::default(),
        }
    }
}

/// The previous frame's triangulated features: where tracking continues from.
struct Reference {
    frame: usize,
    /// World pose of the reference left camera.
    pose: Pose,
    points: Vec<Point3<f64>>,
    /// Left pixel and right column of each point in the reference pair.
    observations: Vec<(Point2<f64>, f64)>,
    descriptors: Descriptors,
    /// The reference left image, for sub-pixel refinement of the matches (KLT).
    image: GrayImage,
}

/// Features of the current frame.
struct StereoFeatures {
    left: Vec<Keypoint>,
    left_desc: Descriptors,
    keypoints_right: usize,
    /// For each left keypoint: its right-image column, where stereo-matched.
    right_x: Vec<Option<f64>>,
    /// Indices (into `left`) of the stereo features kept as the next reference.
    kept: Vec<usize>,
    points: Vec<Point3<f64>>,
    stereo_matches: usize,
}

/// The stereo part of a frame's features (see [`StereoFeatures`]).
struct StereoMatches {
    right_x: Vec<Option<f64>>,
    kept: Vec<usize>,
    points: Vec<Point3<f64>>,
    stereo_matches: usize,
}

/// A temporal search done ahead of tracking (beside stereo matching, with two-thread
/// extraction): its radius, matches, refined current positions and wall time (ms).
struct TemporalSearch {
    radius: f64,
    matches: Vec<RadiusMatch>,
    refined: Vec<Point2<f64>>,
    ms: f64,
}

/// A frame's features with the temporal search done ahead of tracking, if any.
struct Extraction {
    features: StereoFeatures,
    prefetched: Option<TemporalSearch>,
}

/// PnP's support of a motion: the counts a frame's record reports (also for a motion rejected
/// after PnP).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Support {
    inliers: usize,
    outliers: usize,
}

impl Support {
    fn of(inliers: usize, matches: usize) -> Self {
        Self {
            inliers,
            outliers: matches - inliers,
        }
    }
}

/// One frame's estimate of the disparity offset (px) and its information, for the running one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OffsetObservation {
    offset_px: f64,
    information: f64,
}

/// A motion estimated from the temporal matches.
struct MotionEstimate {
    t_cur_ref: Pose,
    support: Support,
    /// Indices (into the matches) of the inliers the pose was last refined on.
    inliers: Vec<usize>,
    /// What the frame teaches the running disparity offset, when it is learnt.
    offset_update: Option<OffsetObservation>,
}

/// Why no motion was estimated, with the support PnP found before it was rejected.
struct MotionFailure {
    loss: Loss,
    support: Support,
}

impl MotionFailure {
    /// A failure before PnP found any support.
    fn unsupported(loss: Loss) -> Self {
        Self {
            loss,
            support: Support::default(),
        }
    }
}

/// One temporal search and the motion estimated from its matches.
struct Attempt {
    matches: Vec<RadiusMatch>,
    motion: Result<MotionEstimate, MotionFailure>,
}

impl Attempt {
    fn support(&self) -> Support {
        match &self.motion {
            Ok(m) => m.support,
            Err(f) => f.support,
        }
    }
}

/// What tracking the reference gave: the reference's pose and frame, and the attempt kept.
struct Tracking {
    reference_pose: Pose,
    reference_frame: usize,
    attempt: Attempt,
}

/// What became of a left-image keypoint in its frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KeypointState {
    /// Detected, matched neither in stereo nor in time.
    Unmatched,
    /// Stereo-matched and triangulated, not matched to the reference: a new point.
    StereoMatched,
    /// Matched to the reference and supporting the estimated motion.
    TemporalInlier,
    /// Matched to the reference but rejected by PnP or the refinement (or the frame was lost).
    TemporalOutlier,
}

/// What a viewer draws of one frame, filled by [`StereoOdometry::process_viewed`] only when
/// asked for (reused from frame to frame).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameView {
    /// Each left-image keypoint (pixel) with its state; empty when the frame had no features.
    pub keypoints: Vec<(Point2<f64>, KeypointState)>,
    /// The features kept as the next reference, triangulated, in the left camera's frame (m).
    pub points_camera: Vec<Point3<f64>>,
    /// The world pose of the left camera the frame was given.
    pub pose: Pose,
}

/// Everything [`StereoOdometry`] carries from one frame to the next except the reference image,
/// which is re-read from the dataset (its frame number is here). Serialised exactly (shortest
/// round-trip floats; float descriptors as bits), a restored odometry continues bit for bit as
/// the original would have.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OdometryCheckpoint {
    reference: Option<ReferenceCheckpoint>,
    velocity: Option<Pose>,
    last_tracked: bool,
    disparity_offset: OffsetEstimate,
    last_frame: Option<usize>,
    last_image_hash: Option<u64>,
    pose: Pose,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ReferenceCheckpoint {
    frame: usize,
    pose: Pose,
    points: Vec<Point3<f64>>,
    /// Left pixel and right column (`None` for NaN, which JSON cannot hold).
    observations: Vec<(Point2<f64>, Option<f64>)>,
    descriptors: DescriptorsCheckpoint,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum DescriptorsCheckpoint {
    Binary {
        data: Vec<u8>,
        bytes_per_row: usize,
    },
    /// `f32::to_bits` of each value: exact without relying on decimal round trips of f32.
    Float {
        bits: Vec<u32>,
        dims: usize,
    },
}

impl OdometryCheckpoint {
    /// The frame number whose left image the restored odometry needs (its tracking reference).
    pub fn reference_frame(&self) -> Option<usize> {
        self.reference.as_ref().map(|r| r.frame)
    }
}

/// Stereo visual odometry: feed frames in order, get the left camera's world pose for each.
pub struct StereoOdometry {
    config: OdometryConfig,
    rig: StereoRig,
    extractor: FeatureExtractor,
    /// The right image's own extractor when the two images are processed in parallel
    /// (`parallel_extraction`): an OpenCV detector object is not shared between threads.
    right_extractor: Option<FeatureExtractor>,
    reference: Option<Reference>,
    /// `T_cur_prev` of the last tracked frame pair: the constant-velocity prior.
    velocity: Option<Pose>,
    /// Whether the last frame was tracked: after a loss the prior is stale (it did not see the
    /// motion that lost the track), so the next frame searches the wide window.
    last_tracked: bool,
    /// The disparity offset learnt from the sequence so far.
    disparity_offset: OffsetEstimate,
    last_frame: Option<usize>,
    last_image_hash: Option<u64>,
    pose: Pose,
}

impl StereoOdometry {
    /// An odometry for `rig` (rectified) with `config`, at the origin with no reference yet;
    /// fails when the configured detector or descriptor cannot be created.
    pub fn new(config: OdometryConfig, rig: StereoRig) -> Result<Self, VisionError> {
        let extractor = FeatureExtractor::new(
            config.detector,
            config.descriptor(),
            &config.detector_params,
        )?;
        let right_extractor = if config.parallel_extraction {
            Some(FeatureExtractor::new(
                config.detector,
                config.descriptor(),
                &config.detector_params,
            )?)
        } else {
            None
        };
        let disparity_offset = OffsetEstimate::new(&config.stereo);
        Ok(Self {
            config,
            rig,
            extractor,
            right_extractor,
            reference: None,
            velocity: None,
            last_tracked: false,
            disparity_offset,
            last_frame: None,
            last_image_hash: None,
            pose: Pose::identity(),
        })
    }

    /// The configuration the odometry runs with.
    pub fn config(&self) -> &OdometryConfig {
        &self.config
    }

    /// The state carried between frames, to continue later with [`StereoOdometry::restore`].
    pub fn checkpoint(&self) -> OdometryCheckpoint {
        OdometryCheckpoint {
            reference: self.reference.as_ref().map(|r| ReferenceCheckpoint {
                frame: r.frame,
                pose: r.pose,
                points: r.points.clone(),
                observations: r
                    .observations
                    .iter()
                    .map(|&(px, x)| (px, (!x.is_nan()).then_some(x)))
                    .collect(),
                descriptors: match &r.descriptors {
                    Descriptors::Binary {
                        data,
                        bytes_per_row,
                    } => DescriptorsCheckpoint::Binary {
                        data: data.clone(),
                        bytes_per_row: *bytes_per_row,
                    },
                    Descriptors::Float { data, dims } => DescriptorsCheckpoint::Float {
                        bits: data.iter().map(|v| v.to_bits()).collect(),
                        dims: *dims,
                    },
                },
            }),
            velocity: self.velocity,
            last_tracked: self.last_tracked,
            disparity_offset: self.disparity_offset,
            last_frame: self.last_frame,
            last_image_hash: self.last_image_hash,
            pose: self.pose,
        }
    }

    /// An odometry in the state `checkpoint` recorded; `reference_image` is the left image of
    /// `checkpoint.reference_frame()` (required when that is `Some`).
    pub fn restore(
        config: OdometryConfig,
        rig: StereoRig,
        checkpoint: OdometryCheckpoint,
        reference_image: Option<GrayImage>,
    ) -> Result<Self, VisionError> {
        let mut odometry = Self::new(config, rig)?;
        odometry.reference = match checkpoint.reference {
            None => None,
            Some(r) => {
                let image = reference_image
                    .ok_or(VisionError::CheckpointImageMissing { frame: r.frame })?;
                if r.points.len() != r.observations.len() {
                    return Err(VisionError::CheckpointShape);
                }
                Some(Reference {
                    frame: r.frame,
                    pose: r.pose,
                    points: r.points,
                    observations: r
                        .observations
                        .into_iter()
                        .map(|(px, x)| (px, x.unwrap_or(f64::NAN)))
                        .collect(),
                    descriptors: match r.descriptors {
                        DescriptorsCheckpoint::Binary {
                            data,
                            bytes_per_row,
                        } => Descriptors::Binary {
                            data,
                            bytes_per_row,
                        },
                        DescriptorsCheckpoint::Float { bits, dims } => Descriptors::Float {
                            data: bits.into_iter().map(f32::from_bits).collect(),
                            dims,
                        },
                    },
                    image,
                })
            }
        };
        odometry.velocity = checkpoint.velocity;
        odometry.last_tracked = checkpoint.last_tracked;
        odometry.disparity_offset = checkpoint.disparity_offset;
        odometry.last_frame = checkpoint.last_frame;
        odometry.last_image_hash = checkpoint.last_image_hash;
        odometry.pose = checkpoint.pose;
        Ok(odometry)
    }

    /// The rectified rig the odometry runs on.
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// Processes the next frame: returns the world pose of its left camera (world = the first
    /// frame's left camera) and the frame's record. Never fails on image content: an OpenCV
    /// error is reported as a lost frame.
    pub fn process(&mut self, frame: &StereoFrame) -> (Pose, FrameRecord) {
        self.process_viewed(frame, None)
    }

    /// [`StereoOdometry::process`] that also fills `view` (when given) with what a viewer
    /// draws of the frame; without one nothing is copied for it. The pose and record do not
    /// depend on `view`.
    pub fn process_viewed(
        &mut self,
        frame: &StereoFrame,
        view: Option<&mut FrameView>,
    ) -> (Pose, FrameRecord) {
        let start = Instant::now();
        let mut timings = StageTimings::default();
        let offset_used_px = self.disparity_offset.value();
        let extraction = self.screen_and_extract(frame, &mut timings);
        let first_frame = self.last_frame.is_none();
        let gap = self.advance_to(frame.frame);
        let (features, prefetched) = match extraction {
            Ok(e) => (Ok(e.features), e.prefetched),
            Err(loss) => (Err(loss), None),
        };
        let tracking = match (&features, &self.reference) {
            (Err(loss), _) => Err(loss.clone()),
            (Ok(_), None) => Ok(None),
            (Ok(f), Some(reference)) => Ok(Some(self.track(
                reference,
                f,
                &frame.left,
                prefetched,
                frame.frame,
                &mut timings,
            ))),
        };
        let status = self.conclude(frame.frame, first_frame, gap, &tracking);
        self.last_tracked = !status.is_lost();
        if let Some(view) = view {
            fill_view(view, &features, &tracking, self.pose);
        }
        let mut record = frame_record(frame, offset_used_px, &features, &tracking, status);
        if let Ok(f) = features {
            self.take_as_reference(frame, f);
        }
        timings.total_ms = ms_since(start);
        record.timings = timings;
        (self.pose, record)
    }

    /// The frame's features, unless its images show nothing to track (uniform, or the previous
    /// frame's again) or extraction fails.
    fn screen_and_extract(
        &mut self,
        frame: &StereoFrame,
        timings: &mut StageTimings,
    ) -> Result<Extraction, Loss> {
        let hash = image_hash(&frame.left);
        let duplicate = self.last_image_hash == Some(hash);
        self.last_image_hash = Some(hash);
        let uniform = uniform_value(&frame.left)
            .map(|v| ("left", v))
            .or_else(|| uniform_value(&frame.right).map(|v| ("right", v)));
        if let Some((side, value)) = uniform {
            return Err((
                LossCause::UniformImage,
                format!("the {side} image is uniform (every pixel {value})"),
            ));
        }
        if duplicate {
            return Err((
                LossCause::RepeatedImage,
                "the left image repeats the previous frame's".to_string(),
            ));
        }
        self.extract(frame, timings).map_err(|e| {
            (
                LossCause::OpenCvError,
                format!("feature extraction failed: {e}"),
            )
        })
    }

    /// Moves the trajectory on by the frame's outcome (the tracked motion, or the motion prior
    /// over a loss) and learns from a tracked one; returns the frame's status.
    fn conclude(
        &mut self,
        frame: usize,
        first_frame: bool,
        gap: usize,
        tracking: &Result<Option<Tracking>, Loss>,
    ) -> FrameStatus {
        let loss = match tracking {
            // No reference yet: this frame is the origin (or tracking restarts here).
            Ok(None) if first_frame => return FrameStatus::Initial,
            Ok(None) => (
                LossCause::NoReference,
                "no reference features to track from".to_string(),
            ),
            Ok(Some(t)) => match &t.attempt.motion {
                Ok(motion) => {
                    if let Some(o) = motion.offset_update {
                        self.disparity_offset.add(
                            o.offset_px,
                            o.information,
                            &self.config.stereo.offset_learning,
                        );
                    }
                    self.pose = t.reference_pose * motion.t_cur_ref.inverse();
                    let frames = frame.saturating_sub(t.reference_frame).max(1);
                    self.velocity = Some(if frames == 1 {
                        motion.t_cur_ref
                    } else {
                        scale_motion(&motion.t_cur_ref, 1.0 / frames as f64)
                    });
                    return FrameStatus::Ok;
                }
                Err(failure) => failure.loss.clone(),
            },
            Err(loss) => loss.clone(),
        };
        let (cause, reason) = loss;
        let status = FrameStatus::Lost {
            cause,
            reason,
            fallback: self.fallback_name().into(),
        };
        self.pose *= self.predicted_motion(gap).inverse();
        status
    }

    /// The frame becomes the reference when it has features to track from; a blank or
    /// repeated frame keeps the older reference so the next frame can still match it.
    fn take_as_reference(&mut self, frame: &StereoFrame, f: StereoFeatures) {
        if f.kept.len() < self.config.pnp.min_inliers {
            return;
        }
        let observations = f
            .kept
            .iter()
            .map(|&i| (keypoint_pixel(&f.left[i]), f.right_x[i].unwrap_or(f64::NAN)))
            .collect();
        self.reference = Some(Reference {
            frame: frame.frame,
            pose: self.pose,
            descriptors: f.left_desc.select(&f.kept),
            points: f.points,
            observations,
            image: frame.left.clone(),
        });
    }

    /// Gives a pose to a frame that could not be read (a missing or corrupt image): the motion
    /// prior carries the trajectory over it, and the record says why.
    pub fn skip_frame(
        &mut self,
        frame: usize,
        timestamp: f64,
        cause: LossCause,
        reason: String,
    ) -> (Pose, FrameRecord) {
        let gap = self.advance_to(frame);
        let fallback = self.fallback_name().to_string();
        self.pose *= self.predicted_motion(gap).inverse();
        self.last_tracked = false;
        let record = FrameRecord::empty(
            frame,
            timestamp,
            FrameStatus::Lost {
                cause,
                reason,
                fallback,
            },
        );
        (self.pose, record)
    }

    /// Moves on to frame number `frame`; returns how many frames it is after the last one.
    fn advance_to(&mut self, frame: usize) -> usize {
        let gap = self
            .last_frame
            .map(|f| frame.saturating_sub(f).max(1))
            .unwrap_or(1);
        self.last_frame = Some(frame);
        gap
    }

    fn fallback_name(&self) -> &'static str {
        if self.velocity.is_some() {
            "constant_velocity"
        } else {
            "identity"
        }
    }

    /// `T_cur_prev` predicted for a frame `gap` frames after the last one.
    fn predicted_motion(&self, gap: usize) -> Pose {
        match self.velocity {
            Some(v) => scale_motion(&v, gap as f64),
            None => Pose::identity(),
        }
    }

    /// Detects and describes both images, then matches them. With two-thread extraction and
    /// a reference to track, stereo matching goes to a second thread while this one does the
    /// first temporal search (which needs the left features only), returned as `prefetched`.
    fn extract(
        &mut self,
        frame: &StereoFrame,
        timings: &mut StageTimings,
    ) -> Result<Extraction, VisionError> {
        let (left, left_desc, right, right_desc) = self.detect_both(frame, timings)?;
        let t = Instant::now();
        // What stereo matching reads of the odometry, which (holding OpenCV objects) cannot be
        // shared with another thread.
        let (config, rig) = (&self.config, &self.rig);
        let learnt_offset_px = self.disparity_offset.value();
        let match_in_stereo = || {
            stereo_matches(
                config,
                rig,
                learnt_offset_px,
                frame,
                &left,
                &left_desc,
                &right,
                &right_desc,
            )
        };
        let mut prefetched = None;
        let stereo = match (&self.right_extractor, &self.reference) {
            (Some(_), Some(reference)) => {
                let (prior, radius) = self.search_window(reference, frame.frame);
                let this = &*self;
                let (stereo, search) = std::thread::scope(|scope| {
                    let stereo = scope.spawn(match_in_stereo);
                    let t = Instant::now();
                    let (matches, refined) = this.match_in_time(
                        reference,
                        &left,
                        &left_desc,
                        &frame.left,
                        &prior,
                        radius,
                    );
                    let search = TemporalSearch {
                        radius,
                        matches,
                        refined,
                        ms: ms_since(t),
                    };
                    (stereo.join(), search)
                });
                prefetched = Some(search);
                stereo.map_err(|_| VisionError::WorkerPanicked {
                    stage: "stereo matching",
                })?
            }
            _ => match_in_stereo(),
        };
        timings.stereo_match_ms = ms_since(t);
        let features = StereoFeatures {
            keypoints_right: right.len(),
            left,
            left_desc,
            right_x: stereo.right_x,
            kept: stereo.kept,
            points: stereo.points,
            stereo_matches: stereo.stereo_matches,
        };
        Ok(Extraction {
            features,
            prefetched,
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
            if let Some(right_extractor) = self.right_extractor.as_mut() {
                // Both images at once; the wall time of the pair is reported as detection.
                let left_extractor = &mut self.extractor;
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
                let l = self.extractor.extract(&frame.left)?;
                let r = self.extractor.extract(&frame.right)?;
                timings.detect_ms = l.detect_ms + r.detect_ms;
                timings.describe_ms = l.describe_ms + r.describe_ms;
                ((l.keypoints, l.descriptors), (r.keypoints, r.descriptors))
            };
        Ok((left, left_desc, right, right_desc))
    }

    /// Matches the reference into the current frame and estimates `T_cur_ref`. The prior can
    /// be wrong without tracking being lost (a turn begins or ends, the road jolts): the window
    /// then holds few true matches, and RANSAC fails or settles on a handful of look-alikes.
    /// Either way, search once more in a window `temporal.retry_radius_factor` times larger
    /// and keep the better-supported motion. Not the wide window at once: with hundreds of
    /// candidates per feature the ratio test passes more look-alikes.
    fn track(
        &self,
        reference: &Reference,
        current: &StereoFeatures,
        frame_left: &GrayImage,
        prefetched: Option<TemporalSearch>,
        frame: usize,
        timings: &mut StageTimings,
    ) -> Tracking {
        let wide = self.config.temporal.search_radius_without_prior_px;
        let (prior, radius) = self.search_window(reference, frame);
        // A search done ahead serves only if it used this window.
        let prefetched = prefetched.filter(|s| s.radius == radius);
        let first = self.attempt(
            reference, current, frame_left, &prior, radius, prefetched, timings,
        );
        let temporal = &self.config.temporal;
        let weak_below = (temporal.weak_tracking_fraction * reference.points.len() as f64) as usize;
        let weak = first.motion.is_err() || first.support().inliers < weak_below;
        let attempt = if weak && radius < wide {
            let retry_radius = (radius * temporal.retry_radius_factor).min(wide);
            let second = self.attempt(
                reference,
                current,
                frame_left,
                &prior,
                retry_radius,
                None,
                timings,
            );
            let better =
                first.motion.is_err() || second.support().inliers > first.support().inliers;
            if second.motion.is_ok() && better {
                second
            } else {
                first
            }
        } else {
            first
        };
        Tracking {
            reference_pose: reference.pose,
            reference_frame: reference.frame,
            attempt,
        }
    }

    /// One temporal search in `radius` px around the reference predicted by `prior` (or the
    /// search done ahead) and the motion estimated from its matches.
    #[allow(clippy::too_many_arguments)]
    fn attempt(
        &self,
        reference: &Reference,
        current: &StereoFeatures,
        frame_left: &GrayImage,
        prior: &Pose,
        radius: f64,
        prefetched: Option<TemporalSearch>,
        timings: &mut StageTimings,
    ) -> Attempt {
        let (matches, refined) = match prefetched {
            Some(search) => {
                timings.temporal_match_ms += search.ms;
                (search.matches, search.refined)
            }
            None => {
                let t = Instant::now();
                let found = self.match_in_time(
                    reference,
                    &current.left,
                    &current.left_desc,
                    frame_left,
                    prior,
                    radius,
                );
                timings.temporal_match_ms += ms_since(t);
                found
            }
        };
        let t = Instant::now();
        let motion = self.estimate_motion(reference, current, &matches, &refined);
        timings.pnp_ms += ms_since(t);
        Attempt { matches, motion }
    }

    /// The motion prior and search radius of the first temporal search of frame `frame`: the
    /// last motion with the tracking window after a tracked frame, the wide window otherwise.
    fn search_window(&self, reference: &Reference, frame: usize) -> (Pose, f64) {
        let frames_since = current_frame_gap(frame, reference.frame);
        let wide = self.config.temporal.search_radius_without_prior_px;
        match self.velocity {
            Some(v) if frames_since == 1 && self.last_tracked => {
                (v, self.config.temporal.search_radius_px)
            }
            Some(v) => (scale_motion(&v, frames_since as f64), wide),
            None => (Pose::identity(), wide),
        }
    }

    /// Matches the reference's features, predicted into the current image by `prior`, within
    /// `radius` px; returns the matches and their (sub-pixel) current positions.
    fn match_in_time(
        &self,
        reference: &Reference,
        left: &[Keypoint],
        left_desc: &Descriptors,
        frame_left: &GrayImage,
        prior: &Pose,
        radius: f64,
    ) -> (Vec<RadiusMatch>, Vec<Point2<f64>>) {
        let predicted: Vec<Option<(f32, f32)>> = reference
            .points
            .iter()
            .map(|p| {
                self.rig
                    .camera
                    .project(&(prior * p))
                    .map(|px| (px.x as f32, px.y as f32))
            })
            .collect();
        let positions: Vec<(f32, f32)> = left.iter().map(|k| (k.x, k.y)).collect();
        let grid = KeypointGrid::new(&positions, self.rig.width, self.rig.height, radius as f32);
        let matches = radius_match(
            &predicted,
            &reference.descriptors,
            left,
            left_desc,
            &grid,
            radius as f32,
            self.config.temporal.ratio,
        );
        if self.config.temporal.subpixel {
            self.refine_temporal(reference, left, &matches, frame_left)
        } else {
            let px = matches
                .iter()
                .map(|m| keypoint_pixel(&left[m.target]))
                .collect();
            (matches, px)
        }
    }

    /// Refines each match's current position with KLT from the reference image; drops matches
    /// KLT rejects.
    fn refine_temporal(
        &self,
        reference: &Reference,
        left: &[Keypoint],
        matches: &[RadiusMatch],
        current_left: &GrayImage,
    ) -> (Vec<RadiusMatch>, Vec<Point2<f64>>) {
        let ref_pts: Vec<Point2<f64>> = matches
            .iter()
            .map(|m| reference.observations[m.query].0)
            .collect();
        let guesses: Vec<Point2<f64>> = matches
            .iter()
            .map(|m| keypoint_pixel(&left[m.target]))
            .collect();
        match refine_matches(
            &reference.image,
            current_left,
            &ref_pts,
            &guesses,
            &self.config.klt,
        ) {
            Ok(refined) => matches
                .iter()
                .zip(refined)
                .filter_map(|(m, r)| r.map(|p| (*m, p)))
                .unzip(),
            // KLT is a refinement: without it the detector positions still serve.
            Err(_) => (matches.to_vec(), guesses),
        }
    }

    /// `T_cur_ref` from temporal matches and their current pixels: RANSAC PnP, then the stereo
    /// (or left-image) refinement, then a plausibility check.
    fn estimate_motion(
        &self,
        reference: &Reference,
        current: &StereoFeatures,
        matches: &[RadiusMatch],
        pixels: &[Point2<f64>],
    ) -> Result<MotionEstimate, MotionFailure> {
        let min_inliers = self.config.pnp.min_inliers;
        if matches.len() < min_inliers {
            return Err(MotionFailure::unsupported((
                LossCause::TooFewMatches,
                format!(
                    "{} temporal matches, fewer than {min_inliers}",
                    matches.len()
                ),
            )));
        }
        let points: Vec<Point3<f64>> = matches.iter().map(|m| reference.points[m.query]).collect();
        let solution = solve_pnp_ransac(&points, pixels, &self.rig.camera, &self.config.pnp, None)
            .map_err(|e| {
                MotionFailure::unsupported((LossCause::OpenCvError, format!("PnP failed: {e}")))
            })?
            .ok_or_else(|| {
                MotionFailure::unsupported((
                    LossCause::TooFewInliers,
                    "PnP RANSAC found no solution".to_string(),
                ))
            })?;
        let support = Support::of(solution.inliers.len(), matches.len());
        if solution.inliers.len() < min_inliers {
            return Err(MotionFailure {
                loss: (
                    LossCause::TooFewInliers,
                    format!(
                        "{} PnP inliers, fewer than {min_inliers}",
                        solution.inliers.len()
                    ),
                ),
                support,
            });
        }
        let estimate = if self.config.pnp.stereo_refinement {
            self.refine_with_stereo(reference, current, matches, pixels, solution)
        } else {
            let pts: Vec<Point3<f64>> = solution.inliers.iter().map(|&i| points[i]).collect();
            let pxs: Vec<Point2<f64>> = solution.inliers.iter().map(|&i| pixels[i]).collect();
            let t_cur_ref = refine_lm(&pts, &pxs, &self.rig.camera, &solution.pose)
                .map_err(|e| MotionFailure {
                    loss: (LossCause::OpenCvError, format!("LM refinement failed: {e}")),
                    support,
                })?
                .unwrap_or(solution.pose);
            MotionEstimate {
                t_cur_ref,
                support,
                inliers: solution.inliers,
                offset_update: None,
            }
        };
        let t = estimate.t_cur_ref.translation.vector.norm();
        if !t.is_finite() || t > self.config.pnp.max_translation_per_frame_m {
            return Err(MotionFailure {
                loss: (
                    LossCause::ImplausibleMotion,
                    format!("implausible motion of {t:.1} m in one frame"),
                ),
                support: estimate.support,
            });
        }
        Ok(estimate)
    }

    /// Refines RANSAC's pose on both images of both frames: a few Gauss–Newton steps on its
    /// inliers, inliers re-selected under that pose (RANSAC chose them on the left image only,
    /// against unrefined points), then the adjustment to convergence on them, which also gives
    /// the frame's estimate of the disparity offset.
    fn refine_with_stereo(
        &self,
        reference: &Reference,
        current: &StereoFeatures,
        matches: &[RadiusMatch],
        pixels: &[Point2<f64>],
        solution: crate::pnp::PnpSolution,
    ) -> MotionEstimate {
        let observations: Vec<TwoFrameObservation> = matches
            .iter()
            .zip(pixels)
            .map(|(m, px)| {
                let (ref_left, ref_right_x) = reference.observations[m.query];
                TwoFrameObservation {
                    point: reference.points[m.query],
                    ref_left,
                    ref_right_x,
                    cur_left: *px,
                    // The right column moves with the KLT correction of the left one.
                    cur_right_x: current.right_x[m.target]
                        .map(|xr| xr + (px.x - f64::from(current.left[m.target].x))),
                }
            })
            .collect();
        let inlier_obs: Vec<TwoFrameObservation> =
            solution.inliers.iter().map(|&i| observations[i]).collect();
        // The pose uses the sequence's offset as it stands (a frame's own estimate is noisier
        // than the running one; during the warm-up δ is adjusted with it under the running
        // estimate); one more Gauss–Newton step with δ free, at the converged pose and points,
        // only teaches the running estimate.
        let held = self
            .disparity_offset
            .held(&self.config.stereo.offset_learning);
        let refinement = &self.config.refinement;
        let first = refine_two_frame_with(
            &solution.pose,
            &inlier_obs,
            &self.rig,
            &TwoFrameOptions {
                offset_prior: held,
                max_iterations: refinement.reselection_iterations,
                learn_offset: None,
                scale_by_residuals: true,
                huber_threshold_px: refinement.huber_threshold_px,
                converged_step: refinement.converged_step,
            },
        );
        let offset = if held.is_some() {
            first.disparity_offset_px
        } else {
            0.0
        };
        let first = first.pose;
        let reselected: Vec<usize> = (0..observations.len())
            .filter(|&i| {
                let o = &observations[i];
                let s = StereoObservation {
                    point: o.point,
                    left: o.cur_left,
                    right_x: o.cur_right_x.map(|x| x - offset),
                };
                residuals(&first, &s, &self.rig).is_some_and(|(r, _)| {
                    r.x.hypot(r.y) < refinement.reselection_threshold_px
                        && r.z.abs() < refinement.reselection_threshold_px
                })
            })
            .collect();
        if reselected.len() < self.config.pnp.min_inliers {
            return MotionEstimate {
                t_cur_ref: first,
                support: Support::of(solution.inliers.len(), matches.len()),
                inliers: solution.inliers,
                offset_update: None,
            };
        }
        let reselected_obs: Vec<TwoFrameObservation> =
            reselected.iter().map(|&i| observations[i]).collect();
        let refined = refine_two_frame_with(
            &first,
            &reselected_obs,
            &self.rig,
            &TwoFrameOptions {
                offset_prior: held,
                max_iterations: refinement.max_iterations,
                learn_offset: self
                    .disparity_offset
                    .prior(&self.config.stereo.offset_learning),
                scale_by_residuals: true,
                huber_threshold_px: refinement.huber_threshold_px,
                converged_step: refinement.converged_step,
            },
        );
        MotionEstimate {
            t_cur_ref: refined.pose,
            support: Support::of(reselected.len(), matches.len()),
            inliers: reselected,
            offset_update: self.disparity_offset.enabled.then_some(OffsetObservation {
                offset_px: refined.disparity_offset_px,
                information: refined.disparity_offset_information,
            }),
        }
    }
}

/// The record of a frame: its feature counts, the counts of the temporal search and motion
/// kept, and its status (timings are added by the caller).
fn frame_record(
    frame: &StereoFrame,
    offset_used_px: f64,
    features: &Result<StereoFeatures, Loss>,
    tracking: &Result<Option<Tracking>, Loss>,
    status: FrameStatus,
) -> FrameRecord {
    let mut record = FrameRecord::empty(frame.frame, frame.timestamp, status);
    record.disparity_offset_px = offset_used_px;
    if let Ok(f) = features {
        record.keypoints_left = f.left.len();
        record.keypoints_right = f.keypoints_right;
        record.stereo_matches = f.stereo_matches;
        record.stereo_match_ratio = if f.left.is_empty() {
            0.0
        } else {
            f.stereo_matches as f64 / f.left.len() as f64
        };
        record.reference_features = f.kept.len();
    }
    if let Ok(Some(t)) = tracking {
        let support = t.attempt.support();
        record.temporal_matches = t.attempt.matches.len();
        record.pnp_inliers = support.inliers;
        record.pnp_outliers = support.outliers;
    }
    record
}

/// Fills `view` with the frame's keypoints by state, its triangulated points and its pose.
fn fill_view(
    view: &mut FrameView,
    features: &Result<StereoFeatures, Loss>,
    tracking: &Result<Option<Tracking>, Loss>,
    pose: Pose,
) {
    view.keypoints.clear();
    view.points_camera.clear();
    view.pose = pose;
    let Ok(f) = features else {
        return;
    };
    let mut states: Vec<KeypointState> = f
        .right_x
        .iter()
        .map(|x| {
            if x.is_some() {
                KeypointState::StereoMatched
            } else {
                KeypointState::Unmatched
            }
        })
        .collect();
    if let Ok(Some(t)) = tracking {
        for m in &t.attempt.matches {
            states[m.target] = KeypointState::TemporalOutlier;
        }
        if let Ok(motion) = &t.attempt.motion {
            for &i in &motion.inliers {
                states[t.attempt.matches[i].target] = KeypointState::TemporalInlier;
            }
        }
    }
    view.keypoints.extend(
        f.left
            .iter()
            .zip(states)
            .map(|(k, s)| (keypoint_pixel(k), s)),
    );
    view.points_camera.extend_from_slice(&f.points);
}

/// Stereo matches of the left keypoints, refined, triangulated and bucketed, from the
/// configuration, the rig and the offset learnt so far (px).
#[allow(clippy::too_many_arguments)]
fn stereo_matches(
    config: &OdometryConfig,
    rig: &StereoRig,
    learnt_offset_px: f64,
    frame: &StereoFrame,
    left: &[Keypoint],
    left_desc: &Descriptors,
    right: &[Keypoint],
    right_desc: &Descriptors,
) -> StereoMatches {
    let params = &config.stereo;
    let matches = stereo_match(left, left_desc, right, right_desc, params);
    let block_matching = config.refines_disparity_by_block_matching();
    let mut right_x = vec![None; left.len()];
    let mut candidates = Vec::with_capacity(matches.len());
    for m in &matches {
        let (kl, kr) = (&left[m.left], &right[m.right]);
        let Some(measured) = match_disparity(&frame.left, &frame.right, kl, kr, block_matching)
        else {
            continue;
        };
        // The observed right column keeps the configured correction only; the triangulated
        // depth also takes the offset learnt from the sequence.
        let observed = measured + params.disparity_offset_px as f32;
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

fn keypoint_pixel(k: &Keypoint) -> Point2<f64> {
    Point2::new(f64::from(k.x), f64::from(k.y))
}

fn current_frame_gap(current: usize, reference: usize) -> usize {
    current.saturating_sub(reference).max(1)
}

/// The motion `s` times as far along the same screw (s = 2: twice; 0.5: half).
fn scale_motion(motion: &Pose, s: f64) -> Pose {
    let rotation = nalgebra::UnitQuaternion::from_scaled_axis(motion.rotation.scaled_axis() * s);
    Pose::from_parts(
        nalgebra::Translation3::from(motion.translation.vector * s),
        rotation,
    )
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// FNV-1a over a sparse sample of the image: equal images have equal hashes, and a sample of
/// 4096 pixels tells a repeated frame from a new one (sensor noise changes many of them).
/// The value of an image whose pixels all have one value (black, saturated, blank).
fn uniform_value(image: &GrayImage) -> Option<u8> {
    let first = *image.data.first()?;
    image.data.iter().all(|&v| v == first).then_some(first)
}

fn image_hash(image: &GrayImage) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let step = (image.data.len() / 4096).max(1);
    for &b in image.data.iter().step_by(step) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h ^ (u64::from(image.width) << 32 | u64::from(image.height))
}

#[cfg(test)]
mod loss_cause_tests {
    use super::*;

    #[test]
    fn names_are_the_serialised_names() {
        use LossCause::*;
        for cause in [
            MissingImage,
            EmptyImage,
            CorruptImage,
            WrongImageSize,
            UnreadableImage,
            UniformImage,
            RepeatedImage,
            NoReference,
            TooFewMatches,
            TooFewInliers,
            ImplausibleMotion,
            OpenCvError,
        ] {
            assert_eq!(
                serde_json::to_value(cause).unwrap(),
                serde_json::Value::String(cause.name().into())
            );
        }
    }
}
