//! The sliding window behind the front-end (`odometry.backend: window`): the last keyframes,
//! the landmarks they observe, and a frame's pose adjusted against them
//! ([`vo_geometry::window`] solves).
//!
//! Landmarks are the front-end's tracks: a kept stereo feature takes the track of the
//! reference feature it was matched to as a motion inlier, or starts one. A frame becomes a
//! keyframe by the rule of [`WindowParams`]; the window then adjusts every keyframe but the
//! oldest and every landmark seen twice or more. Any other frame is localised: its pose
//! alone is adjusted against the window's landmarks. A frame the window cannot serve keeps the
//! front-end's pose and the window starts again from the next tracked frame.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet, VecDeque};

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};
use vo_config::WindowParams;
use vo_geometry::window::{
    observation_errors, solve_window, WindowObservation, WindowOptions, WindowProblem,
    WindowSolution,
};
use vo_geometry::{Pose, StereoRig};

use super::record::{WindowFallback, WindowRecord, WindowStep};

/// A track's identity: the same physical point across the frames that matched it.
pub type TrackId = u64;

/// A feature's place on its track: the track, and where the track's point lies from the
/// feature in the left image (px). A track follows the point its first sighting saw; KLT
/// follows the feature detected in the frame before, which lies a little off that point, so
/// the offset carries the difference from frame to frame and the window's observations of a
/// track stay on one point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackPoint {
    /// The track.
    pub track: TrackId,
    /// The track's point minus the feature's (px).
    pub offset_px: nalgebra::Vector2<f64>,
}

/// The window's adjustment stops when its largest step is below this (rad / m): far below
/// what the reprojection noise resolves.
const CONVERGED_STEP: f64 = 1e-6;

/// A frame's sighting of a track: where it is seen (right column already corrected by the
/// frame's disparity offset, observed = true + offset), and a position to start the landmark
/// from when the window does not have it yet (world coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// The track.
    pub track: TrackId,
    /// Where it is seen in the left image (px).
    pub left: Point2<f64>,
    /// Its right-image column, corrected by the frame's disparity offset (`None`: not
    /// stereo-matched, or a monocular camera).
    pub right_x: Option<f64>,
    /// Where the landmark starts when the window does not have it yet (world, m).
    pub start: Point3<f64>,
}

/// A keyframe: where its left camera is (`T_cam_world`) and what it saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Keyframe {
    frame: usize,
    t_cam_world: Pose,
    sightings: Vec<KeyframeSighting>,
}

/// What a keyframe keeps of a [`Sighting`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct KeyframeSighting {
    track: TrackId,
    left: Point2<f64>,
    right_x: Option<f64>,
}

/// The window's state, carried between frames (and in checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlidingWindow {
    keyframes: VecDeque<Keyframe>,
    /// Each track's landmark (world, m). A BTreeMap: the problem's order, hence its sums, must
    /// not depend on a hash seed.
    landmarks: BTreeMap<TrackId, Point3<f64>>,
    next_track: TrackId,
    /// Tracks an adjustment found off their landmark (a moving object, a wrong match): their
    /// later sightings are ignored. Only tracks the last frame continued are kept here.
    #[serde(default)]
    rejected: BTreeSet<TrackId>,
    /// The oldest keyframes held (the gauge): 1 for stereo, whose baseline gives the scale;
    /// 2 for a monocular window, where they also hold the scale.
    #[serde(default = "one")]
    held_keyframes: usize,
}

fn one() -> usize {
    1
}

/// What the window made of a frame: its world pose (`T_world_cam`) and its record.
pub struct WindowOutcome {
    /// The frame's pose (`T_world_cam`): the window's, or the front-end's on a fallback.
    pub pose: Pose,
    /// What the window did.
    pub record: WindowRecord,
}

