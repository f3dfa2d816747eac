//! The stereo odometry's configuration: matching in the right image, matching in time, motion
//! estimation. Defaults are chosen for rectified automotive stereo (KITTI); each says why.

use serde::{Deserialize, Serialize};

use crate::{Backend, DescriptorKind, DetectorKind, DetectorParams, Validate, Validator};

/// Lowe's ratio test threshold (Lowe 2004 uses 0.8: it rejects 90 % of false matches while
/// losing under 5 % of correct ones).
pub const DEFAULT_RATIO: f64 = 0.8;

/// The temporal matcher's ratio threshold (see [`TemporalMatchParams::ratio`]).
pub const TEMPORAL_RATIO: f64 = 0.9;

/// Default of [`TemporalMatchParams::retry_radius_factor`]: 20 px → 60 px, a yaw step of
/// 5°/frame at the image centre.
pub const DEFAULT_RETRY_RADIUS_FACTOR: f64 = 3.0;

/// Default of [`TemporalMatchParams::weak_tracking_fraction`]: well tracked frames keep several
/// times as many of the reference's features as inliers (measured: docs/performance.md).
pub const DEFAULT_WEAK_TRACKING_FRACTION: f64 = 0.1;

/// Default of [`PnpParams::max_translation_per_frame_m`]: 10 m in 0.1 s is 360 km/h.
pub const DEFAULT_MAX_TRANSLATION_PER_FRAME_M: f64 = 10.0;

/// The RANSAC seed of `pnp.seed` when a config gives none: `vo_geometry::ransac`'s own default
/// (a test in vo-vision holds them equal), so runs without a seed are the runs made before the
/// key existed.
pub const DEFAULT_PNP_SEED: u64 = 0x5EED_0F9A_45AC;

