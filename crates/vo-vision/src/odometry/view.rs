//! What a viewer draws of a frame (`vobench run --viz`): each left keypoint by what became of
//! it, the points kept as the next reference, and the pose. Filled only when asked for.

use nalgebra::{Point2, Point3};
use vo_geometry::Pose;

use super::record::Loss;
use super::stereo_frame::{keypoint_pixel, StereoFeatures};
use super::tracking::Tracking;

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

/// What a viewer draws of one frame, filled by
/// [`StereoOdometry::process_viewed`](crate::StereoOdometry::process_viewed) only when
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

/// Fills `view` with the frame's keypoints by state, its triangulated points and its pose.
pub(super) fn fill_view(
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