impl SlidingWindow {
    /// An empty window for a stereo rig (the oldest keyframe held).
    pub fn stereo() -> Self {
        Self {
            keyframes: VecDeque::new(),
            landmarks: BTreeMap::new(),
            next_track: 0,
            rejected: BTreeSet::new(),
            held_keyframes: 1,
        }
    }

    /// An empty window for a monocular camera (the two oldest keyframes held: they fix the
    /// scale too).
    pub fn monocular() -> Self {
        Self {
            held_keyframes: 2,
            ..Self::stereo()
        }
    }

    /// The landmark of `track` in the window (world), when the window has it.
    pub fn landmark(&self, track: TrackId) -> Option<Point3<f64>> {
        self.landmarks.get(&track).copied()
    }

    /// A new track's identity.
    pub fn new_track(&mut self) -> TrackId {
        let id = self.next_track;
        self.next_track += 1;
        id
    }

    /// The front-end lost a frame: its tracks end, so the window ends with them.
    pub fn lose(&mut self) -> WindowRecord {
        self.keyframes.clear();
        self.landmarks.clear();
        self.fallback_record(
            WindowFallback::LostFrame,
            "the front-end lost the frame".into(),
            0,
        )
    }

    /// Adjusts a tracked frame's pose: `front_end_pose` (`T_world_cam`) is the front-end's,
    /// `tracked` the frame's sightings of tracks it continued, `fresh` those of tracks it
    /// starts (as keyframe observations only).
    pub fn step(
        &mut self,
        frame: usize,
        front_end_pose: Pose,
        tracked: &[Sighting],
        fresh: &[Sighting],
        params: &WindowParams,
        rig: &StereoRig,
    ) -> WindowOutcome {
        let t_cam_world = front_end_pose.inverse();
        // A rejected track stays rejected while the front-end continues it.
        if !self.rejected.is_empty() {
            let continued: HashSet<TrackId> = tracked.iter().map(|s| s.track).collect();
            self.rejected.retain(|t| continued.contains(t));
        }
        let kept: Vec<Sighting>;
        let tracked = if self.rejected.is_empty() {
            tracked
        } else {
            kept = tracked
                .iter()
                .filter(|s| !self.rejected.contains(&s.track))
                .copied()
                .collect();
            &kept
        };
        let Some(last) = self.keyframes.back() else {
            self.restart(frame, t_cam_world, tracked, fresh);
            return WindowOutcome {
                pose: front_end_pose,
                record: self.record(WindowStep::Anchor, 0),
            };
        };
        let seen: Vec<&Sighting> = tracked
            .iter()
            .filter(|s| self.landmarks.contains_key(&s.track))
            .collect();
        if seen.len() < params.min_landmarks {
            let reason = format!(
                "the frame saw {} of the window's landmarks, fewer than {}",
                seen.len(),
                params.min_landmarks
            );
            self.restart(frame, t_cam_world, tracked, fresh);
            return self.fall_back(front_end_pose, WindowFallback::TooFewLandmarks, reason, 0);
        }
        let moved = last.t_cam_world * front_end_pose;
        let last_tracks: HashSet<TrackId> = last.sightings.iter().map(|s| s.track).collect();
        let still_seen = seen
            .iter()
            .filter(|s| last_tracks.contains(&s.track))
            .count();
        let keyframe = moved.translation.vector.norm() >= params.keyframe_translation_m
            || moved.rotation.angle().to_degrees() >= params.keyframe_rotation_deg
            || (still_seen as f64) < params.keyframe_tracked_fraction * last_tracks.len() as f64;
        let options = WindowOptions {
            max_iterations: params.iterations,
            huber_threshold_px: params.huber_threshold_px,
            converged_step: CONVERGED_STEP,
        };
        if keyframe {
            self.adjust_with_keyframe(frame, front_end_pose, tracked, fresh, params, rig, &options)
        } else {
            self.localise(
                frame,
                front_end_pose,
                tracked,
                fresh,
                &seen,
                params,
                rig,
                &options,
            )
        }
    }