/// The seed of trial `trial` of a job whose base seed is `base`: trial 0 runs with `base` itself
/// (a single-trial sweep is the run made before trials existed), later trials with a splitmix64
/// finalisation of `base` and the trial index, so neighbouring trials get unrelated streams.
pub fn trial_seed(base: u64, trial: u32) -> u64 {
    if trial == 0 {
        return base;
    }
    // splitmix64's increment and finaliser (Steele, Lea and Flood, OOPSLA 2014).
    let mut z = base.wrapping_add(u64::from(trial).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Default of [`RefinementParams::huber_threshold_px`]: inlier feature noise on KITTI is about
/// a pixel.
pub const DEFAULT_HUBER_THRESHOLD_PX: f64 = 1.0;

/// Default of [`RefinementParams::max_iterations`]: the PnP start is close, so a few suffice.
pub const DEFAULT_REFINEMENT_MAX_ITERATIONS: usize = 10;

/// Default of [`RefinementParams::reselection_iterations`]: 2 instead of running to
/// convergence (about 6) leave the results unchanged at a fraction of the cost
/// (docs/performance.md).
pub const DEFAULT_RESELECTION_ITERATIONS: usize = 2;

/// Default of [`RefinementParams::reselection_threshold_px`]: the RANSAC inlier threshold's
/// 2 px, on both images.
pub const DEFAULT_RESELECTION_THRESHOLD_PX: f64 = 2.0;

/// Default of [`KltRefinementParams::max_correction_px`].
pub const DEFAULT_KLT_MAX_CORRECTION_PX: f64 = 2.0;

/// Default of [`KltRefinementParams::max_iterations`]: most points converge early and the rest
/// need the iterations, so a lower cap saves little and costs accuracy (measured:
/// docs/performance.md).
pub const DEFAULT_KLT_MAX_ITERATIONS: u32 = 20;

/// Default of [`KltRefinementParams::converged_px`]: OpenCV's `calcOpticalFlowPyrLK` default
/// criterion.
pub const DEFAULT_KLT_CONVERGED_PX: f64 = 0.01;

/// Default of [`RefinementParams::converged_step`]: 10 µm per frame is three orders of magnitude
/// below the per-frame error on KITTI (about a centimetre); a tighter bound ran every iteration
/// for nothing (docs/performance.md).
pub const DEFAULT_REFINEMENT_CONVERGED_STEP: f64 = 1e-5;

/// Default of [`OffsetLearningParams::prior_sigma_px`]: a rectification off by more would show
/// as visible row errors.
pub const DEFAULT_OFFSET_PRIOR_SIGMA_PX: f64 = 0.2;

/// Default of [`OffsetLearningParams::frame_sigma_px`]: weak, so the frame's data decides.
pub const DEFAULT_OFFSET_FRAME_SIGMA_PX: f64 = 0.5;

/// Default of [`OffsetLearningParams::held_sigma_px`]: practically fixed.
pub const DEFAULT_OFFSET_HELD_SIGMA_PX: f64 = 1e-4;

/// Default of [`OffsetLearningParams::forgetting`]: a memory of about 100 frames, so a slowly
/// changing offset (temperature) is followed.
pub const DEFAULT_OFFSET_FORGETTING: f64 = 0.99;

/// Default of [`OffsetLearningParams::warmup_frames`]: by then the running σ (about 0.02 px on
/// synthetic data) is well below a frame's own (about 0.06 px), and holding δ fixed costs the
/// motion nothing.
pub const DEFAULT_OFFSET_WARMUP_FRAMES: usize = 10;

/// Stereo matching: the right-image candidates of a left keypoint lie in a band about its row,
/// at a positive disparity below a maximum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StereoMatchParams {
    /// Lowe's ratio test: a match is kept when its distance is below this times the second best's.
    pub ratio: f64,
    /// Half-height of the epipolar band (px). Rectified KITTI rows agree to well under a pixel,
    /// but detectors quantise positions to a pixel and pyramid levels scale that.
    pub max_row_difference_px: f64,
    /// Smallest disparity accepted (px): 0.5 px at KITTI's fB ≈ 380 px·m is 760 m.
    pub min_disparity_px: f64,
    /// Largest disparity (px): 250 px at KITTI's fB is 1.5 m, nearer than any road scene point.
    pub max_disparity_px: f64,
    /// Keep a match only if the left keypoint is also the best match of its right keypoint.
    pub left_right_check: bool,
    /// Refine each disparity to sub-pixel precision by block matching along the row (`true`),
    /// or take it from the matched keypoints' positions (`false`). Not set (the default, not
    /// written): block matching unless the detector localises its keypoints to sub-pixel
    /// itself ([`DetectorKind::localises_sub_pixel`]: KAZE, AKAZE, SIFT); see
    /// [`OdometryConfig::refines_disparity_by_block_matching`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub subpixel: Option<bool>,
    /// Added to every measured disparity (px): a calibration correction for a rig whose
    /// rectification leaves a constant disparity error. 0 trusts the calibration.
    pub disparity_offset_px: f64,
    /// Learn a further constant disparity offset from the sequence itself, jointly with the
    /// motion (two-frame bundle adjustment), and correct depths by it.
    pub estimate_disparity_offset: bool,
    /// How the offset is learnt (written only when not all default).
    #[serde(skip_serializing_if = "OffsetLearningParams::is_default")]
    pub offset_learning: OffsetLearningParams,
}

impl Default for StereoMatchParams {
    fn default() -> Self {
        Self {
            ratio: DEFAULT_RATIO,
            max_row_difference_px: 2.0,
            min_disparity_px: 0.5,
            max_disparity_px: 250.0,
            left_right_check: true,
            subpixel: None,
            disparity_offset_px: 0.0,
            estimate_disparity_offset: true,
            offset_learning: OffsetLearningParams::default(),
        }
    }
}

impl Validate for StereoMatchParams {
    fn validate(&self, v: &mut Validator) {
        v.range("ratio", self.ratio, 0.01, 1.0);
        v.range(
            "max_row_difference_px",
            self.max_row_difference_px,
            0.0,
            100.0,
        );
        v.range("min_disparity_px", self.min_disparity_px, 0.0, 10_000.0);
        v.range(
            "max_disparity_px",
            self.max_disparity_px,
            self.min_disparity_px,
            10_000.0,
        );
        v.nested("offset_learning", &self.offset_learning);
    }
}

/// The learnt disparity offset (`stereo.estimate_disparity_offset`): the information-weighted
/// mean of the frames' estimates and a prior at the configured `disparity_offset_px`, older
/// frames fading out. During the first `warmup_frames` the motion is adjusted with δ free under
/// the running estimate; afterwards δ is held at it. Omitted from written configs when all
/// default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffsetLearningParams {
    /// σ (px) of the prior at the configured offset. Default [`DEFAULT_OFFSET_PRIOR_SIGMA_PX`].
    pub prior_sigma_px: f64,
    /// σ (px) that regularises each frame's own estimate towards the running one. Default
    /// [`DEFAULT_OFFSET_FRAME_SIGMA_PX`].
    pub frame_sigma_px: f64,
    /// σ (px) that holds δ at the running value while a pose is estimated after the warm-up.
    /// Default [`DEFAULT_OFFSET_HELD_SIGMA_PX`].
    pub held_sigma_px: f64,
    /// Per-frame decay of the accumulated evidence (1: never forget). Default
    /// [`DEFAULT_OFFSET_FORGETTING`].
    pub forgetting: f64,
    /// Frames over which the pose is adjusted with δ free under the running estimate (0: no
    /// warm start). Default [`DEFAULT_OFFSET_WARMUP_FRAMES`].
    pub warmup_frames: usize,
}

impl Default for OffsetLearningParams {
    fn default() -> Self {
        Self {
            prior_sigma_px: DEFAULT_OFFSET_PRIOR_SIGMA_PX,
            frame_sigma_px: DEFAULT_OFFSET_FRAME_SIGMA_PX,
            held_sigma_px: DEFAULT_OFFSET_HELD_SIGMA_PX,
            forgetting: DEFAULT_OFFSET_FORGETTING,
            warmup_frames: DEFAULT_OFFSET_WARMUP_FRAMES,
        }
    }
}

impl OffsetLearningParams {
    /// Whether every value is the default (the block is then not written).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl Validate for OffsetLearningParams {
    fn validate(&self, v: &mut Validator) {
        v.range("prior_sigma_px", self.prior_sigma_px, 1e-6, 100.0);
        v.range("frame_sigma_px", self.frame_sigma_px, 1e-6, 100.0);
        v.range("held_sigma_px", self.held_sigma_px, 1e-9, 100.0);
        v.range("forgetting", self.forgetting, 0.0, 1.0);
        v.range("warmup_frames", self.warmup_frames, 0, 1_000_000);
    }
}

