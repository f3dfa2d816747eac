//! What a frame's record says: its feature counts, its status (tracked, or lost and why) and
//! the wall time of its stages. The lowest module of the odometry: every stage reports in
//! these types, and this module uses none of theirs.

use std::time::Instant;

use serde::{Deserialize, Serialize};

/// Wall time of each stage of one frame, milliseconds, from a monotonic clock.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Reading and decoding the frame's images.
    pub load_ms: f64,
    /// Detection in both images; for detectors with their native descriptor (one OpenCV
    /// `detectAndCompute` call per image) description is included here and `describe_ms` is 0.
    pub detect_ms: f64,
    /// An external detector's own time for both images, as it reported it (ms): `detect_ms`
    /// minus this is the protocol's transport. Absent for the built-in detectors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external_detector_ms: Option<f64>,
    /// Description in both images, for a descriptor other than the detector's own.
    pub describe_ms: f64,
    /// Matching the left image's features in the right image and triangulating them.
    pub stereo_match_ms: f64,
    /// Matching in time and the KLT refinement of the matches, over every search of the frame.
    pub temporal_match_ms: f64,
    /// Motion estimation (PnP RANSAC, the pose refinement, the plausibility check), over every
    /// search of the frame.
    pub pnp_ms: f64,
    /// The sliding window's adjustment or localisation (`odometry.backend: window`); absent
    /// without a back-end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_ms: Option<f64>,
    /// Everything after loading, bookkeeping included.
    pub total_ms: f64,
    /// Whether detection, description and stereo matching were read from an extraction
    /// another run of the process computed (`crate::odometry::ExtractionCache`): their times
    /// above are then the ones measured there, and `total_ms` includes them.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub extraction_shared: bool,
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
pub(super) type Loss = (LossCause, String);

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
    /// What the sliding window did with the frame (`odometry.backend: window`); absent
    /// without a back-end, so the paper's pipeline writes the records it always wrote.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<WindowRecord>,
}

/// What the sliding window did with a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowRecord {
    /// What the window did.
    pub step: WindowStep,
    /// Why the frame kept the front-end's pose, when `step` is `fallback`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback: Option<WindowFallback>,
    /// The fallback in words (counts, bounds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Keyframes in the window after the frame.
    pub keyframes: usize,
    /// The window's landmarks the frame observed.
    pub landmarks_seen: usize,
    /// Observations the adjustment ran on (0 when it did not run).
    pub observations: usize,
    /// Levenberg–Marquardt iterations taken.
    pub iterations: usize,
    /// The adjustment's robust cost before and after (Σ Huber ρ, px²; 0 when it did not run).
    pub initial_cost: f64,
    /// See `initial_cost`.
    pub final_cost: f64,
    /// How far the window moved the frame's pose from the front-end's (m).
    pub correction_m: f64,
    /// Tracks the adjustment took out of the window as outliers
    /// (`backend.window.outlier_threshold_px`).
    #[serde(default)]
    pub rejected_tracks: usize,
}

/// What the sliding window did with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowStep {
    /// The window (re)starts here: the frame is its first keyframe, held at the front-end's
    /// pose.
    Anchor,
    /// A new keyframe: the window adjusted its keyframes and landmarks.
    Keyframe,
    /// Not a keyframe: the frame's pose was adjusted against the window's landmarks.
    Localised,
    /// The frame kept the front-end's pose (`fallback` says why) and the window starts again
    /// from the next tracked frame.
    Fallback,
}

/// Why a frame kept the front-end's pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowFallback {
    /// The front-end lost the frame: its tracks end there.
    LostFrame,
    /// The frame saw fewer of the window's landmarks than `min_landmarks`.
    TooFewLandmarks,
    /// The adjustment's cost rose, or its pose jumped from the front-end's beyond the bounds.
    Diverged,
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
            window: None,
        }
    }
}

/// Milliseconds since `t`, as [`StageTimings`] holds them.
pub(super) fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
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