    /// Adds the frame as a keyframe (dropping the oldest beyond `params.keyframes`) and adjusts
    /// the window.
    #[allow(clippy::too_many_arguments)]
    fn adjust_with_keyframe(
        &mut self,
        frame: usize,
        front_end_pose: Pose,
        tracked: &[Sighting],
        fresh: &[Sighting],
        params: &WindowParams,
        rig: &StereoRig,
        options: &WindowOptions,
    ) -> WindowOutcome {
        let t_cam_world = front_end_pose.inverse();
        self.push_keyframe(frame, t_cam_world, tracked, fresh);
        while self.keyframes.len() > params.keyframes {
            self.keyframes.pop_front();
        }
        self.forget_unobserved();
        // Landmarks seen by one keyframe only constrain nothing yet. In track order, so the
        // problem (and its sums) do not depend on a hash seed.
        let mut all: Vec<TrackId> = self
            .keyframes
            .iter()
            .flat_map(|k| k.sightings.iter().map(|s| s.track))
            .collect();
        all.sort_unstable();
        // (count, track) of every landmark seen twice or more.
        let mut seen_twice: Vec<(usize, TrackId)> = Vec::new();
        for run in all.chunk_by(|a, b| a == b) {
            if run.len() >= 2 {
                seen_twice.push((run.len(), run[0]));
            }
        }
        // At most `max_landmarks`, the longest tracks first (the oldest among equals): the
        // cost is linear in the observations, and long tracks are what ties the window.
        if seen_twice.len() > params.max_landmarks {
            seen_twice.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
            seen_twice.truncate(params.max_landmarks);
        }
        let mut twice: Vec<TrackId> = seen_twice.into_iter().map(|(_, t)| t).collect();
        twice.sort_unstable();
        let index: HashMap<TrackId, usize> =
            twice.iter().enumerate().map(|(i, &t)| (t, i)).collect();
        let problem = WindowProblem {
            poses: self.keyframes.iter().map(|k| k.t_cam_world).collect(),
            landmarks: twice.iter().map(|t| self.landmarks[t]).collect(),
            observations: self.observations(&index),
            fixed_poses: self.held_keyframes,
            disparity_offset_px: 0.0,
            hold_landmarks: false,
        };
        let seen = tracked
            .iter()
            .filter(|s| index.contains_key(&s.track))
            .count();
        let attempt = |problem: &WindowProblem| -> Result<(WindowSolution, Pose), String> {
            let solution = solve_window(problem, rig, options).map_err(|e| e.to_string())?;
            let newest = *solution.poses.last().expect("the frame's keyframe");
            match divergence(&solution, &newest, &t_cam_world, params) {
                Some(reason) => Err(reason),
                None => Ok((solution, newest)),
            }
        };
        // An adjustment that found outliers is made again without them, from the same start:
        // the first one's poses were pulled by them.
        let mut problem = problem;
        let mut outcome = attempt(&problem);
        let mut outliers = BTreeSet::new();
        if let Ok((solution, _)) = &outcome {
            outliers = outlier_tracks(
                &problem,
                &observation_errors(&problem, solution, rig),
                &twice,
                params.outlier_threshold_px,
            );
            if !outliers.is_empty() {
                problem
                    .observations
                    .retain(|o| !outliers.contains(&twice[o.landmark]));
                outcome = attempt(&problem);
            }
        }
        let (solution, newest) = match outcome {
            Ok(adjusted) => adjusted,
            Err(reason) => {
                self.restart(frame, t_cam_world, tracked, fresh);
                return self.fall_back(front_end_pose, WindowFallback::Diverged, reason, seen);
            }
        };
        for (k, pose) in self.keyframes.iter_mut().zip(&solution.poses) {
            k.t_cam_world = *pose;
        }
        for (t, x) in twice.iter().zip(&solution.landmarks) {
            self.landmarks.insert(*t, *x);
        }
        let rejected = outliers.len();
        self.take_out(outliers);
        // Landmarks the keyframe starts (seen once) take their place from the adjusted pose.
        let moved = newest.inverse() * t_cam_world;
        for s in tracked.iter().chain(fresh) {
            if !index.contains_key(&s.track) {
                if let Some(x) = self.landmarks.get_mut(&s.track) {
                    *x = moved * *x;
                }
            }
        }
        let mut outcome = self.adjusted(
            WindowStep::Keyframe,
            &solution,
            newest,
            &t_cam_world,
            seen,
            &problem,
        );
        outcome.record.rejected_tracks = rejected;
        outcome
    }