/// Matching the previous frame's triangulated features against the current left image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TemporalMatchParams {
    /// Looser than the stereo ratio: the small search window already excludes most
    /// look-alikes, and RANSAC removes the rest (measured: docs/performance.md).
    pub ratio: f64,
    /// Search radius about the position the motion prior predicts (px). A constant-velocity
    /// prior at 10 Hz is off by a few pixels in a car, and a wider window admits more
    /// look-alikes that fail the ratio test (the radius chosen: docs/performance.md).
    pub search_radius_px: f64,
    /// Search radius when there is no prior (first frame, after a loss): one frame of KITTI
    /// driving moves near points by up to about 150 px.
    pub search_radius_without_prior_px: f64,
    /// Refine each match's current position to sub-pixel with KLT from the reference image.
    pub subpixel: bool,
    /// When tracking with the prior's window fails or is weak, it is retried once in a window
    /// this many times larger (capped at `search_radius_without_prior_px`); 1 retries in the
    /// same window. Default [`DEFAULT_RETRY_RADIUS_FACTOR`] (3: 20 px → 60 px, a yaw step of
    /// 5°/frame at the image centre). Not the wide window at once: with hundreds of candidates
    /// per feature the ratio test passes more look-alikes. Written only when not the default.
    #[serde(skip_serializing_if = "is_default_retry_radius_factor")]
    pub retry_radius_factor: f64,
    /// A motion supported by fewer inliers than this fraction of the reference's features is
    /// suspect and is checked by the wider search, in [0, 1] (0: only a failed motion is
    /// retried). Default [`DEFAULT_WEAK_TRACKING_FRACTION`] (0.1: well tracked frames keep
    /// several times as many; docs/performance.md). Written only when not the default.
    #[serde(skip_serializing_if = "is_default_weak_tracking_fraction")]
    pub weak_tracking_fraction: f64,
}

fn is_default_retry_radius_factor(v: &f64) -> bool {
    *v == DEFAULT_RETRY_RADIUS_FACTOR
}

fn is_default_weak_tracking_fraction(v: &f64) -> bool {
    *v == DEFAULT_WEAK_TRACKING_FRACTION
}

impl Default for TemporalMatchParams {
    fn default() -> Self {
        Self {
            ratio: TEMPORAL_RATIO,
            search_radius_px: 20.0,
            search_radius_without_prior_px: 200.0,
            subpixel: true,
            retry_radius_factor: DEFAULT_RETRY_RADIUS_FACTOR,
            weak_tracking_fraction: DEFAULT_WEAK_TRACKING_FRACTION,
        }
    }
}

impl Validate for TemporalMatchParams {
    fn validate(&self, v: &mut Validator) {
        v.range("ratio", self.ratio, 0.01, 1.0);
        v.range("search_radius_px", self.search_radius_px, 1.0, 10_000.0);
        v.range(
            "search_radius_without_prior_px",
            self.search_radius_without_prior_px,
            1.0,
            10_000.0,
        );
        v.range("retry_radius_factor", self.retry_radius_factor, 1.0, 100.0);
        v.range(
            "weak_tracking_fraction",
            self.weak_tracking_fraction,
            0.0,
            1.0,
        );
    }
}

/// The PnP solver inside RANSAC. Serialised names: `iterative`, `epnp`, `p3p`, `ap3p`,
/// `sqpnp` (OpenCV's `solvePnPRansac` with that `SOLVEPNP_*` flag) and `rust_p3p`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PnpMethod {
    /// OpenCV's Levenberg–Marquardt (`SOLVEPNP_ITERATIVE`).
    Iterative,
    /// OpenCV's EPnP (`SOLVEPNP_EPNP`).
    Epnp,
    /// OpenCV's P3P (`SOLVEPNP_P3P`).
    P3p,
    /// OpenCV's AP3P (`SOLVEPNP_AP3P`).
    Ap3p,
    /// OpenCV's SQPnP (`SOLVEPNP_SQPNP`).
    Sqpnp,
    /// Not OpenCV: `vo_geometry::ransac` (Lambda Twist P3P samples, MSAC scoring, a fixed
    /// seed, Gauss–Newton on the winner's inliers), with the same iterations, threshold and
    /// confidence.
    #[serde(rename = "rust_p3p")]
    RustP3p,
}

/// Motion estimation: RANSAC PnP, then refinement on the inliers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PnpParams {
    /// `rust_p3p` by default: `vo_geometry::ransac` (Lambda Twist P3P samples, MSAC scoring,
    /// Gauss–Newton on the inliers), as accurate as OpenCV's SQPnP path at a fraction of its
    /// cost. The OpenCV names run `solvePnPRansac`, whose samples are solved by EPnP on 5
    /// points unless P3P/AP3P is chosen, with this solver fit to all inliers at the end;
    /// `sqpnp` is the cheaper final fit there than OpenCV's default ITERATIVE
    /// (Levenberg–Marquardt), since the stereo refinement re-fits the motion anyway. The
    /// measurements: docs/performance.md.
    pub method: PnpMethod,
    /// Upper bound; both RANSACs stop earlier once `confidence` is reached. At 0.999, 300
    /// covers inlier ratios down to 29 % with `rust_p3p`'s 3-point samples, 47 % with
    /// OpenCV's 5-point ones.
    pub iterations: i32,
    /// Inlier threshold (px): feature positions on KITTI are good to about a pixel.
    pub reprojection_threshold_px: f64,
    /// RANSAC's confidence that an all-inlier sample was drawn, in (0, 1].
    pub confidence: f64,
    /// Fewer inliers than this and the frame is declared lost.
    pub min_inliers: usize,
    /// Refine on the inliers by minimising the reprojection error in both current images
    /// (Gauss–Newton with a Huber loss); off: OpenCV's `solvePnPRefineLM` only.
    pub stereo_refinement: bool,
    /// A frame-to-frame translation above this (m) is a failed estimate, not motion. Default
    /// [`DEFAULT_MAX_TRANSLATION_PER_FRAME_M`] (10 m in 0.1 s is 360 km/h). Written only when
    /// not the default.
    #[serde(skip_serializing_if = "is_default_max_translation")]
    pub max_translation_per_frame_m: f64,
    /// Seed of `rust_p3p`'s sample generator (the same seed, the same motion, bit for bit).
    /// OpenCV's `solvePnPRansac` seeds its own generator and takes none, so a seed other than
    /// the default with an OpenCV method is refused. Written only when not the default
    /// [`DEFAULT_PNP_SEED`].
    #[serde(skip_serializing_if = "is_default_pnp_seed")]
    pub seed: u64,
}

