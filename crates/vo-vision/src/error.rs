//! The errors of the OpenCV-side pipeline. Each variant carries the values that explain it, so
//! a caller can match on what went wrong and the message names the file, the camera or the
//! sizes involved.

use std::path::PathBuf;

use vo_config::{DescriptorKind, DetectorKind};

/// Width and height in pixels.
type Size = (u32, u32);

/// Why a step of the pipeline (images, features, tracking, calibration, rectification,
/// checkpoints, runs) failed.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// An OpenCV call failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// XFeat's weights could not be loaded, or its inference failed.
    #[error(transparent)]
    Xfeat(#[from] vo_xfeat::XFeatError),
    /// The plain-Rust PnP RANSAC could not run (mismatched inputs or an option out of range).
    #[error(transparent)]
    Pnp(#[from] vo_geometry::ransac::PnpRansacError),
    /// An error about the contents of a file, with the file's path in front.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with its contents.
        #[source]
        source: Box<VisionError>,
    },

    // Images.
    /// A grayscale image's buffer does not hold width × height bytes, or the image is empty.
    #[error("image buffer of {len} bytes for {}x{}", size.0, size.1)]
    ImageBuffer {
        /// Bytes in the buffer.
        len: usize,
        /// The image's stated width and height (px).
        size: Size,
    },
    /// An image codec refused an image or gave back one of another size.
    #[error("{codec} round trip of a {}x{} image: {message}", size.0, size.1)]
    Codec {
        /// The codec and its setting, such as "JPEG at quality 20".
        codec: String,
        /// The image's width and height (px).
        size: Size,
        /// What went wrong.
        message: String,
    },
    /// A `Mat` to convert to a grayscale image is not 8-bit single-channel.
    #[error("expected an 8-bit gray Mat, got type {mat_type}")]
    NotGray8 {
        /// The `Mat`'s OpenCV type code (`CV_8UC1` is expected).
        mat_type: i32,
    },
    /// An image file is missing or OpenCV cannot decode it.
    #[error("{}: missing or not a readable image", path.display())]
    ImageRead {
        /// The image file.
        path: PathBuf,
    },
    /// OpenCV could not encode or write an image file.
    #[error("{}: OpenCV could not write the image", path.display())]
    ImageWrite {
        /// The image file.
        path: PathBuf,
    },
    /// An image to rectify is not the size its rig was calibrated at.
    #[error("{}x{} image for a rig calibrated at {}x{}", image.0, image.1, rig.0, rig.1)]
    ImageSizeForRig {
        /// The image's width and height (px).
        image: Size,
        /// The calibration's width and height (px).
        rig: Size,
    },

    // Features: what OpenCV returned breaks its own contract, or a kind is not OpenCV's.
    /// A descriptor `Mat` is neither 8-bit unsigned (binary descriptors) nor 32-bit float.
    #[error("descriptor Mat of depth {depth}")]
    DescriptorDepth {
        /// The `Mat`'s OpenCV depth code.
        depth: i32,
    },
    /// A descriptor returned a number of rows other than the number of keypoints it kept.
    #[error("{descriptor} descriptor returned {rows} rows for {keypoints} keypoints")]
    DescriptorRows {
        /// The descriptor.
        descriptor: DescriptorKind,
        /// Descriptor rows returned.
        rows: usize,
        /// Keypoints kept.
        keypoints: usize,
    },
    /// `KeyPoint::convert` returned a number of OpenCV keypoints other than it was given.
    #[error("KeyPoint::convert made {made} keypoints of {expected}")]
    KeypointConversion {
        /// Keypoints returned.
        made: usize,
        /// Keypoints given.
        expected: usize,
    },
    /// An OpenCV detector was asked to be made for a detector OpenCV does not have (XFeat).
    #[error("{detector} is not an OpenCV algorithm")]
    NotOpenCv {
        /// The detector asked for.
        detector: DetectorKind,
    },
    /// An external detector could not start, broke the protocol, or failed on an image.
    #[error("external detector {detector} ({command}), {image}: {problem}")]
    External {
        /// `external:NAME`.
        detector: String,
        /// Its command line.
        command: String,
        /// The image it was given ("image 3 (1241×376 gray)"), or "its start".
        image: String,
        /// What was wrong.
        problem: String,
    },
    /// An external detector's descriptor was asked for keypoints of another detector.
    #[error("{descriptor} describes only the keypoints it detected itself in the same image (asked for {detector}'s)")]
    ExternalDescriptorAlone {
        /// The descriptor.
        descriptor: DescriptorKind,
        /// The other detector.
        detector: DetectorKind,
    },
    /// A thread running part of a frame's work in parallel panicked.
    #[error("the {stage} thread panicked")]
    WorkerPanicked {
        /// The work the thread ran, e.g. "stereo matching".
        stage: &'static str,
    },

    // Tracking and pose.
    /// KLT was given a number of reference points other than of guesses.
    #[error("KLT: {points} reference points for {guesses} guesses")]
    KltPoints {
        /// Reference points given.
        points: usize,
        /// Guesses given.
        guesses: usize,
    },
    /// An image given to KLT does not hold width × height bytes.
    #[error("KLT: image data does not match its size")]
    KltImageData,
    /// PnP was given a number of 3D points other than of pixels.
    #[error("{points} points for {pixels} pixels")]
    PnpPoints {
        /// 3D points given.
        points: usize,
        /// Pixels given.
        pixels: usize,
    },

    // Calibration and rectification.
    /// A raw stereo calibration's JSON does not parse.
    #[error("stereo calibration JSON: {0}")]
    CalibrationJson(#[source] serde_json::Error),
    /// A raw stereo calibration file cannot be read.
    #[error("{}: {source}", path.display())]
    CalibrationRead {
        /// The calibration file.
        path: PathBuf,
        /// The read's error.
        #[source]
        source: std::io::Error,
    },
    /// A raw stereo calibration has a zero width or height.
    #[error("calibration image size {}x{}", size.0, size.1)]
    CalibrationImageSize {
        /// The calibration's width and height (px).
        size: Size,
    },
    /// A fisheye camera does not have exactly 4 distortion coefficients.
    #[error("{camera} has {count} coefficients; the fisheye model takes 4 (k1 k2 k3 k4)")]
    FisheyeCoefficients {
        /// The camera's coefficients, "d1" (left) or "d2" (right).
        camera: &'static str,
        /// Coefficients given.
        count: usize,
    },
    /// A camera has a number of distortion coefficients OpenCV does not take.
    #[error("{camera} has {count} coefficients; OpenCV takes one of {accepted:?}")]
    DistortionCoefficients {
        /// The camera's coefficients, "d1" (left) or "d2" (right).
        camera: &'static str,
        /// Coefficients given.
        count: usize,
        /// The counts OpenCV takes.
        accepted: &'static [usize],
    },
    /// A raw stereo calibration holds a NaN or an infinity.
    #[error("stereo calibration has a non-finite value")]
    NonFiniteCalibration,
    /// The rectified cameras are offset more vertically than horizontally.
    #[error("vertical stereo rig: the odometry assumes a horizontal baseline")]
    VerticalRig,
    /// The rectified rig's baseline is not positive and finite, or a focal length is not
    /// positive: most often the left and right cameras are swapped.
    #[error(
        "rectified rig has baseline {baseline} and focal lengths {fx}, {fy}: \
         is the right camera on the left (T should point to −x)?"
    )]
    RectifiedRig {
        /// The baseline, in the calibration's unit of T (m for the datasets).
        baseline: f64,
        /// The rectified horizontal focal length (px).
        fx: f64,
        /// The rectified vertical focal length (px).
        fy: f64,
    },
    /// OpenCV's rectification maps do not hold one entry a pixel.
    #[error("rectification maps of the wrong size")]
    RectificationMaps,
    /// No rectified pixel maps inside both raw images.
    #[error(
        "no rectified pixel sees both raw images: the calibration does not describe a stereo pair"
    )]
    NoStereoOverlap,
    /// A raw rig's two cameras have different lens (distortion) models.
    #[error(
        "{}: the left camera is {left} and the right one {right}: both must have the same lens model",
        rig.display()
    )]
    RigLensModels {
        /// The folder or file the rig was read from.
        rig: PathBuf,
        /// The left camera's lens model.
        left: &'static str,
        /// The right camera's lens model.
        right: &'static str,
    },
    /// A raw rig's two cameras have different resolutions.
    #[error(
        "{}: the left camera is {}x{} and the right one {}x{}: both must have the same resolution",
        rig.display(), left.0, left.1, right.0, right.1
    )]
    RigResolutions {
        /// The folder or file the rig was read from.
        rig: PathBuf,
        /// The left camera's width and height (px).
        left: Size,
        /// The right camera's width and height (px).
        right: Size,
    },
    /// A chessboard has fewer than 2 inner corners a side, or a square side that is not
    /// positive and finite.
    #[error("board {board:?} with squares of {square_m}")]
    CalibrationBoard {
        /// The board's inner corners (columns, rows).
        board: (i32, i32),
        /// The side of a square (m).
        square_m: f64,
    },
    /// Chessboard calibration was given no image pairs.
    #[error("no calibration pairs")]
    NoCalibrationPairs,
    /// A chessboard calibration pair is not the size of the first pair's left image.
    #[error(
        "calibration pair of {}x{} and {}x{}, first image {}x{}",
        left.0, left.1, right.0, right.1, first.0, first.1
    )]
    CalibrationPairSize {
        /// The pair's left image width and height (px).
        left: Size,
        /// The pair's right image width and height (px).
        right: Size,
        /// The first pair's left image width and height (px), which all must match.
        first: Size,
    },
    /// Too few pairs show the chessboard in both images to calibrate.
    #[error("the board was found in both images of {used} pairs, {needed} needed")]
    TooFewBoardViews {
        /// Pairs where the board was found in both images.
        used: usize,
        /// Pairs needed.
        needed: usize,
    },

    // Checkpoints.
    /// A checkpoint was saved by a run of another dataset or configuration, or is inconsistent.
    #[error("the checkpoint does not continue this run: {why}")]
    CheckpointMismatch {
        /// What differs.
        why: String,
    },
    /// A checkpoint's reference frame is not among the sequence's frames.
    #[error("the checkpoint's reference frame {frame} is not in the sequence")]
    CheckpointFrameMissing {
        /// The reference frame's number.
        frame: usize,
    },
    /// A checkpoint's reference frame cannot be loaded again.
    #[error("re-reading the reference frame: {0}")]
    CheckpointFrameRead(#[source] vo_dataset::DatasetError),
    /// Restoring the odometry from a checkpoint with a reference frame was not given that
    /// frame's left image.
    #[error("restoring the odometry needs frame {frame}'s left image")]
    CheckpointImageMissing {
        /// The reference frame's number.
        frame: usize,
    },
    /// A checkpoint's reference frame has a number of 3D points other than of observations.
    #[error("checkpoint: points and observations differ in number")]
    CheckpointShape,
    /// Saving progress failed (a checkpoint could not be encoded or written).
    #[error("writing the checkpoint {}: {source}", path.display())]
    CheckpointWrite {
        /// The checkpoint file.
        path: PathBuf,
        /// The encoder's or the writer's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },

    // Runs.
    /// A frame viewer (`--viz`) could not draw or save a frame.
    #[error("drawing frame {frame}: {source}")]
    Viewer {
        /// The frame's number.
        frame: usize,
        /// The viewer's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A run was asked to take its scale from ground truth the sequence does not have.
    #[error("{sequence}: ground-truth scale asked for, but the sequence has no ground truth")]
    NoGroundTruth {
        /// The sequence's name.
        sequence: String,
    },
    /// A job names a degradation the configuration does not list.
    #[error("degradation index {index} out of range")]
    DegradationIndex {
        /// Position in the configuration's `degradations`.
        index: usize,
    },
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