    /// Adjusts the frame's pose alone against the window's landmarks.
    #[allow(clippy::too_many_arguments)]
    fn localise(
        &mut self,
        frame: usize,
        front_end_pose: Pose,
        tracked: &[Sighting],
        fresh: &[Sighting],
        seen: &[&Sighting],
        params: &WindowParams,
        rig: &StereoRig,
        options: &WindowOptions,
    ) -> WindowOutcome {
        let t_cam_world = front_end_pose.inverse();
        let problem = WindowProblem {
            poses: vec![t_cam_world],
            landmarks: seen.iter().map(|s| self.landmarks[&s.track]).collect(),
            observations: seen
                .iter()
                .enumerate()
                .map(|(i, s)| WindowObservation {
                    pose: 0,
                    landmark: i,
                    left: s.left,
                    right_x: s.right_x,
                })
                .collect(),
            fixed_poses: 0,
            disparity_offset_px: 0.0,
            hold_landmarks: true,
        };
        let solution = match solve_window(&problem, rig, options) {
            Ok(s) => s,
            Err(e) => {
                self.restart(frame, t_cam_world, tracked, fresh);
                return self.fall_back(
                    front_end_pose,
                    WindowFallback::Diverged,
                    e.to_string(),
                    seen.len(),
                );
            }
        };
        let pose = solution.poses[0];
        if let Some(reason) = divergence(&solution, &pose, &t_cam_world, params) {
            self.restart(frame, t_cam_world, tracked, fresh);
            return self.fall_back(front_end_pose, WindowFallback::Diverged, reason, seen.len());
        }
        self.adjusted(
            WindowStep::Localised,
            &solution,
            pose,
            &t_cam_world,
            seen.len(),
            &problem,
        )
    }

    /// The outcome of an accepted adjustment whose pose for the frame is `t_cam_world`.
    fn adjusted(
        &self,
        step: WindowStep,
        solution: &WindowSolution,
        t_cam_world: Pose,
        front_end: &Pose,
        seen: usize,
        problem: &WindowProblem,
    ) -> WindowOutcome {
        let pose = t_cam_world.inverse();
        let mut record = self.record(step, seen);
        record.observations = problem.observations.len();
        record.iterations = solution.iterations;
        record.initial_cost = solution.initial_cost;
        record.final_cost = solution.final_cost;
        record.correction_m =
            (pose.translation.vector - front_end.inverse().translation.vector).norm();
        WindowOutcome { pose, record }
    }

    /// The frame keeps the front-end's pose.
    fn fall_back(
        &self,
        front_end_pose: Pose,
        fallback: WindowFallback,
        reason: String,
        seen: usize,
    ) -> WindowOutcome {
        WindowOutcome {
            pose: front_end_pose,
            record: self.fallback_record(fallback, reason, seen),
        }
    }

    /// A record of `step` with the window's size.
    fn record(&self, step: WindowStep, seen: usize) -> WindowRecord {
        WindowRecord {
            step,
            fallback: None,
            reason: None,
            keyframes: self.keyframes.len(),
            landmarks_seen: seen,
            observations: 0,
            iterations: 0,
            initial_cost: 0.0,
            final_cost: 0.0,
            correction_m: 0.0,
            rejected_tracks: 0,
        }
    }