fn is_default_pnp_seed(v: &u64) -> bool {
    *v == DEFAULT_PNP_SEED
}

fn is_default_max_translation(v: &f64) -> bool {
    *v == DEFAULT_MAX_TRANSLATION_PER_FRAME_M
}

impl Default for PnpParams {
    fn default() -> Self {
        Self {
            method: PnpMethod::RustP3p,
            iterations: 300,
            reprojection_threshold_px: 2.0,
            confidence: 0.999,
            min_inliers: 12,
            stereo_refinement: true,
            max_translation_per_frame_m: DEFAULT_MAX_TRANSLATION_PER_FRAME_M,
            seed: DEFAULT_PNP_SEED,
        }
    }
}

impl Validate for PnpParams {
    fn validate(&self, v: &mut Validator) {
        v.range("iterations", self.iterations, 1, 1_000_000);
        v.range(
            "reprojection_threshold_px",
            self.reprojection_threshold_px,
            0.01,
            100.0,
        );
        v.range("confidence", self.confidence, 0.5, 1.0);
        v.range("min_inliers", self.min_inliers, 4, 1_000_000);
        v.range(
            "max_translation_per_frame_m",
            self.max_translation_per_frame_m,
            1e-3,
            1e6,
        );
        if self.seed != DEFAULT_PNP_SEED && self.method != PnpMethod::RustP3p {
            v.error(
                "seed",
                format!(
                    "{}: only the rust_p3p method takes a seed (OpenCV's solvePnPRansac seeds \
                     its own generator)",
                    self.seed
                ),
            );
        }
    }
}

/// The stereo refinement of RANSAC's pose (`pnp.stereo_refinement`): Gauss–Newton with a Huber
/// loss on both images of both frames, a few steps on RANSAC's inliers, inliers re-selected
/// under that pose, then the adjustment on them. Omitted from written configs when all default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefinementParams {
    /// Residuals beyond this (px) are down-weighted linearly (Huber). Default
    /// [`DEFAULT_HUBER_THRESHOLD_PX`] (1: inlier feature noise on KITTI is about a pixel).
    pub huber_threshold_px: f64,
    /// Gauss–Newton iterations of the final adjustment at most (it also stops on convergence).
    /// Default [`DEFAULT_REFINEMENT_MAX_ITERATIONS`] (10: the PnP start is close, so a few
    /// suffice).
    pub max_iterations: usize,
    /// Gauss–Newton iterations of the adjustment whose pose only re-selects the inliers: that
    /// pose needs to be good enough to choose inliers, not converged. Default
    /// [`DEFAULT_RESELECTION_ITERATIONS`] (2 instead of about 6 leave the results unchanged at
    /// a fraction of the cost; docs/performance.md).
    pub reselection_iterations: usize,
    /// After the first adjustment, correspondences are re-selected with this reprojection
    /// bound (px, left image and disparity) and the pose refined once more on them. Default
    /// [`DEFAULT_RESELECTION_THRESHOLD_PX`].
    pub reselection_threshold_px: f64,
    /// An adjustment stops when its Gauss–Newton step is shorter than this (the norm over
    /// rotation in rad, translation in m and the offset in px). Default
    /// [`DEFAULT_REFINEMENT_CONVERGED_STEP`].
    pub converged_step: f64,
}

impl Default for RefinementParams {
    fn default() -> Self {
        Self {
            huber_threshold_px: DEFAULT_HUBER_THRESHOLD_PX,
            max_iterations: DEFAULT_REFINEMENT_MAX_ITERATIONS,
            reselection_iterations: DEFAULT_RESELECTION_ITERATIONS,
            reselection_threshold_px: DEFAULT_RESELECTION_THRESHOLD_PX,
            converged_step: DEFAULT_REFINEMENT_CONVERGED_STEP,
        }
    }
}

impl RefinementParams {
    /// Whether every value is the default (the block is then not written).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl Validate for RefinementParams {
    fn validate(&self, v: &mut Validator) {
        v.range("huber_threshold_px", self.huber_threshold_px, 1e-3, 1000.0);
        v.range("max_iterations", self.max_iterations, 1, 1000);
        v.range(
            "reselection_iterations",
            self.reselection_iterations,
            1,
            1000,
        );
        v.range(
            "reselection_threshold_px",
            self.reselection_threshold_px,
            1e-3,
            1000.0,
        );
        v.range("converged_step", self.converged_step, 1e-12, 1.0);
    }
}

