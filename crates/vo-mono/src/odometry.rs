//! The monocular pipeline, frame by frame (the report's §2): a Markovian state of keypoints with
//! landmarks and candidate keypoints, updated by KLT, P3P RANSAC and triangulation.

use std::time::Instant;

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};
use vo_config::{DescriptorKind, DetectorKind, DetectorParams, MonoConfig, PnpMethod, PnpParams};
use vo_dataset::GrayImage;
use vo_geometry::{PinholeCamera, Pose, StereoRig, IDENTITY_ROWS};
use vo_vision::matching::KeypointGrid;
use vo_vision::odometry::window::{Sighting, SlidingWindow, TrackId};
use vo_vision::pnp::{refine_lm, solve_pnp_ransac};
use vo_vision::{Descriptors, FeatureExtractor, Keypoint, VisionError, WindowRecord};

use crate::cv::{ratio_match, relative_motion, track};
use crate::geometry::{interpolate, reprojection_error, triangulate, world_bearing};

/// A re-bootstrap that has not found a pose after this many times its baseline starts over
/// from the current frame (the first bootstrap frame had too little texture or motion).
pub const BOOTSTRAP_RETRY_FACTOR: usize = 4;
/// Triangulated points farther than this many baselines are at (numerical) infinity: they fix
/// rotation but not translation, and their depth is mostly noise.
pub const MAX_DEPTH_BASELINES: f64 = 300.0;

/// Wall time of each stage of one frame, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MonoTimings {
    /// Reading and decoding the image.
    pub load_ms: f64,
    /// KLT of landmarks and candidates, forward and backward.
    pub klt_ms: f64,
    /// P3P RANSAC and the pose refinement.
    pub pnp_ms: f64,
    /// Triangulating candidates past the bearing-angle threshold into landmarks.
    pub triangulate_ms: f64,
    /// SIFT detection and description (0 on frames without detection).
    pub detect_ms: f64,
    /// Brute-force matching of the new SIFT features against the stored ones.
    pub match_ms: f64,
    /// Two-view initialisation (matching, essential matrix, triangulation).
    pub bootstrap_ms: f64,
    /// The sliding window's adjustment (`mono.backend: window`); absent without a back-end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_ms: Option<f64>,
    /// Everything after loading.
    pub total_ms: f64,
}

/// What the pipeline did with a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum MonoStatus {
    /// Part of a bootstrap pair: `stage` is `first` (its first frame), `between` (a frame
    /// inside the pair; its pose is `pose`) or `done` (the second frame, pose by two-view
    /// geometry).
    Bootstrap {
        /// `first`, `between` or `done`.
        stage: String,
        /// Where a `between` frame's pose came from.
        pose: String,
    },
    /// Tracked: pose by P3P RANSAC on the landmarks.
    Ok,
    /// Tracking failed; the pose came from `fallback`, and a bootstrap starts here.
    Lost {
        /// Why tracking failed.
        reason: String,
        /// Where the frame's pose came from instead.
        fallback: String,
    },
}

impl MonoStatus {
    /// Whether tracking failed on the frame.
    pub fn is_lost(&self) -> bool {
        matches!(self, Self::Lost { .. })
    }
}

/// The per-frame record of the monocular pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonoFrameRecord {
    /// The dataset's frame number.
    pub frame: usize,
    /// The frame's time (seconds).
    pub timestamp: f64,
    /// What the pipeline did with the frame.
    #[serde(flatten)]
    pub status: MonoStatus,
    /// Landmarks tracked into this frame by KLT (before PnP).
    pub tracked_landmarks: usize,
    /// Inliers of the P3P RANSAC.
    pub pnp_inliers: usize,
    /// Landmarks in the state after this frame.
    pub landmarks: usize,
    /// Candidates in the state after this frame.
    pub candidates: usize,
    /// Candidates triangulated into landmarks in this frame.
    pub new_landmarks: usize,
    /// Candidates added from this frame's SIFT features.
    pub new_candidates: usize,
    /// SIFT keypoints detected in this frame (0 when it was not a detection frame).
    pub sift_keypoints: usize,
    /// Wall time of each stage.
    pub timings: MonoTimings,
    /// What the sliding window did with a tracked frame (`mono.backend: window`); absent
    /// without a back-end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<WindowRecord>,
}

