//! What the window solves: its keyframes, landmarks and observations, the options, the
//! solution and the errors.

use nalgebra::{Point2, Point3};

use crate::Pose;

/// One landmark seen by one keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowObservation {
    /// The keyframe (index into [`WindowProblem::poses`]).
    pub pose: usize,
    /// The landmark (index into [`WindowProblem::landmarks`]).
    pub landmark: usize,
    /// Where it is seen in the keyframe's left image (px).
    pub left: Point2<f64>,
    /// Its column in the keyframe's right image (px), when it is stereo-matched there.
    pub right_x: Option<f64>,
}

/// What the window refines: the keyframes' poses and the landmarks, from their current values.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowProblem {
    /// Each keyframe's `T_cam_world` (world → left camera), oldest first.
    pub poses: Vec<Pose>,
    /// Each landmark in world coordinates (m).
    pub landmarks: Vec<Point3<f64>>,
    /// Every observation.
    pub observations: Vec<WindowObservation>,
    /// The first `fixed_poses` poses are held.
    pub fixed_poses: usize,
    /// Subtracted from every right-image column (observed = true + offset; px).
    pub disparity_offset_px: f64,
    /// Hold the landmarks too and adjust only the free poses (a frame localised against the
    /// window's map).
    pub hold_landmarks: bool,
}

/// How [`solve_window`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowOptions {
    /// Levenberg–Marquardt iterations at most (a rejected step counts too).
    pub max_iterations: usize,
    /// Residuals beyond this (px) are down-weighted linearly (Huber).
    pub huber_threshold_px: f64,
    /// The iterations stop when a step's largest pose or landmark change is below this
    /// (rad / m).
    pub converged_step: f64,
}

/// What [`solve_window`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSolution {
    /// The refined `T_cam_world` of each keyframe (the fixed ones unchanged).
    pub poses: Vec<Pose>,
    /// The refined landmarks.
    pub landmarks: Vec<Point3<f64>>,
    /// The robust cost (Σ Huber ρ, px²) before and after.
    pub initial_cost: f64,
    /// The robust cost after the last accepted step.
    pub final_cost: f64,
    /// Iterations taken (accepted and rejected steps).
    pub iterations: usize,
    /// Observations in front of their camera at the end (the others are left out).
    pub used_observations: usize,
}

/// Why [`solve_window`] could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WindowError {
    /// An observation names a keyframe or landmark the problem does not have.
    #[error("observation {index} names keyframe {pose} and landmark {landmark}, but the window has {poses} keyframes and {landmarks} landmarks")]
    BadIndex {
        /// The observation's index.
        index: usize,
        /// Its keyframe.
        pose: usize,
        /// Its landmark.
        landmark: usize,
        /// Keyframes in the problem.
        poses: usize,
        /// Landmarks in the problem.
        landmarks: usize,
    },
    /// A value the problem starts from is not finite.
    #[error("the window's {what} {index} is not finite")]
    NotFinite {
        /// `pose`, `landmark` or `observation`.
        what: &'static str,
        /// Its index.
        index: usize,
    },
}

/// Checks that `problem` can be linearised at all (indices in range, values finite).
pub(super) fn check(problem: &WindowProblem) -> Result<(), WindowError> {
    for (index, pose) in problem.poses.iter().enumerate() {
        let finite = pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(WindowError::NotFinite {
                what: "pose",
                index,
            });
        }
    }
    for (index, x) in problem.landmarks.iter().enumerate() {
        if !x.coords.iter().all(|v| v.is_finite()) {
            return Err(WindowError::NotFinite {
                what: "landmark",
                index,
            });
        }
    }
    for (index, o) in problem.observations.iter().enumerate() {
        if o.pose >= problem.poses.len() || o.landmark >= problem.landmarks.len() {
            return Err(WindowError::BadIndex {
                index,
                pose: o.pose,
                landmark: o.landmark,
                poses: problem.poses.len(),
                landmarks: problem.landmarks.len(),
            });
        }
        if !(o.left.x.is_finite() && o.left.y.is_finite() && o.right_x.is_none_or(f64::is_finite)) {
            return Err(WindowError::NotFinite {
                what: "observation",
                index,
            });
        }
    }
    Ok(())
}