/// Lucas–Kanade refinement of the temporal matches (`temporal.subpixel`). The window is not
/// here: it is the compile-time `vo_vision::klt::KLT_WINDOW_PX` (11 px), since the kernels'
/// window rows are fixed-size arrays laid out in one AVX2 register of 16 i16 lanes. The
/// minimum eigenvalue stays OpenCV's default `minEigThreshold`, which the agreement with
/// OpenCV's `calcOpticalFlowPyrLK` is tested at. Omitted from written configs when all default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KltRefinementParams {
    /// A refinement that moves the point further than this (px) from the matched keypoint has
    /// locked onto something else; the match is dropped. Default
    /// [`DEFAULT_KLT_MAX_CORRECTION_PX`].
    pub max_correction_px: f64,
    /// Lucas–Kanade stops after this many iterations or when a step is below `converged_px`.
    /// Default [`DEFAULT_KLT_MAX_ITERATIONS`] (20: most points converge early and the rest
    /// need the iterations, so a lower cap saves little and costs accuracy;
    /// docs/performance.md).
    pub max_iterations: u32,
    /// A step shorter than this (px) ends the iterations. Default
    /// [`DEFAULT_KLT_CONVERGED_PX`].
    pub converged_px: f64,
}

impl Default for KltRefinementParams {
    fn default() -> Self {
        Self {
            max_correction_px: DEFAULT_KLT_MAX_CORRECTION_PX,
            max_iterations: DEFAULT_KLT_MAX_ITERATIONS,
            converged_px: DEFAULT_KLT_CONVERGED_PX,
        }
    }
}

impl KltRefinementParams {
    /// Whether every value is the default (the block is then not written).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl Validate for KltRefinementParams {
    fn validate(&self, v: &mut Validator) {
        v.range("max_correction_px", self.max_correction_px, 1e-3, 1000.0);
        v.range("max_iterations", self.max_iterations, 1, 1000);
        v.range("converged_px", self.converged_px, 1e-6, 10.0);
    }
}

/// Feature bucketing: at most `max_per_cell` of the strongest stereo matches in each cell of a
/// grid, so the motion is constrained by the whole image rather than the most textured patch.
/// 64 px cells with 20 features each cap a KITTI frame at about 2400 references. The cap only
/// bites in densely textured cells (a low-texture cell keeps all it has): 20 rather than 40
/// keeps the accuracy with fewer temporal matches to refine, which KLT, RANSAC and the stereo
/// refinement pay for per match (measured: docs/performance.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BucketingParams {
    /// Whether matches are bucketed.
    pub enabled: bool,
    /// Grid cell width (pixels).
    pub cell_width_px: u32,
    /// Grid cell height (pixels).
    pub cell_height_px: u32,
    /// Most stereo matches kept per cell, the strongest.
    pub max_per_cell: usize,
}

impl Default for BucketingParams {
    fn default() -> Self {
        Self {
            enabled: true,
            cell_width_px: 64,
            cell_height_px: 64,
            max_per_cell: 20,
        }
    }
}

impl Validate for BucketingParams {
    fn validate(&self, v: &mut Validator) {
        v.range("cell_width_px", self.cell_width_px, 4, 10_000);
        v.range("cell_height_px", self.cell_height_px, 4, 10_000);
        v.range("max_per_cell", self.max_per_cell, 1, 1_000_000);
    }
}

/// Everything the stereo odometry reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// The keypoint detector.
    pub detector: DetectorKind,
    /// `None`: the detector's default descriptor (ORB for FAST and GFTT, native otherwise).
    pub descriptor: Option<DescriptorKind>,
    /// Parameters of every detector (each reads its own block).
    pub detector_params: DetectorParams,
    /// Matching in the right image.
    pub stereo: StereoMatchParams,
    /// Matching in time.
    pub temporal: TemporalMatchParams,
    /// Motion estimation.
    pub pnp: PnpParams,
    /// Feature bucketing.
    pub bucketing: BucketingParams,
    /// The stereo refinement of the motion (written only when not all default).
    #[serde(skip_serializing_if = "RefinementParams::is_default")]
    pub refinement: RefinementParams,
    /// Lucas–Kanade refinement of the temporal matches (written only when not all default).
    #[serde(skip_serializing_if = "KltRefinementParams::is_default")]
    pub klt: KltRefinementParams,
    /// Detect and describe the left and right image on two threads at once (the pair's two
    /// extractions are independent), then match the pair on one thread while the other
    /// searches the previous frame's features in the left image. The results are those of
    /// the sequential run. Off by default: a sweep already runs one job per core.
    pub parallel_extraction: bool,
    /// What refines the front-end's poses: none (the paper's pipeline, the default, not
    /// written) or a sliding-window bundle adjustment.
    #[serde(skip_serializing_if = "Backend::is_none")]
    pub backend: Backend,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            detector: DetectorKind::Orb,
            descriptor: None,
            detector_params: DetectorParams::default(),
            stereo: StereoMatchParams::default(),
            temporal: TemporalMatchParams::default(),
            pnp: PnpParams::default(),
            bucketing: BucketingParams::default(),
            refinement: RefinementParams::default(),
            klt: KltRefinementParams::default(),
            parallel_extraction: false,
            backend: Backend::None,
        }
    }
}

impl OdometryConfig {
    /// The default configuration with `detector`.
    pub fn with_detector(detector: DetectorKind) -> Self {
        Self {
            detector,
            ..Self::default()
        }
    }

