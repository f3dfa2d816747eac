//! The stereo odometry's configuration: matching in the right image, matching in time, motion
//! estimation. Defaults are chosen for rectified automotive stereo (KITTI); each says why.

use serde::{Deserialize, Serialize};

use crate::{DescriptorKind, DetectorKind, DetectorParams, Validate, Validator};

/// Lowe's ratio test threshold (Lowe 2004 uses 0.8: it rejects 90 % of false matches while
/// losing under 5 % of correct ones).
pub const DEFAULT_RATIO: f64 = 0.8;

/// The temporal matcher's ratio threshold (see [`TemporalMatchParams::ratio`]).
pub const TEMPORAL_RATIO: f64 = 0.9;

/// Stereo matching: the right-image candidates of a left keypoint lie in a band about its row,
/// at a positive disparity below a maximum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StereoMatchParams {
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
    /// Refine each disparity to sub-pixel precision by block matching along the row.
    pub subpixel: bool,
    /// Added to every measured disparity (px): a calibration correction for a rig whose
    /// rectification leaves a constant disparity error. 0 trusts the calibration.
    pub disparity_offset_px: f64,
    /// Learn a further constant disparity offset from the sequence itself, jointly with the
    /// motion (two-frame bundle adjustment), and correct depths by it.
    pub estimate_disparity_offset: bool,
}

impl Default for StereoMatchParams {
    fn default() -> Self {
        Self {
            ratio: DEFAULT_RATIO,
            max_row_difference_px: 2.0,
            min_disparity_px: 0.5,
            max_disparity_px: 250.0,
            left_right_check: true,
            subpixel: true,
            disparity_offset_px: 0.0,
            estimate_disparity_offset: true,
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
}

impl Default for TemporalMatchParams {
    fn default() -> Self {
        Self {
            ratio: TEMPORAL_RATIO,
            search_radius_px: 20.0,
            search_radius_without_prior_px: 200.0,
            subpixel: true,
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
    }
}

/// The PnP solver inside RANSAC. Serialised names: `iterative`, `epnp`, `p3p`, `ap3p`,
/// `sqpnp` (OpenCV's `solvePnPRansac` with that `SOLVEPNP_*` flag) and `rust_p3p`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PnpMethod {
    Iterative,
    Epnp,
    P3p,
    Ap3p,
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
    pub confidence: f64,
    /// Fewer inliers than this and the frame is declared lost.
    pub min_inliers: usize,
    /// Refine on the inliers by minimising the reprojection error in both current images
    /// (Gauss–Newton with a Huber loss); off: OpenCV's `solvePnPRefineLM` only.
    pub stereo_refinement: bool,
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
    pub enabled: bool,
    pub cell_width_px: u32,
    pub cell_height_px: u32,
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
    pub detector: DetectorKind,
    /// `None`: the detector's default descriptor (ORB for FAST and GFTT, native otherwise).
    pub descriptor: Option<DescriptorKind>,
    pub detector_params: DetectorParams,
    pub stereo: StereoMatchParams,
    pub temporal: TemporalMatchParams,
    pub pnp: PnpParams,
    pub bucketing: BucketingParams,
    /// Detect and describe the left and right image on two threads at once (the pair's two
    /// extractions are independent), then match the pair on one thread while the other
    /// searches the previous frame's features in the left image. The results are those of
    /// the sequential run. Off by default: a sweep already runs one job per core.
    pub parallel_extraction: bool,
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
            parallel_extraction: false,
        }
    }
}

impl OdometryConfig {
    pub fn with_detector(detector: DetectorKind) -> Self {
        Self {
            detector,
            ..Self::default()
        }
    }

    pub fn descriptor(&self) -> DescriptorKind {
        self.descriptor
            .unwrap_or(self.detector.default_descriptor())
    }
}

impl Validate for OdometryConfig {
    fn validate(&self, v: &mut Validator) {
        v.nested("detector_params", &self.detector_params);
        v.nested("stereo", &self.stereo);
        v.nested("temporal", &self.temporal);
        v.nested("pnp", &self.pnp);
        v.nested("bucketing", &self.bucketing);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{from_json_str, FastType};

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