impl MonoFrameRecord {
    fn new(frame: usize, timestamp: f64, status: MonoStatus) -> Self {
        Self {
            frame,
            timestamp,
            status,
            tracked_landmarks: 0,
            pnp_inliers: 0,
            landmarks: 0,
            candidates: 0,
            new_landmarks: 0,
            new_candidates: 0,
            sift_keypoints: 0,
            timings: MonoTimings::default(),
            window: None,
        }
    }
}

/// A keypoint with its landmark (world frame).
#[derive(Debug, Clone, Copy)]
struct Landmark {
    pixel: Point2<f64>,
    world: Point3<f64>,
    /// Its track in the sliding window (numbered when the landmark enters the state).
    track: TrackId,
}

/// A candidate keypoint: where it is now, and its first observation (pixel and camera pose).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    pixel: Point2<f64>,
    first_pixel: Point2<f64>,
    first_w_from_c: Pose,
}

/// The first frame of a pending bootstrap.
struct PendingBootstrap {
    first_index: usize,
    keypoints: Vec<Keypoint>,
    descriptors: Descriptors,
    /// Index of the frame to try the two-view geometry on.
    target_index: usize,
    baseline_frames: usize,
    /// The initial bootstrap interpolates the poses of the frames in between; a re-bootstrap
    /// gives them constant velocity (they are reported as lost).
    initial: bool,
}

/// Scale of a bootstrap baseline.
#[derive(Debug, Clone)]
pub enum ScaleSource {
    /// The first baseline is 1; re-bootstraps take theirs from the last velocity (the
    /// monocular convention; evaluate with Sim(3) alignment).
    Unit,
    /// Every bootstrap baseline takes its length from these ground-truth poses (indexed like
    /// the frames): the common, clearly non-monocular, option.
    GroundTruth(Vec<Pose>),
}

/// Monocular VO: feed frames in order (`process`), read one pose per frame (`poses`).
pub struct MonoOdometry {
    config: MonoConfig,
    camera: PinholeCamera,
    baseline_frames: usize,
    scale: ScaleSource,
    sift: FeatureExtractor,
    pending: Option<PendingBootstrap>,
    landmarks: Vec<Landmark>,
    candidates: Vec<Candidate>,
    /// The SIFT features of the last detection frame (§2.4: new candidates are the current
    /// features they do not match).
    stored: Option<Descriptors>,
    prev_image: Option<GrayImage>,
    /// `w_from_c` of every frame processed so far.
    poses: Vec<Pose>,
    /// `prev⁻¹ · cur` of the last tracked pair.
    velocity: Option<Pose>,
    frames_since_detection: usize,
    bootstraps: usize,
    count: usize,
    /// The sliding window behind the tracking (`mono.backend: window`).
    window: Option<SlidingWindow>,
    /// The next landmark's track (numbered with or without a window, so both run the same
    /// code).
    next_track: TrackId,
}

impl MonoOdometry {
    /// `baseline_frames`: the initial bootstrap pair is frames 0 and `baseline_frames` (the
    /// config's value when set, else this).
    pub fn new(
        config: MonoConfig,
        camera: PinholeCamera,
        default_baseline_frames: usize,
        scale: ScaleSource,
    ) -> Result<Self, VisionError> {
        let params = DetectorParams {
            sift: config.sift.clone(),
            ..DetectorParams::default()
        };
        let sift = FeatureExtractor::new(DetectorKind::Sift, DescriptorKind::Sift, &params)?;
        let baseline_frames = config
            .bootstrap
            .baseline_frames
            .unwrap_or(default_baseline_frames)
            .max(1);
        let window = config.backend.window().map(|_| SlidingWindow::monocular());
        Ok(Self {
            config,
            camera,
            baseline_frames,
            scale,
            sift,
            pending: None,
            landmarks: Vec::new(),
            candidates: Vec::new(),
            stored: None,
            prev_image: None,
            poses: Vec::new(),
            velocity: None,
            frames_since_detection: 0,
            bootstraps: 0,
            count: 0,
            window,
            next_track: 0,
        })
    }

    /// Camera poses (`w_from_c`, the first frame the world) of the frames processed so far.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// The estimated poses, consuming the state.
    pub fn into_poses(self) -> Vec<Pose> {
        self.poses
    }