    /// The record of a frame that kept the front-end's pose.
    fn fallback_record(
        &self,
        fallback: WindowFallback,
        reason: String,
        seen: usize,
    ) -> WindowRecord {
        WindowRecord {
            fallback: Some(fallback),
            reason: Some(reason),
            ..self.record(WindowStep::Fallback, seen)
        }
    }

    /// The window starts again with the frame as its only (held) keyframe.
    fn restart(
        &mut self,
        frame: usize,
        t_cam_world: Pose,
        tracked: &[Sighting],
        fresh: &[Sighting],
    ) {
        self.keyframes.clear();
        self.landmarks.clear();
        self.push_keyframe(frame, t_cam_world, tracked, fresh);
    }

    /// Appends a keyframe and starts the landmarks it sees first.
    fn push_keyframe(
        &mut self,
        frame: usize,
        t_cam_world: Pose,
        tracked: &[Sighting],
        fresh: &[Sighting],
    ) {
        let mut sightings = Vec::with_capacity(tracked.len() + fresh.len());
        for s in tracked.iter().chain(fresh) {
            self.landmarks.entry(s.track).or_insert(s.start);
            sightings.push(KeyframeSighting {
                track: s.track,
                left: s.left,
                right_x: s.right_x,
            });
        }
        self.keyframes.push_back(Keyframe {
            frame,
            t_cam_world,
            sightings,
        });
    }

    /// Takes `tracks` out of the window; their later sightings are ignored.
    fn take_out(&mut self, tracks: BTreeSet<TrackId>) {
        if tracks.is_empty() {
            return;
        }
        for k in &mut self.keyframes {
            k.sightings.retain(|s| !tracks.contains(&s.track));
        }
        for t in &tracks {
            self.landmarks.remove(t);
        }
        self.rejected.extend(tracks);
    }

    /// Drops the landmarks no keyframe in the window sees any more.
    fn forget_unobserved(&mut self) {
        let observed: HashSet<TrackId> = self
            .keyframes
            .iter()
            .flat_map(|k| k.sightings.iter().map(|s| s.track))
            .collect();
        self.landmarks.retain(|t, _| observed.contains(t));
    }

    /// Every keyframe's sightings of the landmarks in `index`, as the problem's observations.
    fn observations(&self, index: &HashMap<TrackId, usize>) -> Vec<WindowObservation> {
        let mut out = Vec::new();
        for (p, k) in self.keyframes.iter().enumerate() {
            for s in &k.sightings {
                if let Some(&landmark) = index.get(&s.track) {
                    out.push(WindowObservation {
                        pose: p,
                        landmark,
                        left: s.left,
                        right_x: s.right_x,
                    });
                }
            }
        }
        out
    }
}

/// The tracks (`tracks[landmark]`) an observation of which is `errors_px` more than
/// `threshold_px` off, or behind its camera (`None`): they follow something else than one
/// static point.
fn outlier_tracks(
    problem: &WindowProblem,
    errors_px: &[Option<f64>],
    tracks: &[TrackId],
    threshold_px: f64,
) -> BTreeSet<TrackId> {
    problem
        .observations
        .iter()
        .zip(errors_px)
        // NaN is an outlier too.
        .filter(|(_, error)| error.is_none_or(|e| e.is_nan() || e > threshold_px))
        .map(|(o, _)| tracks[o.landmark])
        .collect()
}

