//! What a job measured, as a record stores it: the per-image measurements, a VO run's
//! measurements, accuracy and series, the memory measured alone, and the record itself (the
//! job, its timing mode and its measurements). Above [`crate::job`] only.

use serde::{Deserialize, Serialize};
use vo_geometry::Pose;
use vo_vision::StageTimings;

use crate::job::{ImageJob, VoJob};

/// How a record's timings were taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Timing {
    /// One timed measurement at a time (`--exclusive-timing`).
    Exclusive,
    /// Timed while other jobs ran on the other workers.
    Concurrent,
}

/// The measurements of one frame × detector × descriptor × resolution × degradation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageMeasurement {
    /// Image width measured at (pixels).
    pub width: u32,
    /// Image height measured at (pixels).
    pub height: u32,
    /// Keypoints detected in the left image.
    pub keypoints_left: usize,
    /// Keypoints detected in the right image.
    pub keypoints_right: usize,
    /// Detection in both images (ms).
    pub detect_ms: f64,
    /// Description in both images (ms; a separate call even for native descriptors).
    pub describe_ms: f64,
    /// Stereo matching (ms).
    pub match_ms: f64,
    /// An external detector's own time for both images, as it reported it (ms): `detect_ms`
    /// minus this is the protocol's transport. Absent for the built-in detectors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external_detector_ms: Option<f64>,
    /// Left keypoints kept by the descriptor.
    pub described_left: usize,
    /// Right keypoints kept by the descriptor.
    pub described_right: usize,
    /// Stereo matches found.
    pub stereo_matches: usize,
    /// matches / left keypoints detected (the odometry's ratio).
    pub matched_ratio_detected_left: f64,
    /// matches / right keypoints detected (the paper's Table 6 "% Matched Keypoints": its
    /// values are the matches over the right image's count, here the smaller one).
    pub matched_ratio_detected_right: f64,
    /// matches / min(left, right) keypoints detected.
    pub matched_ratio_min: f64,
    /// Stereo matches consistent with the rectified model: |Δy| ≤ tolerance, and the SAD
    /// block-matching disparity within tolerance of the keypoint disparity.
    pub stereo_inliers: usize,
    /// matches − inliers.
    pub stereo_outliers: usize,
    /// inliers / matches.
    pub precision: f64,
    /// Repeatability of the degraded left image's keypoints w.r.t. the clean native left image's
    /// (Mikolajczyk–Schmid, as OpenCV's evaluateFeatureDetector), under the ground-truth map.
    pub repeatability: Option<f64>,
    /// Keypoint pairs whose regions overlap under the ground-truth map (the repeatability's numerator).
    pub correspondences: usize,
    /// Mutual nearest-neighbour descriptor matches whose regions overlap, over the visible keypoints.
    pub matching_score: Option<f64>,
    /// The matching score's numerator: correct mutual matches.
    pub correct_matches: usize,
    /// CPU time (user + system, this thread) / wall time × 100 over detection, description and
    /// matching.
    pub cpu_percent: f64,
    /// Peak resident memory of the sweep's process during the measurement (VmHWM reset when it
    /// starts, MB): process-wide, so jobs running on the other workers add to it.
    pub peak_memory_mb: Option<f64>,
    /// The job measured again alone, in a process of its own (building the extractor and the
    /// timed section: [`crate::isolated`]), for the jobs a sweep isolates (`reproduce`: Table
    /// 7's); `None` in other records and in records written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub isolated_memory: Option<IsolatedMemory>,
}

/// The memory of one job's timed section in a process of its own (MB).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IsolatedMemory {
    /// Resident size before the extractor is built: the program and the libraries loaded
    /// (OpenCV's dependencies take most of it), the frame and the prepared image pair.
    pub baseline_mb: f64,
    /// Peak resident size from then to the end of the section (VmHWM, reset at the baseline).
    pub peak_mb: f64,
    /// peak − baseline: what building the extractor, detection, description and stereo
    /// matching of the pair needed beyond the baseline (the library code they first touched
    /// included).
    pub increment_mb: f64,
}

/// The trajectory metrics of a VO run (camera-0 poses vs the ground truth).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoAccuracy {
    /// Mean relative translation error, frame to frame (m).
    pub rpe_translation_mean_m: f64,
    /// Mean relative rotation error, frame to frame (degrees).
    pub rpe_rotation_mean_deg: f64,
    /// ‖p_N − g_N‖ at the last frame as a percentage of the ground-truth path length.
    pub end_point_error_percent: f64,
    /// APE translation RMSE after SE(3) Umeyama alignment (m).
    pub ape_se3_rmse_m: f64,
    /// KITTI devkit translation error (percent); `None` without a complete segment.
    pub kitti_t_rel_percent: Option<f64>,
    /// KITTI devkit rotation error (degrees per 100 m); `None` without a complete segment.
    pub kitti_r_rel_deg_per_100m: Option<f64>,
    /// The paper's drift D(N) at the last frame (m).
    pub final_drift_m: f64,
    /// Length of the ground-truth path (m).
    pub gt_path_length_m: f64,
}

