//! Temporal tracking: the reference's features predicted into the current image by the motion
//! prior, matched within a window about each prediction, refined to sub-pixel by KLT, and the
//! motion estimated from them; a weakly supported motion is searched again in a wider window.

use std::time::Instant;

use nalgebra::Point2;
use vo_config::OdometryConfig;
use vo_dataset::GrayImage;
use vo_geometry::{Pose, StereoRig};

use super::disparity_offset::OffsetEstimate;
use super::motion::{
    scale_motion, MotionEstimate, MotionEstimator, MotionFailure, MotionPrior, Support,
};
use super::record::{ms_since, StageTimings};
use super::reference::Reference;
use super::stereo_frame::{keypoint_pixel, StereoFeatures};
use crate::keypoint::{Descriptors, Keypoint};
use crate::klt::refine_matches;
use crate::matching::{radius_match, KeypointGrid, RadiusMatch};

/// A temporal search done ahead of tracking (beside stereo matching, with two-thread
/// extraction): its radius, matches, refined current positions and wall time (ms).
pub(super) struct TemporalSearch {
    radius: f64,
    matches: Vec<RadiusMatch>,
    refined: Vec<Point2<f64>>,
    ms: f64,
}

/// One temporal search and the motion estimated from its matches.
pub(super) struct Attempt {
    pub(super) matches: Vec<RadiusMatch>,
    /// Each match's position in the current left image (KLT-refined when that is on).
    pub(super) pixels: Vec<Point2<f64>>,
    pub(super) motion: Result<MotionEstimate, MotionFailure>,
}

impl Attempt {
    /// PnP's support of the attempt's motion, kept or rejected.
    pub(super) fn support(&self) -> Support {
        match &self.motion {
            Ok(m) => m.support,
            Err(f) => f.support,
        }
    }
}

/// What tracking the reference gave: the reference's pose and frame, and the attempt kept.
pub(super) struct Tracking {
    pub(super) reference_pose: Pose,
    pub(super) reference_frame: usize,
    pub(super) attempt: Attempt,
}

/// What tracking reads of the odometry.
pub(super) struct Tracker<'a> {
    pub(super) config: &'a OdometryConfig,
    pub(super) rig: &'a StereoRig,
    pub(super) prior: &'a MotionPrior,
    pub(super) disparity_offset: &'a OffsetEstimate,
}

impl Tracker<'_> {
    /// The first temporal search of frame `frame`, done ahead of tracking (beside stereo
    /// matching, with two-thread extraction) on the current left features.
    pub(super) fn search_ahead(
        &self,
        reference: &Reference,
        left: &[Keypoint],
        left_desc: &Descriptors,
        frame_left: &GrayImage,
        frame: usize,
    ) -> TemporalSearch {
        let (prior, radius) = self.search_window(reference, frame);
        let t = Instant::now();
        let (matches, refined) =
            self.match_in_time(reference, left, left_desc, frame_left, &prior, radius);
        TemporalSearch {
            radius,
            matches,
            refined,
            ms: ms_since(t),
        }
    }

    /// Matches the reference into the current frame and estimates `T_cur_ref`. The prior can
    /// be wrong without tracking being lost (a turn begins or ends, the road jolts): the window
    /// then holds few true matches, and RANSAC fails or settles on a handful of look-alikes.
    /// Either way, search once more in a window `temporal.retry_radius_factor` times larger
    /// and keep the better-supported motion. Not the wide window at once: with hundreds of
    /// candidates per feature the ratio test passes more look-alikes.
    pub(super) fn track(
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
        let estimator = MotionEstimator {
            config: self.config,
            rig: self.rig,
            disparity_offset: self.disparity_offset,
        };
        let motion = estimator.estimate_motion(reference, current, &matches, &refined);
        timings.pnp_ms += ms_since(t);
        Attempt {
            matches,
            pixels: refined,
            motion,
        }
    }

    /// The motion prior and search radius of the first temporal search of frame `frame`: the
    /// last motion with the tracking window after a tracked frame, the wide window otherwise.
    fn search_window(&self, reference: &Reference, frame: usize) -> (Pose, f64) {
        let frames_since = current_frame_gap(frame, reference.frame);
        let wide = self.config.temporal.search_radius_without_prior_px;
        match self.prior.velocity {
            Some(v) if frames_since == 1 && self.prior.last_tracked => {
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
}

/// Frames from the reference to the current one (at least 1).
fn current_frame_gap(current: usize, reference: usize) -> usize {
    current.saturating_sub(reference).max(1)
}