/// Why an adjustment is not taken: its cost rose or is not finite, or its pose for the frame
/// lies beyond the configured bounds from the front-end's.
fn divergence(
    solution: &WindowSolution,
    t_cam_world: &Pose,
    front_end: &Pose,
    params: &WindowParams,
) -> Option<String> {
    if !(solution.final_cost.is_finite() && solution.final_cost <= solution.initial_cost) {
        return Some(format!(
            "the adjustment's cost went from {:.3} to {:.3}",
            solution.initial_cost, solution.final_cost
        ));
    }
    let jump = t_cam_world.inverse() * front_end;
    let metres = jump.translation.vector.norm();
    let degrees = jump.rotation.angle().to_degrees();
    let finite = metres.is_finite() && degrees.is_finite();
    if !finite || metres > params.max_pose_jump_m || degrees > params.max_pose_jump_deg {
        return Some(format!(
            "the window put the frame {metres:.3} m and {degrees:.3}° from the front-end's pose \
             (bounds {} m, {}°)",
            params.max_pose_jump_m, params.max_pose_jump_deg
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use vo_geometry::{PinholeCamera, IDENTITY_ROWS};

    fn rig() -> StereoRig {
        StereoRig {
            camera: PinholeCamera {
                fx: 700.0,
                fy: 700.0,
                cx: 620.0,
                cy: 188.0,
            },
            baseline: 0.54,
            width: 1241,
            height: 376,
            left_offset_in_cam0: [0.0; 3],
            left_rotation_in_cam0: IDENTITY_ROWS,
        }
    }

    /// A grid of world points ahead of a car driving along z, 1 m a frame.
    fn world() -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for i in 0..20 {
            for j in 0..8 {
                let z = 20.0 + 3.0 * i as f64;
                points.push(Point3::new(
                    -12.0 + 3.0 * j as f64 + 0.1 * i as f64,
                    -2.0 + 0.5 * (j % 4) as f64,
                    z,
                ));
            }
        }
        points
    }

    /// `T_world_cam` of frame `f`: 1 m forward a frame, turning slowly.
    fn truth(f: usize) -> Pose {
        Pose::from_parts(
            Translation3::new(0.0, 0.0, f as f64),
            UnitQuaternion::from_euler_angles(0.0, 0.002 * f as f64, 0.0),
        )
    }

    /// Exact sightings of every world point (track = its index) from `pose`.
    fn sightings(pose: &Pose, world: &[Point3<f64>], rig: &StereoRig) -> Vec<Sighting> {
        world
            .iter()
            .enumerate()
            .filter_map(|(i, x)| {
                let y = pose.inverse() * x;
                let left = rig.camera.project(&y)?;
                Some(Sighting {
                    track: i as TrackId,
                    left: Point2::new(left.x, left.y),
                    right_x: Some(rig.camera.fx * (y.x - rig.baseline) / y.z + rig.camera.cx),
                    start: *x,
                })
            })
            .collect()
    }

    fn error_m(a: &Pose, b: &Pose) -> f64 {
        (a.translation.vector - b.translation.vector).norm()
    }

    #[test]
    fn keyframes_pull_a_biased_front_end_back_to_the_observations() {
        let rig = rig();
        let world = world();
        let params = WindowParams::default();
        let mut window = SlidingWindow::stereo();
        for f in 0..8 {
            // The front-end is 5 cm off in x per frame since the first (drift).
            let biased = truth(f) * Pose::translation(0.05 * f as f64, 0.0, 0.0);
            let seen = sightings(&truth(f), &world, &rig);
            let out = window.step(f, biased, &seen, &[], &params, &rig);
            let expected = if f == 0 {
                WindowStep::Anchor
            } else {
                WindowStep::Keyframe
            };
            assert_eq!(out.record.step, expected, "frame {f}: {:?}", out.record);
            assert!(
                error_m(&out.pose, &truth(f)) < 1e-3,
                "frame {f}: {}",
                error_m(&out.pose, &truth(f))
            );
            if f > 0 {
                assert!(
                    out.record.final_cost < out.record.initial_cost,
                    "{:?}",
                    out.record
                );
                assert!(
                    out.record.correction_m > 0.04 * f as f64,
                    "{:?}",
                    out.record
                );
            }
            assert!(out.record.keyframes <= params.keyframes);
        }
    }

    /// Points on a car changing lanes at 0.3 m a frame, sighted as tracks like the static ones
    /// (the front-end's RANSAC let them through): the adjustment finds them off their
    /// landmarks, takes their tracks out and keeps them out while they are continued.
    #[test]
    fn tracks_on_a_moving_object_are_taken_out_and_stay_out() {
        let rig = rig();
        let world = world();
        let params = WindowParams::default();
        let car: Vec<Point3<f64>> = (0..12)
            .map(|i| Point3::new(3.0 + 0.3 * (i % 4) as f64, 0.5, 15.0 + 0.5 * (i / 4) as f64))
            .collect();
        let car_track = |i: usize| (world.len() + i) as TrackId;
        let mut window = SlidingWindow::stereo();
        let mut rejected = 0;
        for f in 0..8 {
            let mut seen = sightings(&truth(f), &world, &rig);
            let moved: Vec<Point3<f64>> = car
                .iter()
                .map(|x| x + nalgebra::Vector3::new(0.3 * f as f64, 0.0, 0.0))
                .collect();
            for (mut s, i) in sightings(&truth(f), &moved, &rig).into_iter().zip(0..) {
                s.track = car_track(i);
                seen.push(s);
            }
            let out = window.step(f, truth(f), &seen, &[], &params, &rig);
            assert!(out.record.fallback.is_none(), "frame {f}: {:?}", out.record);
            rejected += out.record.rejected_tracks;
            // The first adjustment with the car in it (frame 1) finds its tracks and is made
            // again without them: without that second pass frame 1 was 0.197 m off.
            assert!(
                error_m(&out.pose, &truth(f)) < 1e-3,
                "frame {f}: {}",
                error_m(&out.pose, &truth(f))
            );
            if f >= 1 {
                assert!(
                    (0..car.len()).all(|i| window.landmark(car_track(i)).is_none()),
                    "frame {f}: the car's tracks are out"
                );
            }
        }
        assert_eq!(rejected, car.len(), "each car track is taken out once");
        assert!(window.landmark(0).is_some(), "static points stay");
    }

    #[test]
    fn a_frame_that_hardly_moves_is_localised_against_the_window() {
        let rig = rig();
        let world = world();
        let params = WindowParams::default();
        let mut window = SlidingWindow::stereo();
        let still = truth(0);
        window.step(
            0,
            still,
            &sightings(&still, &world, &rig),
            &[],
            &params,
            &rig,
        );
        for f in 1..5 {
            let nudged = still * Pose::translation(0.0, 0.01 * f as f64, 0.0);
            let out = window.step(
                f,
                nudged,
                &sightings(&still, &world, &rig),
                &[],
                &params,
                &rig,
            );
            assert_eq!(out.record.step, WindowStep::Localised, "{:?}", out.record);
            assert!(
                error_m(&out.pose, &still) < 1e-6,
                "{}",
                error_m(&out.pose, &still)
            );
            assert_eq!(out.record.keyframes, 1);
        }
    }

    #[test]
    fn a_lost_frame_ends_the_window_and_the_next_tracked_frame_anchors_it_again() {
        let rig = rig();
        let world = world();
        let params = WindowParams::default();
        let mut window = SlidingWindow::stereo();
        for f in 0..3 {
            window.step(
                f,
                truth(f),
                &sightings(&truth(f), &world, &rig),
                &[],
                &params,
                &rig,
            );
        }
        let lost = window.lose();
        assert_eq!(
            (lost.step, lost.fallback),
            (WindowStep::Fallback, Some(WindowFallback::LostFrame))
        );
        let off = truth(4) * Pose::translation(0.2, 0.0, 0.0);
        let out = window.step(
            4,
            off,
            &sightings(&truth(4), &world, &rig),
            &[],
            &params,
            &rig,
        );
        assert_eq!(out.record.step, WindowStep::Anchor);
        assert_eq!(out.pose, off, "the anchor keeps the front-end's pose");
    }

    #[test]
    fn too_few_landmarks_keep_the_front_end_pose_and_restart_the_window() {
        let rig = rig();
        let world = world();
        let params = WindowParams::default();
        let mut window = SlidingWindow::stereo();
        window.step(
            0,
            truth(0),
            &sightings(&truth(0), &world, &rig),
            &[],
            &params,
            &rig,
        );
        let few: Vec<Sighting> = sightings(&truth(1), &world, &rig)
            .into_iter()
            .take(params.min_landmarks - 1)
            .collect();
        let front_end = truth(1) * Pose::translation(0.1, 0.0, 0.0);
        let out = window.step(1, front_end, &few, &[], &params, &rig);
        assert_eq!(
            out.record.fallback,
            Some(WindowFallback::TooFewLandmarks),
            "{:?}",
            out.record
        );
        assert_eq!(out.pose, front_end);
        assert!(
            out.record
                .reason
                .as_deref()
                .is_some_and(|r| r.contains("fewer than 20")),
            "{:?}",
            out.record
        );
        assert_eq!(
            out.record.keyframes, 1,
            "the window starts again from the frame"
        );
        assert_eq!(
            window.landmarks.len(),
            params.min_landmarks - 1,
            "its landmarks only"
        );
    }

    #[test]
    fn a_window_that_jumps_beyond_the_bound_keeps_the_front_end_pose() {
        let rig = rig();
        let world = world();
        let params = WindowParams::default();
        let mut window = SlidingWindow::stereo();
        window.step(
            0,
            truth(0),
            &sightings(&truth(0), &world, &rig),
            &[],
            &params,
            &rig,
        );
        // The observations say frame 1 is where the truth is; the front-end is 2 m off.
        let front_end = truth(1) * Pose::translation(2.0, 0.0, 0.0);
        let out = window.step(
            1,
            front_end,
            &sightings(&truth(1), &world, &rig),
            &[],
            &params,
            &rig,
        );
        assert_eq!(
            out.record.fallback,
            Some(WindowFallback::Diverged),
            "{:?}",
            out.record
        );
        assert_eq!(out.pose, front_end);
        assert!(
            out.record
                .reason
                .as_deref()
                .is_some_and(|r| r.contains("bounds 0.5 m")),
            "{:?}",
            out.record
        );
        assert!(out.pose.translation.vector.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn non_finite_sightings_fall_back_instead_of_writing_nan() {
        let rig = rig();
        let world = world();
        let params = WindowParams::default();
        let mut window = SlidingWindow::stereo();
        window.step(
            0,
            truth(0),
            &sightings(&truth(0), &world, &rig),
            &[],
            &params,
            &rig,
        );
        let mut seen = sightings(&truth(1), &world, &rig);
        seen[3].left.x = f64::NAN;
        let out = window.step(1, truth(1), &seen, &[], &params, &rig);
        assert_eq!(
            out.record.fallback,
            Some(WindowFallback::Diverged),
            "{:?}",
            out.record
        );
        assert!(
            out.record
                .reason
                .as_deref()
                .is_some_and(|r| r.contains("not finite")),
            "{:?}",
            out.record
        );
        assert_eq!(out.pose, truth(1));
        let text = serde_json::to_string(&out.record).unwrap();
        assert!(!text.contains("NaN") && !text.contains("null"), "{text}");
    }

    #[test]
    fn the_oldest_keyframes_leave_and_their_landmarks_with_them() {
        let rig = rig();
        let world = world();
        let params = WindowParams {
            keyframes: 3,
            ..WindowParams::default()
        };
        let mut window = SlidingWindow::stereo();
        for f in 0..6 {
            let out = window.step(
                f,
                truth(f),
                &sightings(&truth(f), &world, &rig),
                &[],
                &params,
                &rig,
            );
            assert!(out.record.keyframes <= 3);
        }
        assert_eq!(window.keyframes.len(), 3);
        assert_eq!(window.keyframes.front().map(|k| k.frame), Some(3));
        let seen: HashSet<TrackId> = window
            .keyframes
            .iter()
            .flat_map(|k| k.sightings.iter().map(|s| s.track))
            .collect();
        assert!(window.landmarks.keys().all(|t| seen.contains(t)));
    }
}
