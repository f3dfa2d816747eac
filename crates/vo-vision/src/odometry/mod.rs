//! The stereo odometry, frame by frame (Budzan et al., Sensors 2025, Section 2.1).
//!
//! [`StereoOdometry`] runs a frame's stages in order, each in its own module: the images
//! screened (`screening`), the stereo features built (`stereo_frame`: detection, stereo
//! matching, triangulation, bucketing), the reference tracked into them (`tracking`: temporal
//! matching and KLT, each search's motion from `motion`: PnP, the refinement, the motion
//! prior), the pose concluded and the learnt offset (`disparity_offset`) taught, and the frame
//! reported (`record`, `view`). Between frames it carries the tracking reference (`reference`)
//! and a few values, which `checkpoint` serialises.
//!
//! A frame's images and extraction can be shared with other runs of the same frames
//! (`extraction_cache`: trials differing only in what follows extraction).
//!
//! With `odometry.backend: window`, the tracked frame then goes through the sliding window
//! (`window`: keyframes, landmarks from the tracks, the adjustment), whose pose it takes.
//!
//! Imports go one way, up: `record`, `disparity_offset` and `extraction_cache` at the bottom,
//! then `window`, `screening`, `stereo_frame`, `reference`, `motion`, `tracking`, `view` and
//! `checkpoint`, each using only those below it, and this module over them all.

use std::time::Instant;

use vo_config::OdometryConfig;
use vo_dataset::{GrayImage, StereoFrame};
use vo_geometry::{Pose, StereoRig};

use crate::keypoint::{Descriptors, Keypoint};
use crate::VisionError;

mod checkpoint;
mod disparity_offset;
mod extraction_cache;
mod motion;
mod record;
mod reference;
mod screening;
mod stereo_frame;
mod tracking;
mod view;
pub mod window;

pub use checkpoint::OdometryCheckpoint;
use checkpoint::ReferenceCheckpoint;
use disparity_offset::OffsetEstimate;
pub use extraction_cache::{
    extraction_fingerprint, ExtractionCache, ExtractionCacheStats, SharedExtraction,
};
use motion::MotionPrior;
use record::{ms_since, Loss};
pub use record::{
    FrameRecord, FrameStatus, LossCause, StageTimings, WindowFallback, WindowRecord, WindowStep,
};
use reference::Reference;
use stereo_frame::{Extractors, StereoFeatures};
use tracking::{TemporalSearch, Tracker, Tracking};
pub use view::{FrameView, KeypointState};
use window::{Sighting, SlidingWindow, TrackPoint};

/// Stereo visual odometry: feed frames in order, get the left camera's world pose for each.
pub struct StereoOdometry {
    config: OdometryConfig,
    rig: StereoRig,
    extractors: Extractors,
    reference: Option<Reference>,
    /// The constant-velocity prior and whether the last frame was tracked.
    prior: MotionPrior,
    /// The disparity offset learnt from the sequence so far.
    disparity_offset: OffsetEstimate,
    last_frame: Option<usize>,
    last_image_hash: Option<u64>,
    pose: Pose,
    /// The cache the frames' extractions are shared through, with this configuration's
    /// extraction fingerprint.
    shared: Option<(SharedExtraction, String)>,
    /// An external detector's fault: unlike OpenCV's errors (a lost frame) it ends the run,
    /// since a detector that broke the protocol has no answer for the next frame either.
    fatal: Option<VisionError>,
    /// The sliding window behind the front-end (`odometry.backend: window`).
    window: Option<SlidingWindow>,
}

impl StereoOdometry {
    /// An odometry for `rig` (rectified) with `config`, at the origin with no reference yet;
    /// fails when the configured detector or descriptor cannot be created.
    pub fn new(config: OdometryConfig, rig: StereoRig) -> Result<Self, VisionError> {
        let extractors = Extractors::new(&config)?;
        let disparity_offset = OffsetEstimate::new(&config.stereo);
        let window = config.backend.window().map(|_| SlidingWindow::stereo());
        Ok(Self {
            window,
            config,
            rig,
            extractors,
            reference: None,
            prior: MotionPrior::default(),
            disparity_offset,
            fatal: None,
            last_frame: None,
            last_image_hash: None,
            pose: Pose::identity(),
            shared: None,
        })
    }

    /// The odometry reading its frames' extractions from `shared` where another run stored
    /// them, and storing its own there: the poses and records are the ones it computes alone,
    /// timings aside ([`StageTimings::extraction_shared`]).
    pub fn sharing_extraction(mut self, shared: SharedExtraction) -> Self {
        let fingerprint = extraction_cache::extraction_fingerprint(&self.config);
        self.shared = Some((shared, fingerprint));
        self
    }

