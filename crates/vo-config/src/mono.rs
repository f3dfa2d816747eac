//! Configuration of the monocular pipeline (the course-project report in
//! `shared/seeds/000_9b2bbdbf1b1c0374.txt`, "Locally Consistent Visual Odometry Pipeline").
//! Every default is the report's choice; each constant names the section it comes from.

use serde::{Deserialize, Serialize};

use crate::{SiftParams, Validate, Validator};

/// §2.1: the bootstrap pair (0, 6) for KITTI.
pub const REPORT_BOOTSTRAP_BASELINE_KITTI: usize = 6;
/// §2.1: the bootstrap pair (0, 6) for MALAGA.
pub const REPORT_BOOTSTRAP_BASELINE_MALAGA: usize = 6;
/// §2.1: the bootstrap pair (0, 4) for the parking sequence.
pub const REPORT_BOOTSTRAP_BASELINE_PARKING: usize = 4;
/// Not in the report: EuRoC's rectified left camera (20 Hz, a MAV at up to ~1 m/s) takes
/// KITTI's pair (0, 6), 0.3 s apart.
pub const EUROC_BOOTSTRAP_BASELINE: usize = REPORT_BOOTSTRAP_BASELINE_KITTI;
/// §2.1.1: brute-force SIFT matching with Lowe's ratio test. The report does not print the
/// ratio; 0.8 is Lowe's (2004) value.
pub const REPORT_MATCH_RATIO: f64 = 0.8;
/// §2.1.2: RANSAC confidence of the 5-point essential matrix.
pub const REPORT_ESSENTIAL_CONFIDENCE: f64 = 0.999;
/// The essential-matrix inlier threshold (px) is not in the report. The report finds the
/// bootstrap the most influential part (§3.1), and SIFT is sub-pixel, so the threshold is
/// tighter than OpenCV's 1 px (the APE of both: docs/performance.md).
pub const ESSENTIAL_THRESHOLD_PX: f64 = 0.5;
/// A new landmark must reproject within this (px) in its first and current view. Not in the
/// report; tighter than the PnP threshold because a landmark triangulated at α ≈ 1° has a
/// depth that is very sensitive to pixel error, and it biases the scale of later frames.
pub const NEW_LANDMARK_MAX_REPROJECTION_PX: f64 = 1.0;
/// §2.3: reprojection threshold (px) of `solvePnPRansac` ("we had to keep it at 2").
pub const REPORT_PNP_THRESHOLD_PX: f64 = 2.0;
/// §2.3: RANSAC confidence of the continuous pose estimation.
pub const REPORT_PNP_CONFIDENCE: f64 = 0.99999;
/// §2.4: α, the bearing angle (degrees) past which a candidate is triangulated.
pub const REPORT_TRIANGULATION_ANGLE_DEG: f64 = 1.0;
/// §3.1: below this many tracked landmarks the pipeline bootstraps again.
pub const REPORT_MIN_LANDMARKS: usize = 4;
/// §3.1: the re-bootstrap skips this many frames (its baseline).
pub const REPORT_REBOOTSTRAP_SKIP: usize = 4;
/// §2.4: SIFT runs on every frame (the report's bottleneck, §3.2 proposes every 3rd).
pub const REPORT_DETECTION_INTERVAL: usize = 1;

/// Two-view initialisation (§2.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BootstrapParams {
    /// Frames between the two bootstrap frames (6: frames 0 and 6). `None`: the dataset's
    /// report default (6 for KITTI and MALAGA, 4 for parking).
    pub baseline_frames: Option<usize>,
    /// Lowe's ratio test of the bootstrap's SIFT matches.
    pub ratio: f64,
    /// RANSAC confidence of the essential-matrix estimate, in (0, 1).
    pub essential_confidence: f64,
    /// RANSAC inlier threshold of the essential-matrix estimate (pixels).
    pub essential_threshold_px: f64,
    /// Bootstrap landmarks must reproject within this (px) in both views.
    pub max_reprojection_px: f64,
    /// Fewer essential-matrix inliers than this and the bootstrap is refused (retried later).
    pub min_inliers: usize,
}