/// A full VO run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoMeasurement {
    /// Image width run at (pixels).
    pub width: u32,
    /// Image height run at (pixels).
    pub height: u32,
    /// Frames processed.
    pub frames: usize,
    /// Frames where tracking was lost.
    pub lost_frames: usize,
    /// Mean keypoints detected in the left image per frame.
    pub mean_keypoints_left: f64,
    /// Mean stereo matches per frame.
    pub mean_stereo_matches: f64,
    /// Mean PnP inliers per frame.
    pub mean_pnp_inliers: f64,
    /// Trajectory metrics; `None` without ground truth.
    pub accuracy: Option<VoAccuracy>,
    /// Median time per frame (ms).
    pub median_frame_ms: f64,
    /// CPU time / wall time × 100 over the run.
    pub cpu_percent: f64,
    /// Peak resident memory of the process during the run (MB), where it can be read.
    pub peak_memory_mb: Option<f64>,
    /// Stage timings of every frame (ms).
    pub frame_timings: Vec<StageTimings>,
    /// Per-frame trajectory series for the paper's Figures 11–14 (with ground truth).
    #[serde(default)]
    pub series: Option<VoSeries>,
    /// The seeds the run used; `None` in records written before they were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<RunSeeds>,
}

/// The seeds of a VO run, as hexadecimal text (64-bit values do not survive JSON readers that
/// parse numbers as doubles, and a mean of seeds is no statistic).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunSeeds {
    /// The RANSAC sample generator's (`odometry.pnp.seed`; `rust_p3p` only).
    pub ransac: String,
    /// The degradation noise's, for a run with a random degradation (each image's stream is
    /// keyed on it, the frame number, the repeat and the side).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub degradation_noise: Option<String>,
}

impl RunSeeds {
    /// The seeds as recorded.
    pub fn new(ransac: u64) -> Self {
        Self {
            ransac: format!("{ransac:016x}"),
            degradation_noise: None,
        }
    }

    /// With the degradation noise's seed.
    pub fn with_degradation_noise(mut self, seed: u64) -> Self {
        self.degradation_noise = Some(format!("{seed:016x}"));
        self
    }
}

/// Per-frame series of a VO run against its ground truth, in the ground plane (x, z of the
/// camera-0 frame; y points down).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoSeries {
    /// Estimated camera-0 positions (x, z), unaligned, as the paper plots them (Fig. 11).
    pub estimate_xz_m: Vec<[f64; 2]>,
    /// Ground-truth camera-0 positions (x, z) in metres.
    pub ground_truth_xz_m: Vec<[f64; 2]>,
    /// The paper's drift D(N) per frame (Fig. 12; its change per frame is Fig. 13).
    pub drift_m: Vec<f64>,
    /// Translational APE per frame after SE(3) Umeyama alignment (Fig. 14).
    pub ape_se3_m: Vec<f64>,
}

impl VoSeries {
    /// The series of an estimate paired pose by pose with the ground truth.
    pub fn compute(gt: &[Pose], est: &[Pose]) -> Result<Self, vo_metrics::MetricsError> {
        let xz = |poses: &[Pose]| {
            poses
                .iter()
                .map(|p| [p.translation.vector.x, p.translation.vector.z])
                .collect()
        };
        let alignment = vo_metrics::align(est, gt, vo_metrics::AlignMode::Se3, None)?;
        let ape = vo_metrics::ape(gt, &alignment.apply(est))?;
        Ok(Self {
            estimate_xz_m: xz(est),
            ground_truth_xz_m: xz(gt),
            drift_m: vo_metrics::paper_drift(gt, est)?,
            ape_se3_m: ape.per_frame_translation_m,
        })
    }
}

/// One measurement as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Record {
    /// A per-image measurement's record.
    Image {
        /// The job's id.
        job_id: String,
        /// Whether the timed section ran alone or beside other jobs.
        timing: Timing,
        /// The job's wall time, reading the images included (ms; the cost model's input).
        /// `None` in records written before it existed.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        wall_ms: Option<f64>,
        /// The job's peak resident memory above the process's at its start (MB), measured in a
        /// sweep of one worker (with more, the others' jobs would count); `None` otherwise.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        own_memory_mb: Option<f64>,
        /// What the job measured.
        job: ImageJob,
        /// The measurements.
        measurement: ImageMeasurement,
    },
    /// A VO run's record.
    Vo {
        /// The job's id.
        job_id: String,
        /// Whether the timed section ran alone or beside other jobs.
        timing: Timing,
        /// The job's wall time (ms); `None` in records written before it existed.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        wall_ms: Option<f64>,
        /// As for per-image jobs: the run's own peak memory in a one-worker sweep (MB).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        own_memory_mb: Option<f64>,
        /// What the job ran.
        job: VoJob,
        /// The measurements.
        measurement: VoMeasurement,
    },
}

impl Record {
    /// The detector the record measured.
    pub fn detector(&self) -> vo_config::DetectorKind {
        match self {
            Self::Image { job, .. } => job.detector,
            Self::Vo { job, .. } => job.detector,
        }
    }

    /// The id of the job measured.
    pub fn job_id(&self) -> &str {
        match self {
            Self::Image { job_id, .. } | Self::Vo { job_id, .. } => job_id,
        }
    }

    /// Sets the job's wall time (ms).
    pub fn set_wall_ms(&mut self, ms: f64) {
        match self {
            Self::Image { wall_ms, .. } | Self::Vo { wall_ms, .. } => *wall_ms = Some(ms),
        }
    }

    /// Sets the job's own peak memory (MB).
    pub fn set_own_memory_mb(&mut self, mb: f64) {
        match self {
            Self::Image { own_memory_mb, .. } | Self::Vo { own_memory_mb, .. } => {
                *own_memory_mb = Some(mb)
            }
        }
    }
}