    /// The configuration the odometry runs with.
    pub fn config(&self) -> &OdometryConfig {
        &self.config
    }

    /// The state carried between frames, to continue later with [`StereoOdometry::restore`].
    pub fn checkpoint(&self) -> OdometryCheckpoint {
        OdometryCheckpoint {
            reference: self.reference.as_ref().map(ReferenceCheckpoint::of),
            velocity: self.prior.velocity,
            last_tracked: self.prior.last_tracked,
            disparity_offset: self.disparity_offset,
            last_frame: self.last_frame,
            last_image_hash: self.last_image_hash,
            pose: self.pose,
            window: self.window.clone(),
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
        odometry.reference = checkpoint
            .reference
            .map(|r| r.restore(reference_image))
            .transpose()?;
        odometry.prior = MotionPrior {
            velocity: checkpoint.velocity,
            last_tracked: checkpoint.last_tracked,
        };
        odometry.disparity_offset = checkpoint.disparity_offset;
        odometry.last_frame = checkpoint.last_frame;
        odometry.last_image_hash = checkpoint.last_image_hash;
        odometry.pose = checkpoint.pose;
        if odometry.window.is_some() {
            odometry.window = Some(checkpoint.window.unwrap_or_else(SlidingWindow::stereo));
        }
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
            Ok((features, prefetched)) => (Ok(features), prefetched),
            Err(loss) => (Err(loss), None),
        };
        let tracking = match (&features, &self.reference) {
            (Err(loss), _) => Err(loss.clone()),
            (Ok(_), None) => Ok(None),
            (Ok(f), Some(reference)) => Ok(Some(self.tracker().track(
                reference,
                f,
                &frame.left,
                prefetched,
                frame.frame,
                &mut timings,
            ))),
        };
        let status = self.conclude(frame.frame, first_frame, gap, &tracking);
        self.prior.last_tracked = !status.is_lost();
        let window_start = Instant::now();
        let windowed =
            self.adjust_in_window(frame.frame, offset_used_px, &features, &tracking, &status);
        if windowed.is_some() {
            timings.window_ms = Some(ms_since(window_start));
        }
        if let Some(view) = view {
            view::fill_view(view, &features, &tracking, self.pose);
        }
        let mut record = frame_record(frame, offset_used_px, &features, &tracking, status);
        let tracks = windowed.map(|(window_record, tracks)| {
            record.window = Some(window_record);
            tracks
        });
        if let Ok(f) = features {
            self.take_as_reference(frame, f, tracks.unwrap_or_default());
        }
        // Plus what a shared extraction carried in (`Extractors::extract`).
        timings.total_ms += ms_since(start);
        record.timings = timings;
        (self.pose, record)
    }