impl Default for BootstrapParams {
    fn default() -> Self {
        Self {
            baseline_frames: None,
            ratio: REPORT_MATCH_RATIO,
            essential_confidence: REPORT_ESSENTIAL_CONFIDENCE,
            essential_threshold_px: ESSENTIAL_THRESHOLD_PX,
            max_reprojection_px: REPORT_PNP_THRESHOLD_PX,
            // Not in the report: 50 correspondences keep a P3P pose well-conditioned.
            min_inliers: 50,
        }
    }
}

impl Validate for BootstrapParams {
    fn validate(&self, v: &mut Validator) {
        if let Some(b) = self.baseline_frames {
            v.range("baseline_frames", b, 1, 1000);
        }
        v.range("ratio", self.ratio, 0.1, 1.0);
        v.range("essential_confidence", self.essential_confidence, 0.5, 1.0);
        v.range(
            "essential_threshold_px",
            self.essential_threshold_px,
            0.01,
            100.0,
        );
        v.range("max_reprojection_px", self.max_reprojection_px, 0.01, 100.0);
        v.range("min_inliers", self.min_inliers, 8, 1_000_000);
    }
}

/// KLT tracking (§2.2, §2.4: `calcOpticalFlowPyrLK`). Window and levels are not in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KltParams {
    /// Side of the square window tracked at each pyramid level (pixels).
    pub window_px: i32,
    /// Pyramid levels above the image (3: motions up to ~8× the window).
    pub max_level: i32,
    /// A track whose backward flow lands further than this (px) from where it started is
    /// dropped (forward–backward check: catches tracks that slid along an edge).
    pub max_forward_backward_px: f64,
}

impl Default for KltParams {
    fn default() -> Self {
        Self {
            window_px: 21,
            max_level: 3,
            max_forward_backward_px: 1.0,
        }
    }
}

impl Validate for KltParams {
    fn validate(&self, v: &mut Validator) {
        v.range("window_px", self.window_px, 3, 201);
        v.range("max_level", self.max_level, 0, 10);
        v.range(
            "max_forward_backward_px",
            self.max_forward_backward_px,
            0.01,
            100.0,
        );
    }
}

/// Continuous pose estimation (§2.3): `solvePnPRansac` with P3P, then a pose-only refinement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MonoPnpParams {
    /// RANSAC inlier threshold on the reprojection error (pixels).
    pub reprojection_threshold_px: f64,
    /// RANSAC confidence, in (0, 1).
    pub confidence: f64,
    /// Upper bound on RANSAC iterations (OpenCV stops once `confidence` is reached).
    pub iterations: i32,
    /// Levenberg–Marquardt on the inliers, the pose only (landmarks fixed).
    pub refine: bool,
}

impl Default for MonoPnpParams {
    fn default() -> Self {
        Self {
            reprojection_threshold_px: REPORT_PNP_THRESHOLD_PX,
            confidence: REPORT_PNP_CONFIDENCE,
            iterations: 1000,
            refine: true,
        }
    }
}

impl Validate for MonoPnpParams {
    fn validate(&self, v: &mut Validator) {
        v.range(
            "reprojection_threshold_px",
            self.reprojection_threshold_px,
            0.01,
            100.0,
        );
        v.range("confidence", self.confidence, 0.5, 1.0);
        v.range("iterations", self.iterations, 1, 1_000_000);
    }
}

/// Candidate keypoints and their triangulation (§2.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CandidateParams {
    /// α (degrees).
    pub triangulation_angle_deg: f64,
    /// A new landmark must reproject within this (px) in its first and current view.
    pub max_reprojection_px: f64,
    /// SIFT runs every this many frames (1: the report; §3.2 proposes 3).
    pub detection_interval: usize,
    /// A new SIFT keypoint this close (px) to a tracked keypoint or candidate is the same
    /// point seen again, not a new candidate.
    pub min_distance_px: f64,
    /// Cap on the candidate set (KLT time grows with it).
    pub max_candidates: usize,
}

