//! The back-end behind the front-end's frame-to-frame motion (`odometry.backend`,
//! `mono.backend`): none (the paper's pipeline), or a sliding-window bundle adjustment.

use serde::{Deserialize, Serialize};

use crate::validate::{Validate, Validator};

/// What refines the front-end's poses. Written `"none"` or `{"window": {…}}` (every key of the
/// window optional).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Backend {
    /// The front-end's poses as they are: the paper's pipeline (the default).
    #[default]
    None,
    /// A sliding-window bundle adjustment over the last keyframes (boxed: every job record
    /// holds a back-end, most of them `None`).
    Window(Box<WindowParams>),
}

impl Backend {
    /// Whether this is the default (the key is then not written, so configs and records of the
    /// paper's pipeline read as before).
    pub fn is_none(&self) -> bool {
        *self == Backend::None
    }

    /// The window's parameters, when there is one.
    pub fn window(&self) -> Option<&WindowParams> {
        match self {
            Backend::None => None,
            Backend::Window(w) => Some(w.as_ref()),
        }
    }

    /// The name records and tables give the back-end: `none` or `window`.
    pub fn name(&self) -> &'static str {
        match self {
            Backend::None => "none",
            Backend::Window(_) => "window",
        }
    }
}

/// The default Huber threshold of the window (px): the two-frame refinement's
/// (`refinement.huber_threshold_px`), as inlier feature noise on KITTI is about a pixel.
pub const DEFAULT_WINDOW_HUBER_THRESHOLD_PX: f64 = 1.0;
/// The default outlier threshold of the window (px): an observation the adjusted window
/// leaves further off takes its track out. ORB-SLAM's local bundle adjustment drops stereo
/// observations beyond χ²(3 dof, 95 %) = 7.815 at 1 px noise, √7.815 ≈ 2.8 px.
pub const DEFAULT_WINDOW_OUTLIER_THRESHOLD_PX: f64 = 3.0;
/// The default number of keyframes in the window.
pub const DEFAULT_WINDOW_KEYFRAMES: usize = 5;
/// The default Levenberg–Marquardt iterations of the window per keyframe.
pub const DEFAULT_WINDOW_ITERATIONS: usize = 3;

/// The sliding window (`backend.window`). A frame becomes a keyframe when it moved at least
/// `keyframe_translation_m` or turned `keyframe_rotation_deg` from the last keyframe, or sees
/// fewer than `keyframe_tracked_fraction` of the landmarks the last keyframe saw; the window
/// then adjusts its keyframes and their landmarks together, the oldest held. Every other frame
/// is localised against the window's landmarks (its pose alone adjusted). A frame the window
/// cannot serve keeps the front-end's pose (`window.fallback` in its record) and the window
/// starts again from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowParams {
    /// Keyframes in the window (the oldest is held: it fixes the gauge). Default
    /// [`DEFAULT_WINDOW_KEYFRAMES`].
    pub keyframes: usize,
    /// Levenberg–Marquardt iterations at most per adjustment. Default
    /// [`DEFAULT_WINDOW_ITERATIONS`].
    pub iterations: usize,
    /// Residuals beyond this (px) are down-weighted linearly (Huber).
    pub huber_threshold_px: f64,
    /// A track one of whose observations the adjusted window leaves further off than this
    /// (px, largest of left u, v and right column) is taken out of the window: it follows no
    /// static point (a moving object, a wrong match). Default
    /// [`DEFAULT_WINDOW_OUTLIER_THRESHOLD_PX`].
    pub outlier_threshold_px: f64,
    /// A new keyframe after this much translation from the last one (m).
    pub keyframe_translation_m: f64,
    /// … or this much rotation (degrees).
    pub keyframe_rotation_deg: f64,
    /// … or when the frame sees fewer than this fraction of the last keyframe's landmarks.
    pub keyframe_tracked_fraction: f64,
    /// A frame that sees fewer of the window's landmarks than this falls back to the
    /// front-end's pose.
    pub min_landmarks: usize,
    /// The adjustment takes at most this many landmarks, the longest tracks first (its cost is
    /// linear in their observations).
    pub max_landmarks: usize,
    /// A window whose pose for the frame lies further than this from the front-end's (m) is
    /// taken as diverged: the frame falls back to the front-end's pose.
    pub max_pose_jump_m: f64,
    /// … or turned further than this from it (degrees).
    pub max_pose_jump_deg: f64,
}

impl Default for WindowParams {
    fn default() -> Self {
        Self {
            keyframes: DEFAULT_WINDOW_KEYFRAMES,
            iterations: DEFAULT_WINDOW_ITERATIONS,
            huber_threshold_px: DEFAULT_WINDOW_HUBER_THRESHOLD_PX,
            outlier_threshold_px: DEFAULT_WINDOW_OUTLIER_THRESHOLD_PX,
            keyframe_translation_m: 0.5,
            keyframe_rotation_deg: 3.0,
            keyframe_tracked_fraction: 0.6,
            min_landmarks: 20,
            max_landmarks: 2000,
            max_pose_jump_m: 0.5,
            max_pose_jump_deg: 3.0,
        }
    }
}

impl Validate for WindowParams {
    fn validate(&self, v: &mut Validator) {
        v.range("keyframes", self.keyframes, 2, 50);
        v.range("iterations", self.iterations, 1, 100);
        v.range("huber_threshold_px", self.huber_threshold_px, 1e-3, 1000.0);
        v.range("outlier_threshold_px", self.outlier_threshold_px, 0.1, 1e6);
        v.range(
            "keyframe_translation_m",
            self.keyframe_translation_m,
            0.0,
            1e3,
        );
        v.range(
            "keyframe_rotation_deg",
            self.keyframe_rotation_deg,
            0.0,
            180.0,
        );
        v.range(
            "keyframe_tracked_fraction",
            self.keyframe_tracked_fraction,
            0.0,
            1.0,
        );
        v.range("min_landmarks", self.min_landmarks, 3, 1_000_000);
        v.range("max_landmarks", self.max_landmarks, 10, 10_000_000);
        v.range("max_pose_jump_m", self.max_pose_jump_m, 1e-6, 1e4);
        v.range("max_pose_jump_deg", self.max_pose_jump_deg, 1e-6, 180.0);
    }
}

impl Validate for Backend {
    fn validate(&self, v: &mut Validator) {
        if let Backend::Window(w) = self {
            v.nested("window", w.as_ref());
        }
    }
}
