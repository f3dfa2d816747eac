//! The stereo odometry of Budzan et al. (Sensors 2025, Section 2.1), on OpenCV:
//! rectify, detect in the left image, describe and match in the right image and triangulate,
//! match in time where the motion prior predicts, estimate motion with PnP + RANSAC.
//!
//! OpenCV is used for what it is good at — detectors, descriptors, rectification — and is
//! converted at the edge ([`convert`]). Matching, sub-pixel disparity, KLT, bucketing, the PnP
//! RANSAC (by default `pnp.method: rust_p3p`, Lambda Twist P3P in `vo_geometry::ransac`; OpenCV's
//! `solvePnPRansac` only when a config names one of its solvers) and the stereo pose refinement
//! are plain Rust on the crate's own types. The pipeline stage by stage: docs/odometry.md.

#![warn(missing_docs)]

pub mod bench;
pub mod convert;
mod error;
pub mod external;
pub mod features;
pub mod jpeg;
pub mod keypoint;
pub mod klt;
pub mod matching;
pub mod odometry;
pub mod pnp;
pub mod rectified;
pub mod rectify;
pub mod refine;
pub mod runner;
pub mod simd;
pub mod subpixel;
pub mod timing;

pub use error::VisionError;
pub use features::FeatureExtractor;
pub use keypoint::{Descriptors, Keypoint};
pub use odometry::{
    FrameRecord, FrameStatus, FrameView, KeypointState, LossCause, StageTimings, StereoOdometry,
    WindowFallback, WindowRecord, WindowStep,
};

/// Sets the thread count of OpenCV and of XFeat's inference (call once, before any parallel
/// sweep: one thread per rayon worker). 0 gives each library its default (one per core).
pub fn set_threads(n: i32) -> Result<(), VisionError> {
    opencv::core::set_num_threads(n)?;
    features::set_xfeat_threads(n.max(0) as usize);
    Ok(())
}

/// The OpenCV library version the pipeline runs on (e.g. "4.6.0"), for reports.
pub fn opencv_version() -> String {
    opencv::core::get_version_string().unwrap_or_else(|_| "unknown".into())
}