impl Default for CandidateParams {
    fn default() -> Self {
        Self {
            triangulation_angle_deg: REPORT_TRIANGULATION_ANGLE_DEG,
            max_reprojection_px: NEW_LANDMARK_MAX_REPROJECTION_PX,
            detection_interval: REPORT_DETECTION_INTERVAL,
            min_distance_px: 5.0,
            max_candidates: 3000,
        }
    }
}

impl Validate for CandidateParams {
    fn validate(&self, v: &mut Validator) {
        v.range(
            "triangulation_angle_deg",
            self.triangulation_angle_deg,
            0.01,
            45.0,
        );
        v.range("max_reprojection_px", self.max_reprojection_px, 0.01, 100.0);
        v.range("detection_interval", self.detection_interval, 1, 1000);
        v.range("min_distance_px", self.min_distance_px, 0.0, 1000.0);
        v.range("max_candidates", self.max_candidates, 1, 10_000_000);
    }
}

/// Loss and re-initialisation (§3.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryParams {
    /// Fewer tracked landmarks (PnP inliers) than this: bootstrap again.
    pub min_landmarks: usize,
    /// The re-bootstrap's baseline in frames.
    pub skip_frames: usize,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        Self {
            min_landmarks: REPORT_MIN_LANDMARKS,
            skip_frames: REPORT_REBOOTSTRAP_SKIP,
        }
    }
}

impl Validate for RecoveryParams {
    fn validate(&self, v: &mut Validator) {
        v.range("min_landmarks", self.min_landmarks, 4, 1_000_000);
        v.range("skip_frames", self.skip_frames, 1, 1000);
    }
}

/// Everything the monocular pipeline reads.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MonoConfig {
    /// §2.1.1: SIFT detector and descriptor (OpenCV defaults).
    pub sift: SiftParams,
    /// Two-view initialisation.
    pub bootstrap: BootstrapParams,
    /// KLT tracking.
    pub klt: KltParams,
    /// Pose estimation.
    pub pnp: MonoPnpParams,
    /// Candidate keypoints and their triangulation.
    pub candidates: CandidateParams,
    /// Loss and re-initialisation.
    pub recovery: RecoveryParams,
    /// What refines the tracked poses and the map: none (the report's pipeline, the default,
    /// not written) or a sliding-window bundle adjustment (its two oldest keyframes held,
    /// which also holds the map's scale; distances in the map's units).
    #[serde(skip_serializing_if = "crate::Backend::is_none")]
    pub backend: crate::Backend,
}

impl Validate for MonoConfig {
    fn validate(&self, v: &mut Validator) {
        v.nested("sift", &self.sift);
        v.nested("bootstrap", &self.bootstrap);
        v.nested("klt", &self.klt);
        v.nested("pnp", &self.pnp);
        v.nested("candidates", &self.candidates);
        v.nested("recovery", &self.recovery);
        v.nested("backend", &self.backend);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::from_json_str;

    #[test]
    fn defaults_are_the_reports() {
        let c = MonoConfig::default();
        assert_eq!(c.bootstrap.essential_confidence, 0.999);
        assert_eq!(c.pnp.reprojection_threshold_px, 2.0);
        assert_eq!(c.pnp.confidence, 0.99999);
        assert_eq!(c.candidates.triangulation_angle_deg, 1.0);
        assert_eq!(c.candidates.detection_interval, 1);
        assert_eq!((c.recovery.min_landmarks, c.recovery.skip_frames), (4, 4));
        let mut v = Validator::new();
        c.validate(&mut v);
        assert!(v.finish("").is_ok());
    }

    #[test]
    fn json_overrides_and_key_paths() {
        let c: MonoConfig =
            from_json_str(r#"{"candidates": {"detection_interval": 3}}"#, "m.json").unwrap();
        assert_eq!(c.candidates.detection_interval, 3);
        assert_eq!(c.pnp, MonoPnpParams::default());
        let e =
            from_json_str::<MonoConfig>(r#"{"candidates": {"detection_interval": 0}}"#, "m.json")
                .unwrap_err();
        assert_eq!(e.path, "m.json: candidates.detection_interval");
        let e = from_json_str::<MonoConfig>(r#"{"pnp": {"thresh": 1}}"#, "m.json").unwrap_err();
        assert!(e.path.contains("pnp"), "{e}");
    }
}