    /// The descriptor used: the chosen one, or the detector's default.
    pub fn descriptor(&self) -> DescriptorKind {
        self.descriptor
            .unwrap_or(self.detector.default_descriptor())
    }

    /// Whether stereo disparities are refined by block matching (`stereo.subpixel`, or by the
    /// detector when it is not set): on fronto-parallel walls with exact disparities, block
    /// matching is the better estimate for pixel- and pyramid-quantised keypoints, the two
    /// detections' difference for keypoints the detector localised itself
    /// (docs/odometry.md, Stereo matching and triangulation).
    pub fn refines_disparity_by_block_matching(&self) -> bool {
        self.stereo
            .subpixel
            .unwrap_or(!self.detector.localises_sub_pixel())
    }
}

impl Validate for OdometryConfig {
    fn validate(&self, v: &mut Validator) {
        v.nested("detector_params", &self.detector_params);
        v.nested("stereo", &self.stereo);
        v.nested("temporal", &self.temporal);
        v.nested("pnp", &self.pnp);
        v.nested("bucketing", &self.bucketing);
        v.nested("refinement", &self.refinement);
        v.nested("klt", &self.klt);
        v.nested("backend", &self.backend);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{from_json_str, FastType};

    #[test]
    fn the_default_is_none_and_is_not_written() {
        let c = OdometryConfig::default();
        assert!(c.backend.is_none());
        let text = serde_json::to_string(&c).unwrap();
        assert!(!text.contains("backend"), "{text}");
    }

    #[test]
    fn a_window_reads_with_defaults_for_the_keys_it_omits_and_writes_back_the_same() {
        let c: OdometryConfig =
            from_json_str(r#"{"backend": {"window": {"keyframes": 9}}}"#, "o.json").unwrap();
        let w = c.backend.window().expect("a window");
        assert_eq!(w.keyframes, 9);
        assert_eq!(w.iterations, crate::DEFAULT_WINDOW_ITERATIONS);
        let back: OdometryConfig =
            from_json_str(&serde_json::to_string(&c).unwrap(), "w.json").unwrap();
        assert_eq!(back, c);
        let none: OdometryConfig = from_json_str(r#"{"backend": "none"}"#, "o.json").unwrap();
        assert!(none.backend.is_none());
    }

    #[test]
    fn bad_values_and_names_are_refused_naming_the_key() {
        let e = from_json_str::<OdometryConfig>(
            r#"{"backend": {"window": {"keyframes": 1}}}"#,
            "o.json",
        )
        .unwrap_err();
        assert!(e.to_string().contains("backend.window.keyframes"), "{e}");
        let e = from_json_str::<OdometryConfig>(r#"{"backend": "ba"}"#, "o.json").unwrap_err();
        assert!(e.to_string().contains("backend"), "{e}");
        let e = from_json_str::<OdometryConfig>(
            r#"{"backend": {"window": {"keyframe": 5}}}"#,
            "o.json",
        )
        .unwrap_err();
        assert!(e.to_string().contains("keyframe"), "{e}");
    }

    #[test]
    fn trial_zero_keeps_the_base_seed_and_later_trials_differ() {
        assert_eq!(trial_seed(DEFAULT_PNP_SEED, 0), DEFAULT_PNP_SEED);
        let seeds: std::collections::HashSet<u64> =
            (0..1000).map(|t| trial_seed(DEFAULT_PNP_SEED, t)).collect();
        assert_eq!(seeds.len(), 1000, "every trial has its own seed");
        // Fixed forever: committed records name the seeds their trials ran with.
        assert_eq!(trial_seed(0, 1), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn a_seed_is_written_only_when_given_and_refused_with_opencvs_ransac() {
        let text = serde_json::to_string(&PnpParams::default()).unwrap();
        assert!(!text.contains("seed"), "{text}");
        let c: OdometryConfig =
            from_json_str(r#"{"pnp": {"seed": 7}}"#, "o.json").expect("rust_p3p takes a seed");
        assert_eq!(c.pnp.seed, 7);
        let e =
            from_json_str::<OdometryConfig>(r#"{"pnp": {"method": "sqpnp", "seed": 7}}"#, "o.json")
                .unwrap_err();
        assert_eq!(e.path, "o.json: pnp.seed", "{e}");
    }

    #[test]
    fn defaults_are_table_1() {
        let c = OdometryConfig::default();
        let p = &c.detector_params;
        assert_eq!((p.fast.threshold, p.fast.nonmax_suppression), (10, true));
        assert_eq!(
            (
                p.gftt.quality_level,
                p.gftt.min_distance,
                p.gftt.max_corners
            ),
            (0.01, 1.0, 10_000)
        );
        assert_eq!(
            (
                p.orb.nfeatures,
                p.orb.nlevels,
                p.orb.edge_threshold,
                p.orb.fast_threshold
            ),
            (10_000, 8, 31, 20)
        );
        assert_eq!((p.brisk.thresh, p.brisk.octaves), (30, 3));
        assert_eq!(
            (p.kaze.threshold, p.kaze.n_octaves, p.kaze.n_octave_layers),
            (0.001, 4, 4)
        );
        assert_eq!(DetectorKind::Fast.default_descriptor(), DescriptorKind::Orb);
        assert_eq!(
            DetectorKind::Brisk.default_descriptor(),
            DescriptorKind::Brisk
        );
    }

    #[test]
    fn json_overrides_only_what_it_names() {
        let c: OdometryConfig = from_json_str(
            r#"{"detector": "fast", "detector_params": {"fast": {"threshold": 25}}, "stereo": {"ratio": 0.7}}"#,
            "c.json",
        )
        .unwrap();
        assert_eq!(c.detector, DetectorKind::Fast);
        assert_eq!(c.detector_params.fast.threshold, 25);
        assert_eq!(c.detector_params.fast.kind, FastType::Type9_16);
        assert_eq!(c.stereo.ratio, 0.7);
        assert_eq!(c.stereo.max_disparity_px, 250.0);
    }

    #[test]
    fn the_disparity_source_follows_the_detector_unless_set() {
        for detector in DetectorKind::ALL {
            let c = OdometryConfig::with_detector(detector);
            assert_eq!(c.stereo.subpixel, None);
            let by_detector = !matches!(
                detector,
                DetectorKind::Kaze | DetectorKind::Akaze | DetectorKind::Sift
            );
            assert_eq!(
                c.refines_disparity_by_block_matching(),
                by_detector,
                "{detector}"
            );
            for set in [true, false] {
                let mut c = c.clone();
                c.stereo.subpixel = Some(set);
                assert_eq!(c.refines_disparity_by_block_matching(), set, "{detector}");
            }
        }
        // Written configs from before the choice (`"subpixel": true`) keep block matching.
        let c: OdometryConfig = from_json_str(
            r#"{"detector": "kaze", "stereo": {"subpixel": true}}"#,
            "c.json",
        )
        .unwrap();
        assert!(c.refines_disparity_by_block_matching());
        // Not set is not written (the temporal block's own `subpixel` is).
        let written = serde_json::to_value(OdometryConfig::default()).unwrap();
        assert!(written["stereo"].get("subpixel").is_none(), "{written}");
        assert_eq!(written["temporal"]["subpixel"], true);
    }

    #[test]
    fn pnp_method_names_round_trip() {
        for (name, method) in [
            ("iterative", PnpMethod::Iterative),
            ("epnp", PnpMethod::Epnp),
            ("p3p", PnpMethod::P3p),
            ("ap3p", PnpMethod::Ap3p),
            ("sqpnp", PnpMethod::Sqpnp),
            ("rust_p3p", PnpMethod::RustP3p),
        ] {
            let json = format!(r#"{{"pnp": {{"method": "{name}"}}}}"#);
            let c: OdometryConfig = from_json_str(&json, "c.json").unwrap();
            assert_eq!(c.pnp.method, method);
            assert_eq!(
                serde_json::to_string(&method).unwrap(),
                format!("\"{name}\"")
            );
        }
        let err = from_json_str::<OdometryConfig>(r#"{"pnp": {"method": "rustp3p"}}"#, "c.json")
            .unwrap_err();
        assert!(err.to_string().contains("pnp.method"), "{err}");
    }

    #[test]
    fn errors_name_the_key_path() {
        let err =
            from_json_str::<OdometryConfig>(r#"{"stereo": {"ratio": 1.5}}"#, "c.json").unwrap_err();
        assert_eq!(err.path, "c.json: stereo.ratio");
        assert!(err.message.contains("out of range [0.01, 1]"), "{err}");
        let err =
            from_json_str::<OdometryConfig>(r#"{"pnp": {"iteratons": 5}}"#, "c.json").unwrap_err();
        assert!(
            err.to_string().contains("pnp.iteratons") && err.to_string().contains("unknown field"),
            "{err}"
        );
        let err = from_json_str::<OdometryConfig>(
            r#"{"detector_params": {"orb": {"nlevels": "8"}}}"#,
            "c.json",
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("detector_params.orb.nlevels"),
            "{err}"
        );
        let err = from_json_str::<OdometryConfig>(r#"{"detector": "surf"}"#, "c.json").unwrap_err();
        assert!(err.to_string().contains("detector"), "{err}");
        for (json, key) in [
            (r#"{"top_k": 0}"#, "top_k"),
            (r#"{"detection_threshold": 0.0}"#, "detection_threshold"),
            (r#"{"detection_threshold": 1.0}"#, "detection_threshold"),
            (r#"{"nms_kernel": 4}"#, "nms_kernel"),
        ] {
            let text =
                format!(r#"{{"detector": "xfeat", "detector_params": {{"xfeat": {json}}}}}"#);
            let err = from_json_str::<OdometryConfig>(&text, "c.json").unwrap_err();
            assert_eq!(
                err.path,
                format!("c.json: detector_params.xfeat.{key}"),
                "{json}"
            );
        }
    }

    #[test]
    fn tuned_values_default_to_the_former_constants() {
        let c = OdometryConfig::default();
        assert_eq!(c.temporal.retry_radius_factor, 3.0);
        assert_eq!(c.temporal.weak_tracking_fraction, 0.1);
        assert_eq!(c.pnp.max_translation_per_frame_m, 10.0);
        let r = &c.refinement;
        assert_eq!(
            (
                r.huber_threshold_px,
                r.max_iterations,
                r.reselection_iterations,
                r.reselection_threshold_px
            ),
            (1.0, 10, 2, 2.0)
        );
        assert_eq!(r.converged_step, 1e-5);
        let o = &c.stereo.offset_learning;
        assert_eq!(
            (
                o.prior_sigma_px,
                o.frame_sigma_px,
                o.held_sigma_px,
                o.forgetting,
                o.warmup_frames
            ),
            (0.2, 0.5, 1e-4, 0.99, 10)
        );
        let k = &c.klt;
        assert_eq!(
            (k.max_correction_px, k.max_iterations, k.converged_px),
            (2.0, 20, 0.01)
        );
    }

    /// Default tuned values are not written, so configs, records and job ids hashed from
    /// them read and write as before the keys existed; a changed one is written and reads back.
    #[test]
    fn default_tuned_values_are_not_written() {
        let text = serde_json::to_string(&OdometryConfig::default()).unwrap();
        for key in [
            "retry_radius_factor",
            "weak_tracking_fraction",
            "max_translation_per_frame_m",
            "refinement",
            "klt",
            "offset_learning",
        ] {
            let key = format!("\"{key}\":");
            assert!(!text.contains(&key), "{key} in {text}");
        }
        let mut c = OdometryConfig::default();
        c.temporal.retry_radius_factor = 1.0;
        c.pnp.max_translation_per_frame_m = 5.0;
        c.refinement.max_iterations = 1;
        c.klt.converged_px = 0.1;
        c.stereo.offset_learning.warmup_frames = 3;
        let text = serde_json::to_string(&c).unwrap();
        assert!(text.contains(r#""retry_radius_factor":1.0"#), "{text}");
        assert!(text.contains(r#""offset_learning":{"#), "{text}");
        assert!(text.contains(r#""refinement":{"#), "{text}");
        assert!(!text.contains("weak_tracking_fraction"), "{text}");
        let back: OdometryConfig = from_json_str(&text, "c.json").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn nonsensical_tuned_values_are_refused_naming_their_key() {
        for (json, path) in [
            (
                r#"{"temporal": {"retry_radius_factor": 0.5}}"#,
                "temporal.retry_radius_factor",
            ),
            (
                r#"{"temporal": {"weak_tracking_fraction": 1.5}}"#,
                "temporal.weak_tracking_fraction",
            ),
            (
                r#"{"temporal": {"weak_tracking_fraction": -0.1}}"#,
                "temporal.weak_tracking_fraction",
            ),
            (
                r#"{"pnp": {"max_translation_per_frame_m": 0.0}}"#,
                "pnp.max_translation_per_frame_m",
            ),
            (
                r#"{"refinement": {"huber_threshold_px": -1.0}}"#,
                "refinement.huber_threshold_px",
            ),
            (
                r#"{"refinement": {"max_iterations": 0}}"#,
                "refinement.max_iterations",
            ),
            (
                r#"{"refinement": {"reselection_iterations": 0}}"#,
                "refinement.reselection_iterations",
            ),
            (
                r#"{"refinement": {"reselection_threshold_px": 0.0}}"#,
                "refinement.reselection_threshold_px",
            ),
            (
                r#"{"klt": {"max_correction_px": 0.0}}"#,
                "klt.max_correction_px",
            ),
            (r#"{"klt": {"max_iterations": 0}}"#, "klt.max_iterations"),
            (r#"{"klt": {"converged_px": 0.0}}"#, "klt.converged_px"),
            (
                r#"{"refinement": {"converged_step": 0.0}}"#,
                "refinement.converged_step",
            ),
            (
                r#"{"stereo": {"offset_learning": {"prior_sigma_px": 0.0}}}"#,
                "stereo.offset_learning.prior_sigma_px",
            ),
            (
                r#"{"stereo": {"offset_learning": {"frame_sigma_px": -1.0}}}"#,
                "stereo.offset_learning.frame_sigma_px",
            ),
            (
                r#"{"stereo": {"offset_learning": {"held_sigma_px": 0.0}}}"#,
                "stereo.offset_learning.held_sigma_px",
            ),
            (
                r#"{"stereo": {"offset_learning": {"forgetting": 1.5}}}"#,
                "stereo.offset_learning.forgetting",
            ),
        ] {
            let err = from_json_str::<OdometryConfig>(json, "c.json").unwrap_err();
            assert_eq!(err.path, format!("c.json: {path}"), "{json}");
            assert!(err.message.contains("out of range"), "{json}: {err}");
        }
        // NaN cannot be written in JSON; the validator refuses it all the same.
        let mut c = OdometryConfig::default();
        c.temporal.weak_tracking_fraction = f64::NAN;
        let mut v = Validator::new();
        c.validate(&mut v);
        let err = v.finish("").unwrap_err();
        assert_eq!(err.path, "temporal.weak_tracking_fraction");
        let err =
            from_json_str::<OdometryConfig>(r#"{"klt": {"window_px": 15}}"#, "c.json").unwrap_err();
        assert!(err.to_string().contains("klt.window_px"), "{err}");
    }

    #[test]
    fn xfeat_defaults_are_the_reference_implementations() {
        let c = from_json_str::<OdometryConfig>(r#"{"detector": "xfeat"}"#, "c.json").unwrap();
        assert_eq!(c.detector, DetectorKind::Xfeat);
        assert_eq!(c.descriptor(), DescriptorKind::Xfeat);
        let x = &c.detector_params.xfeat;
        assert_eq!(
            (x.top_k, x.detection_threshold, x.nms_kernel),
            (4096, 0.05, 5)
        );
        assert!(!DescriptorKind::Xfeat.is_binary());
        assert!(!DetectorKind::Xfeat.in_paper());
    }
}
