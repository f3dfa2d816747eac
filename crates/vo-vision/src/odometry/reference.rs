//! The tracking reference: the last frame with features enough to track from, triangulated.

use nalgebra::{Point2, Point3};
use vo_dataset::{GrayImage, StereoFrame};
use vo_geometry::Pose;

use super::stereo_frame::{keypoint_pixel, StereoFeatures};
use super::window::TrackPoint;
use crate::keypoint::Descriptors;

/// The previous frame's triangulated features: where tracking continues from.
pub(super) struct Reference {
    pub(super) frame: usize,
    /// World pose of the reference left camera.
    pub(super) pose: Pose,
    pub(super) points: Vec<Point3<f64>>,
    /// Left pixel and right column of each point in the reference pair.
    pub(super) observations: Vec<(Point2<f64>, f64)>,
    pub(super) descriptors: Descriptors,
    /// The reference left image, for sub-pixel refinement of the matches (KLT).
    pub(super) image: GrayImage,
    /// Each point's track in the sliding window (empty without one).
    pub(super) tracks: Vec<TrackPoint>,
}

impl Reference {
    /// The kept stereo features of `frame`, whose left camera is at `pose`, with their tracks
    /// (empty without a sliding window).
    pub(super) fn new(
        frame: &StereoFrame,
        pose: Pose,
        features: StereoFeatures,
        tracks: Vec<TrackPoint>,
    ) -> Self {
        let f = features;
        let observations = f
            .kept
            .iter()
            .map(|&i| (keypoint_pixel(&f.left[i]), f.right_x[i].unwrap_or(f64::NAN)))
            .collect();
        Self {
            frame: frame.frame,
            pose,
            descriptors: f.left_desc.select(&f.kept),
            points: f.points,
            observations,
            image: frame.left.clone(),
            tracks,
        }
    }
}