    /// The landmarks after the last frame: each one's pixel in that frame and its world
    /// point; the frame's new ones (`MonoFrameRecord::new_landmarks`) come last.
    pub fn landmarks(&self) -> impl ExactSizeIterator<Item = (Point2<f64>, Point3<f64>)> + '_ {
        self.landmarks.iter().map(|l| (l.pixel, l.world))
    }

    /// The candidates' pixels in the last frame.
    pub fn candidates(&self) -> impl ExactSizeIterator<Item = Point2<f64>> + '_ {
        self.candidates.iter().map(|c| c.pixel)
    }

    /// Bootstraps that succeeded (1 on a run that never lost track).
    pub fn bootstraps(&self) -> usize {
        self.bootstraps
    }

    /// A new landmark's track.
    fn new_track(&mut self) -> TrackId {
        self.next_track += 1;
        self.next_track - 1
    }

    fn constant_velocity(&self) -> Pose {
        match (self.poses.last(), self.velocity) {
            (Some(p), Some(v)) => p * v,
            (Some(p), None) => *p,
            (None, _) => Pose::identity(),
        }
    }

    /// A frame whose image could not be read: constant velocity, state kept.
    pub fn skip_frame(&mut self, frame: usize, timestamp: f64, reason: String) -> MonoFrameRecord {
        let pose = self.constant_velocity();
        self.poses.push(pose);
        self.count += 1;
        if let Some(p) = &mut self.pending {
            if p.target_index < self.count {
                p.target_index = self.count;
            }
        }
        let mut r = MonoFrameRecord::new(
            frame,
            timestamp,
            MonoStatus::Lost {
                reason,
                fallback: "constant velocity".into(),
            },
        );
        self.fill_counts(&mut r);
        r
    }

    fn fill_counts(&self, r: &mut MonoFrameRecord) {
        r.landmarks = self.landmarks.len();
        r.candidates = self.candidates.len();
    }

    /// Processes the next frame.
    pub fn process(
        &mut self,
        frame: usize,
        timestamp: f64,
        image: &GrayImage,
    ) -> Result<MonoFrameRecord, VisionError> {
        let start = Instant::now();
        let index = self.count;
        let mut record = if self.count == 0 {
            self.start_bootstrap(index, image, Pose::identity(), true, &mut None)?;
            self.poses.push(Pose::identity());
            MonoFrameRecord::new(
                frame,
                timestamp,
                MonoStatus::Bootstrap {
                    stage: "first".into(),
                    pose: "identity (the world frame)".into(),
                },
            )
        } else if self.pending.is_some() {
            self.bootstrap_step(frame, timestamp, index, image)?
        } else {
            self.track_frame(frame, timestamp, index, image)?
        };
        self.count += 1;
        self.prev_image = Some(image.clone());
        self.fill_counts(&mut record);
        record.timings.total_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(record)
    }

    fn start_bootstrap(
        &mut self,
        index: usize,
        image: &GrayImage,
        _pose: Pose,
        initial: bool,
        detect_ms: &mut Option<f64>,
    ) -> Result<(), VisionError> {
        let t = Instant::now();
        let (keypoints, descriptors) = self.sift.detect_and_describe(image)?;
        *detect_ms = Some(t.elapsed().as_secs_f64() * 1e3);
        let baseline_frames = if initial {
            self.baseline_frames
        } else {
            self.config.recovery.skip_frames
        };
        self.pending = Some(PendingBootstrap {
            first_index: index,
            keypoints,
            descriptors,
            target_index: index + baseline_frames,
            baseline_frames,
            initial,
        });
        self.landmarks.clear();
        self.candidates.clear();
        self.stored = None;
        Ok(())
    }

    fn bootstrap_step(
        &mut self,
        frame: usize,
        timestamp: f64,
        index: usize,
        image: &GrayImage,
    ) -> Result<MonoFrameRecord, VisionError> {
        let Some(pending) = self.pending.as_ref() else {
            return Err(VisionError::MonoState("no pending bootstrap"));
        };
        let between_status = |initial: bool| MonoStatus::Bootstrap {
            stage: "between".into(),
            pose: if initial {
                "interpolated between the bootstrap pair".into()
            } else {
                "constant velocity".into()
            },
        };
        if index < pending.target_index {
            let initial = pending.initial;
            // Placeholder for the initial pair (replaced by interpolation once it completes).
            let pose = self.constant_velocity();
            self.poses.push(pose);
            return Ok(MonoFrameRecord::new(
                frame,
                timestamp,
                between_status(initial),
            ));
        }
        let t = Instant::now();
        let outcome = self.try_bootstrap(index, image)?;
        let bootstrap_ms = t.elapsed().as_secs_f64() * 1e3;
        let mut record = match outcome {
            Some(pose) => {
                self.bootstraps += 1;
                let Some(pending) = self.pending.take() else {
                    return Err(VisionError::MonoState("no pending bootstrap"));
                };
                if pending.initial {
                    let first = self.poses[pending.first_index];
                    let span = (index - pending.first_index) as f64;
                    for k in pending.first_index + 1..index {
                        let s = (k - pending.first_index) as f64 / span;
                        self.poses[k] = interpolate(&first, &pose, s);
                    }
                }
                let steps = (index - pending.first_index).max(1) as f64;
                let per_frame = interpolate(
                    &Pose::identity(),
                    &(self.poses[pending.first_index].inverse() * pose),
                    1.0 / steps,
                );
                self.velocity = Some(per_frame);
                self.poses.push(pose);
                self.frames_since_detection = 0;
                let mut r = MonoFrameRecord::new(
                    frame,
                    timestamp,
                    MonoStatus::Bootstrap {
                        stage: "done".into(),
                        pose: "two-view geometry (5-point essential matrix, recoverPose)".into(),
                    },
                );
                r.new_landmarks = self.landmarks.len();
                r.new_candidates = self.candidates.len();
                r
            }
            None => {
                // Not enough: widen the baseline by a frame, or start over from here.
                let Some(p) = self.pending.as_mut() else {
                    return Err(VisionError::MonoState("no pending bootstrap"));
                };
                let initial = p.initial;
                let give_up = index - p.first_index >= BOOTSTRAP_RETRY_FACTOR * p.baseline_frames;
                p.target_index = index + 1;
                let pose = self.constant_velocity();
                self.poses.push(pose);
                if give_up {
                    // The poses of the abandoned pair stay at their placeholders.
                    let mut ms = None;
                    self.start_bootstrap(index, image, pose, false, &mut ms)?;
                    if let Some(p) = self.pending.as_mut() {
                        p.initial = initial;
                    }
                }
                MonoFrameRecord::new(frame, timestamp, between_status(initial))
            }
        };
        record.timings.bootstrap_ms = bootstrap_ms;
        Ok(record)
    }

    /// The two-view initialisation (§2.1) between the pending first frame and `image`. On
    /// success the state holds the new landmarks and candidates and the returned pose is the
    /// current camera's `w_from_c`.
    fn try_bootstrap(
        &mut self,
        index: usize,
        image: &GrayImage,
    ) -> Result<Option<Pose>, VisionError> {
        let Some(pending) = self.pending.as_ref() else {
            return Ok(None);
        };
        let params = self.config.bootstrap.clone();
        let (kps1, desc1) = self.sift.detect_and_describe(image)?;
        let matches = ratio_match(&desc1, &pending.descriptors, params.ratio)?;
        let pts0: Vec<Point2<f64>> = matches
            .iter()
            .map(|&(_, t)| px(&pending.keypoints[t]))
            .collect();
        let pts1: Vec<Point2<f64>> = matches.iter().map(|&(q, _)| px(&kps1[q])).collect();
        let Some(motion) = relative_motion(
            &pts0,
            &pts1,
            &self.camera,
            params.essential_confidence,
            params.essential_threshold_px,
        )?
        else {
            return Ok(None);
        };
        if motion.inliers.len() < params.min_inliers {
            return Ok(None);
        }
        let first_index = pending.first_index;
        let w_from_c0 = self.poses[first_index];
        let scale = match &self.scale {
            ScaleSource::GroundTruth(gt) if index < gt.len() && first_index < gt.len() => {
                (gt[index].translation.vector - gt[first_index].translation.vector).norm()
            }
            _ if self.bootstraps == 0 => 1.0,
            // Re-bootstraps continue the scale of the last tracked motion.
            _ => self
                .velocity
                .map(|v| v.translation.vector.norm() * (index - first_index) as f64)
                .filter(|s| *s > 0.0)
                .unwrap_or(1.0),
        };
        let mut c1_from_c0 = motion.c1_from_c0;
        c1_from_c0.translation.vector *= scale;
        let c0_from_w = w_from_c0.inverse();
        let c1_from_w = c1_from_c0 * c0_from_w;
        let w_from_c1 = c1_from_w.inverse();
        let mut landmarks = Vec::new();
        let mut used = vec![false; kps1.len()];
        for &i in &motion.inliers {
            let (a, b) = (pts0[i], pts1[i]);
            let Some(x) = triangulate(&self.camera, &c0_from_w, &a, &c1_from_w, &b) else {
                continue;
            };
            let ok = [(&c0_from_w, &a), (&c1_from_w, &b)].iter().all(|(p, q)| {
                reprojection_error(&self.camera, p, &x, q)
                    .is_some_and(|e| e <= params.max_reprojection_px)
            }) && (c0_from_w * x).z < MAX_DEPTH_BASELINES * scale;
            if ok {
                landmarks.push(Landmark {
                    pixel: b,
                    world: x,
                    track: 0,
                });
                used[matches[i].0] = true;
            }
        }
        if landmarks.len() < params.min_inliers {
            return Ok(None);
        }
        // Without parallax (the camera stood still or only turned) the essential matrix's
        // translation is noise: wait for more motion (the caller widens the baseline).
        let mut parallax: Vec<f64> = motion
            .inliers
            .iter()
            .map(|&i| {
                let a = world_bearing(&self.camera, &w_from_c0, &pts0[i]);
                let b = world_bearing(&self.camera, &w_from_c1, &pts1[i]);
                a.dot(&b).clamp(-1.0, 1.0).acos()
            })
            .collect();
        parallax.sort_by(f64::total_cmp);
        let median = parallax.get(parallax.len() / 2).copied().unwrap_or(0.0);
        if median < self.config.candidates.triangulation_angle_deg.to_radians() {
            return Ok(None);
        }
        self.landmarks = landmarks;
        for i in 0..self.landmarks.len() {
            self.landmarks[i].track = self.new_track();
        }
        // The second frame's other features start as candidates (§2.4).
        self.candidates.clear();
        let grid_pts: Vec<(f32, f32)> = self
            .landmarks
            .iter()
            .map(|l| (l.pixel.x as f32, l.pixel.y as f32))
            .collect();
        let fresh: Vec<Point2<f64>> = kps1
            .iter()
            .enumerate()
            .filter(|(i, _)| !used[*i])
            .map(|(_, k)| px(k))
            .collect();
        self.add_candidates(&fresh, &grid_pts, image, &w_from_c1);
        self.stored = Some(desc1);
        Ok(Some(w_from_c1))
    }

    /// Adds `fresh` pixels as candidates first seen now, skipping those near `occupied`.
    fn add_candidates(
        &mut self,
        fresh: &[Point2<f64>],
        occupied: &[(f32, f32)],
        image: &GrayImage,
        w_from_c: &Pose,
    ) -> usize {
        let p = &self.config.candidates;
        let r = p.min_distance_px as f32;
        let grid = KeypointGrid::new(occupied, image.width, image.height, r.max(8.0));
        let mut added = 0;
        let mut added_pts: Vec<(f32, f32)> = Vec::new();
        for q in fresh {
            if self.candidates.len() >= p.max_candidates {
                break;
            }
            let (x, y) = (q.x as f32, q.y as f32);
            let mut near = false;
            grid.for_each_near(x, y, r, |i| {
                let (dx, dy) = (occupied[i].0 - x, occupied[i].1 - y);
                near |= dx * dx + dy * dy < r * r;
            });
            // Several SIFT keypoints at one place (different orientations) are one candidate.
            near |= added_pts.iter().rev().take(8).any(|&(ax, ay)| {
                let (dx, dy) = (ax - x, ay - y);
                dx * dx + dy * dy < r * r
            });
            if near {
                continue;
            }
            added_pts.push((x, y));
            self.candidates.push(Candidate {
                pixel: *q,
                first_pixel: *q,
                first_w_from_c: *w_from_c,
            });
            added += 1;
        }
        added
    }

    /// Continuous operation (§2.2–2.4).
    fn track_frame(
        &mut self,
        frame: usize,
        timestamp: f64,
        index: usize,
        image: &GrayImage,
    ) -> Result<MonoFrameRecord, VisionError> {
        let mut timings = MonoTimings::default();
        let Some(prev) = self.prev_image.as_ref() else {
            return Err(VisionError::MonoState("tracking without a previous image"));
        };
        // §2.2 and §2.4: KLT of landmarks and candidates from the previous frame, in one call.
        let t = Instant::now();
        let mut pts: Vec<Point2<f64>> = self.landmarks.iter().map(|l| l.pixel).collect();
        pts.extend(self.candidates.iter().map(|c| c.pixel));
        let tracked = track(prev, image, &pts, &self.config.klt)?;
        let n_land = self.landmarks.len();
        let mut landmarks = Vec::with_capacity(n_land);
        for (l, p) in self.landmarks.iter().zip(&tracked[..n_land]) {
            if let Some(p) = p {
                landmarks.push(Landmark { pixel: *p, ..*l });
            }
        }
        let mut candidates = Vec::with_capacity(self.candidates.len());
        for (c, p) in self.candidates.iter().zip(&tracked[n_land..]) {
            if let Some(p) = p {
                candidates.push(Candidate { pixel: *p, ..*c });
            }
        }
        timings.klt_ms = t.elapsed().as_secs_f64() * 1e3;
        let tracked_landmarks = landmarks.len();

        // §2.3: P3P in RANSAC, then refinement of the pose only.
        let t = Instant::now();
        let world: Vec<Point3<f64>> = landmarks.iter().map(|l| l.world).collect();
        let pixels: Vec<Point2<f64>> = landmarks.iter().map(|l| l.pixel).collect();
        let pnp = PnpParams {
            method: PnpMethod::P3p,
            iterations: self.config.pnp.iterations,
            reprojection_threshold_px: self.config.pnp.reprojection_threshold_px,
            confidence: self.config.pnp.confidence,
            ..PnpParams::default()
        };
        let solution = solve_pnp_ransac(&world, &pixels, &self.camera, &pnp, None)?;
        let min = self.config.recovery.min_landmarks;
        let solved = solution.filter(|s| s.inliers.len() >= min);
        let Some(solution) = solved else {
            // §3.1: too few landmarks; bootstrap again from here.
            let pose = self.constant_velocity();
            self.poses.push(pose);
            let mut ms = None;
            self.start_bootstrap(index, image, pose, false, &mut ms)?;
            let mut r = MonoFrameRecord::new(
                frame,
                timestamp,
                MonoStatus::Lost {
                    reason: format!(
                        "{tracked_landmarks} landmarks tracked, fewer than {min} PnP inliers"
                    ),
                    fallback: "constant velocity; bootstrapping again".into(),
                },
            );
            r.tracked_landmarks = tracked_landmarks;
            timings.detect_ms = ms.unwrap_or(0.0);
            r.timings = timings;
            r.window = self.window.as_mut().map(SlidingWindow::lose);
            return Ok(r);
        };
        let inlier_world: Vec<Point3<f64>> = solution.inliers.iter().map(|&i| world[i]).collect();
        let inlier_pixels: Vec<Point2<f64>> = solution.inliers.iter().map(|&i| pixels[i]).collect();
        let mut c_from_w = solution.pose;
        if self.config.pnp.refine {
            if let Some(p) = refine_lm(&inlier_world, &inlier_pixels, &self.camera, &c_from_w)? {
                c_from_w = p;
            }
        }
        // The state keeps the inliers only: outliers are KLT drift or bad landmarks.
        let thr = self.config.pnp.reprojection_threshold_px;
        let landmarks: Vec<Landmark> = landmarks
            .into_iter()
            .filter(|l| {
                reprojection_error(&self.camera, &c_from_w, &l.world, &l.pixel)
                    .is_some_and(|e| e <= thr)
            })
            .collect();
        let pnp_inliers = solution.inliers.len();
        let w_from_c = c_from_w.inverse();
        timings.pnp_ms = t.elapsed().as_secs_f64() * 1e3;

        // The sliding window: the pose and the map adjusted over the last keyframes.
        let mut landmarks = landmarks;
        let mut window_record = None;
        let (c_from_w, w_from_c) = match (&mut self.window, self.config.backend.window()) {
            (Some(window), Some(params)) => {
                let t = Instant::now();
                let sightings: Vec<Sighting> = landmarks
                    .iter()
                    .map(|l| Sighting {
                        track: l.track,
                        left: l.pixel,
                        right_x: None,
                        start: l.world,
                    })
                    .collect();
                let camera = StereoRig {
                    camera: self.camera,
                    baseline: 0.0,
                    width: image.width,
                    height: image.height,
                    left_offset_in_cam0: [0.0; 3],
                    left_rotation_in_cam0: IDENTITY_ROWS,
                };
                let outcome = window.step(index, w_from_c, &sightings, &[], params, &camera);
                for l in &mut landmarks {
                    if let Some(x) = window.landmark(l.track) {
                        l.world = x;
                    }
                }
                timings.window_ms = Some(t.elapsed().as_secs_f64() * 1e3);
                window_record = Some(outcome.record);
                (outcome.pose.inverse(), outcome.pose)
            }
            _ => (c_from_w, w_from_c),
        };

        // §2.4: candidates whose bearing turned by more than α become landmarks.
        let t = Instant::now();
        let alpha = self.config.candidates.triangulation_angle_deg.to_radians();
        let max_err = self.config.candidates.max_reprojection_px;
        let mut kept = Vec::with_capacity(candidates.len());
        let mut new_landmarks = 0;
        for c in candidates {
            let a = world_bearing(&self.camera, &c.first_w_from_c, &c.first_pixel);
            let b = world_bearing(&self.camera, &w_from_c, &c.pixel);
            let angle = a.dot(&b).clamp(-1.0, 1.0).acos();
            if angle <= alpha {
                kept.push(c);
                continue;
            }
            let c0_from_w = c.first_w_from_c.inverse();
            let good = triangulate(
                &self.camera,
                &c0_from_w,
                &c.first_pixel,
                &c_from_w,
                &c.pixel,
            )
            .filter(|x| {
                [(&c0_from_w, &c.first_pixel), (&c_from_w, &c.pixel)]
                    .iter()
                    .all(|(p, q)| {
                        reprojection_error(&self.camera, p, x, q).is_some_and(|e| e <= max_err)
                    })
            });
            // Past α but inconsistent: a bad track, dropped.
            if let Some(x) = good {
                landmarks.push(Landmark {
                    pixel: c.pixel,
                    world: x,
                    track: self.new_track(),
                });
                new_landmarks += 1;
            }
        }
        self.landmarks = landmarks;
        self.candidates = kept;
        timings.triangulate_ms = t.elapsed().as_secs_f64() * 1e3;

        // §2.4 / §3.2: new candidates from SIFT, every `detection_interval` frames.
        self.frames_since_detection += 1;
        let mut new_candidates = 0;
        let mut sift_keypoints = 0;
        if self.frames_since_detection >= self.config.candidates.detection_interval {
            self.frames_since_detection = 0;
            let t = Instant::now();
            let (kps, desc) = self.sift.detect_and_describe(image)?;
            timings.detect_ms = t.elapsed().as_secs_f64() * 1e3;
            sift_keypoints = kps.len();
            let t = Instant::now();
            let mut matched = vec![false; kps.len()];
            if let Some(stored) = &self.stored {
                for (q, _) in ratio_match(&desc, stored, self.config.bootstrap.ratio)? {
                    matched[q] = true;
                }
            }
            timings.match_ms = t.elapsed().as_secs_f64() * 1e3;
            let fresh: Vec<Point2<f64>> = kps
                .iter()
                .zip(&matched)
                .filter(|(_, m)| !**m)
                .map(|(k, _)| px(k))
                .collect();
            let occupied: Vec<(f32, f32)> = self
                .landmarks
                .iter()
                .map(|l| l.pixel)
                .chain(self.candidates.iter().map(|c| c.pixel))
                .map(|p| (p.x as f32, p.y as f32))
                .collect();
            new_candidates = self.add_candidates(&fresh, &occupied, image, &w_from_c);
            self.stored = Some(desc);
        }

        if let Some(last) = self.poses.last() {
            self.velocity = Some(last.inverse() * w_from_c);
        }
        self.poses.push(w_from_c);
        let mut r = MonoFrameRecord::new(frame, timestamp, MonoStatus::Ok);
        r.tracked_landmarks = tracked_landmarks;
        r.pnp_inliers = pnp_inliers;
        r.new_landmarks = new_landmarks;
        r.new_candidates = new_candidates;
        r.sift_keypoints = sift_keypoints;
        r.timings = timings;
        r.window = window_record;
        Ok(r)
    }
}

fn px(k: &Keypoint) -> Point2<f64> {
    Point2::new(f64::from(k.x), f64::from(k.y))
}
