//! The errors of the OpenCV-side pipeline. Each variant carries the values that explain it, so
//! a caller can match on what went wrong and the message names the file, the camera or the
//! sizes involved.

use std::path::PathBuf;

use vo_config::{DescriptorKind, DetectorKind};

/// Width and height in pixels.
type Size = (u32, u32);

#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error(transparent)]
    Xfeat(#[from] vo_xfeat::XFeatError),
    #[error(transparent)]
    Pnp(#[from] vo_geometry::ransac::PnpRansacError),
    /// An error about the contents of a file, with the file's path in front.
    #[error("{}: {source}", path.display())]
    InFile {
        path: PathBuf,
        #[source]
        source: Box<VisionError>,
    },

    // Images.
    #[error("image buffer of {len} bytes for {}x{}", size.0, size.1)]
    ImageBuffer { len: usize, size: Size },
    #[error("expected an 8-bit gray Mat, got type {mat_type}")]
    NotGray8 { mat_type: i32 },
    #[error("{}: missing or not a readable image", path.display())]
    ImageRead { path: PathBuf },
    #[error("{}: OpenCV could not write the image", path.display())]
    ImageWrite { path: PathBuf },
    #[error("{}x{} image for a rig calibrated at {}x{}", image.0, image.1, rig.0, rig.1)]
    ImageSizeForRig { image: Size, rig: Size },

    // Features: what OpenCV returned breaks its own contract, or a kind is not OpenCV's.
    #[error("descriptor Mat of depth {depth}")]
    DescriptorDepth { depth: i32 },
    #[error("{descriptor} descriptor returned {rows} rows for {keypoints} keypoints")]
    DescriptorRows {
        descriptor: DescriptorKind,
        rows: usize,
        keypoints: usize,
    },
    #[error("KeyPoint::convert made {made} keypoints of {expected}")]
    KeypointConversion { made: usize, expected: usize },
    #[error("{detector} is not an OpenCV algorithm")]
    NotOpenCv { detector: DetectorKind },
    #[error("the {stage} thread panicked")]
    WorkerPanicked { stage: &'static str },

    // Tracking and pose.
    #[error("KLT: {points} reference points for {guesses} guesses")]
    KltPoints { points: usize, guesses: usize },
    #[error("KLT: image data does not match its size")]
    KltImageData,
    #[error("{points} points for {pixels} pixels")]
    PnpPoints { points: usize, pixels: usize },

    // Calibration and rectification.
    #[error("stereo calibration JSON: {0}")]
    CalibrationJson(#[source] serde_json::Error),
    #[error("{}: {source}", path.display())]
    CalibrationRead {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("calibration image size {}x{}", size.0, size.1)]
    CalibrationImageSize { size: Size },
    #[error("{camera} has {count} coefficients; the fisheye model takes 4 (k1 k2 k3 k4)")]
    FisheyeCoefficients { camera: &'static str, count: usize },
    #[error("{camera} has {count} coefficients; OpenCV takes one of {accepted:?}")]
    DistortionCoefficients {
        camera: &'static str,
        count: usize,
        accepted: &'static [usize],
    },
    #[error("stereo calibration has a non-finite value")]
    NonFiniteCalibration,
    #[error("vertical stereo rig: the odometry assumes a horizontal baseline")]
    VerticalRig,
    #[error(
        "rectified rig has baseline {baseline} and focal lengths {fx}, {fy}: \
         is the right camera on the left (T should point to −x)?"
    )]
    RectifiedRig { baseline: f64, fx: f64, fy: f64 },
    #[error("rectification maps of the wrong size")]
    RectificationMaps,
    #[error(
        "no rectified pixel sees both raw images: the calibration does not describe a stereo pair"
    )]
    NoStereoOverlap,
    #[error(
        "{}: the left camera is {left} and the right one {right}: both must have the same lens model",
        rig.display()
    )]
    RigLensModels {
        rig: PathBuf,
        left: &'static str,
        right: &'static str,
    },
    #[error(
        "{}: the left camera is {}x{} and the right one {}x{}: both must have the same resolution",
        rig.display(), left.0, left.1, right.0, right.1
    )]
    RigResolutions {
        rig: PathBuf,
        left: Size,
        right: Size,
    },
    #[error("board {board:?} with squares of {square_m}")]
    CalibrationBoard { board: (i32, i32), square_m: f64 },
    #[error("no calibration pairs")]
    NoCalibrationPairs,
    #[error(
        "calibration pair of {}x{} and {}x{}, first image {}x{}",
        left.0, left.1, right.0, right.1, first.0, first.1
    )]
    CalibrationPairSize {
        left: Size,
        right: Size,
        first: Size,
    },
    #[error("the board was found in both images of {used} pairs, {needed} needed")]
    TooFewBoardViews { used: usize, needed: usize },

    // Checkpoints.
    #[error("the checkpoint does not continue this run: {why}")]
    CheckpointMismatch { why: String },
    #[error("the checkpoint's reference frame {frame} is not in the sequence")]
    CheckpointFrameMissing { frame: usize },
    #[error("re-reading the reference frame: {0}")]
    CheckpointFrameRead(#[source] vo_dataset::DatasetError),
    #[error("restoring the odometry needs frame {frame}'s left image")]
    CheckpointImageMissing { frame: usize },
    #[error("checkpoint: points and observations differ in number")]
    CheckpointShape,
    /// Saving progress failed (a checkpoint could not be encoded or written).
    #[error("writing the checkpoint {}: {source}", path.display())]
    CheckpointWrite {
        path: PathBuf,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },

    // Runs.
    /// A frame viewer (`--viz`) could not draw or save a frame.
    #[error("drawing frame {frame}: {source}")]
    Viewer {
        frame: usize,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("{sequence}: ground-truth scale asked for, but the sequence has no ground truth")]
    NoGroundTruth { sequence: String },
    #[error("degradation index {index} out of range")]
    DegradationIndex { index: usize },
    /// A state the monocular pipeline's steps rule out (a bug, not the data).
    #[error("monocular odometry: {0}")]
    MonoState(&'static str),
    /// A timed closure returned without running the work it times (a bug, not the data).
    #[error("timed section did not run")]
    TimedSectionDidNotRun,
}

impl VisionError {
    /// `self` about the contents of `path`.
    pub fn in_file(self, path: impl Into<PathBuf>) -> Self {
        VisionError::InFile {
            path: path.into(),
            source: Box::new(self),
        }
    }
}