    /// What tracking reads of the odometry.
    fn tracker(&self) -> Tracker<'_> {
        Tracker {
            config: &self.config,
            rig: &self.rig,
            prior: &self.prior,
            disparity_offset: &self.disparity_offset,
        }
    }

    /// The frame's features, unless its images show nothing to track (uniform, or the previous
    /// frame's again) or extraction fails; with them the first temporal search, when it was
    /// done beside stereo matching (two-thread extraction with a reference to track).
    fn screen_and_extract(
        &mut self,
        frame: &StereoFrame,
        timings: &mut StageTimings,
    ) -> Result<(StereoFeatures, Option<TemporalSearch>), Loss> {
        screening::screen(frame, &mut self.last_image_hash)?;
        let key = self.shared.as_ref().map(|(shared, fingerprint)| {
            format!(
                "{}\nframe {} image {:016x}\n{fingerprint}",
                shared.source,
                frame.frame,
                self.last_image_hash.unwrap_or(0)
            )
        });
        // The fields one by one, not `self.tracker()`: the extractors are borrowed mutably.
        let tracker = Tracker {
            config: &self.config,
            rig: &self.rig,
            prior: &self.prior,
            disparity_offset: &self.disparity_offset,
        };
        let search_ahead = self.reference.as_ref().map(|reference| {
            move |left: &[Keypoint], left_desc: &Descriptors| {
                tracker.search_ahead(reference, left, left_desc, &frame.left, frame.frame)
            }
        });
        self.extractors
            .extract(
                &self.config,
                &self.rig,
                self.disparity_offset.value(),
                frame,
                timings,
                search_ahead,
                self.shared
                    .as_ref()
                    .zip(key.as_deref())
                    .map(|((shared, _), key)| (shared.cache.as_ref(), key)),
            )
            .map_err(|e| {
                let loss = (
                    LossCause::OpenCvError,
                    format!("feature extraction failed: {e}"),
                );
                if matches!(e, VisionError::External { .. }) {
                    self.fatal = Some(e);
                }
                loss
            })
    }

    /// The fault that ends the run, if one happened (an external detector's): callers check
    /// it after each frame and stop with it.
    pub fn take_fatal_error(&mut self) -> Option<VisionError> {
        self.fatal.take()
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
                        self.disparity_offset
                            .add(o, &self.config.stereo.offset_learning);
                    }
                    self.pose = t.reference_pose * motion.t_cur_ref.inverse();
                    let frames = frame.saturating_sub(t.reference_frame).max(1);
                    self.prior.learn(&motion.t_cur_ref, frames);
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
            fallback: self.prior.fallback_name().into(),
        };
        self.pose *= self.prior.predicted_motion(gap).inverse();
        status
    }

    /// The frame becomes the reference when it has features to track from; a blank or
    /// repeated frame keeps the older reference so the next frame can still match it.
    fn take_as_reference(
        &mut self,
        frame: &StereoFrame,
        f: StereoFeatures,
        tracks: Vec<TrackPoint>,
    ) {
        if f.kept.len() < self.config.pnp.min_inliers {
            return;
        }
        self.reference = Some(Reference::new(frame, self.pose, f, tracks));
    }

    /// With a sliding window: the frame through it (its pose adjusted, or the front-end's kept
    /// and why), and the tracks of the frame's kept features for when it becomes the
    /// reference. A kept feature continues the track of the reference feature it was matched
    /// to as a motion inlier, or starts one.
    fn adjust_in_window(
        &mut self,
        frame: usize,
        offset_used_px: f64,
        features: &Result<StereoFeatures, Loss>,
        tracking: &Result<Option<Tracking>, Loss>,
        status: &FrameStatus,
    ) -> Option<(WindowRecord, Vec<TrackPoint>)> {
        let params = self.config.backend.window()?;
        let window = self.window.as_mut()?;
        let Ok(f) = features else {
            return Some((window.lose(), Vec::new()));
        };
        // Observed right column = true + offset; the window is given the true ones.
        let offset = self.config.stereo.disparity_offset_px + offset_used_px;
        let mut by_left: std::collections::HashMap<usize, TrackPoint> = Default::default();
        let mut tracked = Vec::new();
        if let (FrameStatus::Ok, Ok(Some(t)), Some(reference)) = (status, tracking, &self.reference)
        {
            if let Ok(motion) = &t.attempt.motion {
                for &i in &motion.inliers {
                    let m = t.attempt.matches[i];
                    let Some(&TrackPoint { track, offset_px }) = reference.tracks.get(m.query)
                    else {
                        continue;
                    };
                    // KLT found where the reference's feature went; the track's point lies
                    // `offset_px` from it.
                    let anchor = t.attempt.pixels[i] + offset_px;
                    let detected = stereo_frame::keypoint_pixel(&f.left[m.target]);
                    // Two matches on one current feature: the first keeps it.
                    match by_left.entry(m.target) {
                        std::collections::hash_map::Entry::Occupied(_) => continue,
                        std::collections::hash_map::Entry::Vacant(v) => {
                            v.insert(TrackPoint {
                                track,
                                offset_px: anchor - detected,
                            });
                        }
                    }
                    // The right column moves with the left one's offset from the feature.
                    let shift = anchor.x - detected.x;
                    tracked.push(Sighting {
                        track,
                        left: anchor,
                        right_x: f.right_x[m.target].map(|x| x + shift - offset),
                        start: reference.pose * reference.points[m.query],
                    });
                }
            }
        }
        let mut fresh = Vec::new();
        let tracks: Vec<TrackPoint> = f
            .kept
            .iter()
            .zip(&f.points)
            .map(|(&k, point)| match by_left.get(&k) {
                Some(&track) => track,
                None => {
                    let track = window.new_track();
                    fresh.push(Sighting {
                        track,
                        left: stereo_frame::keypoint_pixel(&f.left[k]),
                        right_x: f.right_x[k].map(|x| x - offset),
                        start: self.pose * point,
                    });
                    TrackPoint {
                        track,
                        offset_px: nalgebra::Vector2::zeros(),
                    }
                }
            })
            .collect();
        let record = if status.is_lost() {
            window.lose()
        } else {
            let outcome = window.step(frame, self.pose, &tracked, &fresh, params, &self.rig);
            self.pose = outcome.pose;
            outcome.record
        };
        Some((record, tracks))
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
        let fallback = self.prior.fallback_name().to_string();
        self.pose *= self.prior.predicted_motion(gap).inverse();
        self.prior.last_tracked = false;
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
