//! The published numbers of Budzan, Wyżgolik and Lysko, "Performance Analysis of Keypoints
//! Detection and Description Algorithms for Stereo Vision Based Odometry", Sensors 2025, 25,
//! 6129 (`shared/seeds/001_8bcc40c456decada.txt`): KITTI images (Tables 4–5 on the authors' own
//! images), an Intel i5-7300HQ, OpenCV with the Table 1 parameters. Detector order everywhere:
//! [`DETECTORS`].

use vo_config::Degradation;

/// The paper's detector order (its table columns).
pub const DETECTORS: [&str; 5] = ["FAST", "GFTT", "ORB", "BRISK", "KAZE"];

/// Table 2: keypoints detected in the left camera's image, per scene.
pub const TABLE2_LEFT_KEYPOINTS: [(&str, [f64; 5]); 6] = [
    ("crossroad", [6197.0, 3744.0, 8482.0, 3605.0, 2517.0]),
    ("traffic", [4576.0, 3030.0, 7666.0, 2938.0, 1701.0]),
    ("straight road", [6368.0, 2822.0, 6665.0, 2302.0, 1363.0]),
    ("buildings", [3865.0, 1327.0, 3880.0, 1304.0, 939.0]),
    ("empty road", [6803.0, 3781.0, 6900.0, 2174.0, 1415.0]),
    ("houses", [9416.0, 6294.0, 8954.0, 4962.0, 2656.0]),
];

/// Table 3: keypoints detected in the right camera's image, per scene.
pub const TABLE3_RIGHT_KEYPOINTS: [(&str, [f64; 5]); 6] = [
    ("crossroad", [5089.0, 2998.0, 8088.0, 2925.0, 2453.0]),
    ("traffic", [3650.0, 2637.0, 6685.0, 2402.0, 1531.0]),
    ("straight road", [4668.0, 2369.0, 5486.0, 1798.0, 1233.0]),
    ("buildings", [2790.0, 1125.0, 3554.0, 1125.0, 866.0]),
    ("empty road", [5388.0, 3111.0, 5981.0, 1833.0, 1364.0]),
    ("houses", [8307.0, 5543.0, 8820.0, 4471.0, 2697.0]),
];

/// Table 4 columns: the resolutions (px).
pub const TABLE4_RESOLUTIONS: [&str; 6] = [
    "3840x2160",
    "2560x1440",
    "1920x1080",
    "1280x720",
    "800x600",
    "640x480",
];

/// Table 4: keypoints per detector (rows) at each of [`TABLE4_RESOLUTIONS`].
pub const TABLE4_KEYPOINTS: [[f64; 6]; 5] = [
    [58131.0, 33222.0, 21349.0, 11343.0, 6678.0, 4535.0],
    [34014.0, 18925.0, 11221.0, 6944.0, 4372.0, 2808.0],
    [71793.0, 40836.0, 25627.0, 12947.0, 7199.0, 4740.0],
    [18512.0, 12417.0, 8287.0, 4977.0, 2960.0, 2016.0],
    [9496.0, 4387.0, 2540.0, 1182.0, 639.0, 463.0],
];

/// Table 5 columns, as the degradations' labels.
pub const TABLE5_DEGRADATIONS: [&str; 6] = [
    Degradation::ORIGINAL_LABEL,
    "noisy",
    "blurred",
    "distorted",
    "brightened",
    "darkened",
];

/// Table 5: keypoints per detector (rows) in the original and each degraded image.
pub const TABLE5_KEYPOINTS: [[f64; 6]; 5] = [
    [144746.0, 370041.0, 1254.0, 106233.0, 40136.0, 168391.0],
    [77481.0, 293581.0, 57028.0, 67257.0, 77805.0, 93113.0],
    [149905.0, 179624.0, 4795.0, 140178.0, 17616.0, 167596.0],
    [49014.0, 375369.0, 1245.0, 37684.0, 2480.0, 67745.0],
    [19250.0, 17252.0, 4062.0, 17571.0, 1097.0, 25107.0],
];

/// One row of Table 6 (ORB descriptor, means over the scenes).
#[derive(Debug, Clone, Copy)]
pub struct Table6Row {
    pub right: f64,
    pub left: f64,
    pub matches: f64,
    /// "% matched": matches / right keypoints (2257 / 3904 = 57.8 % for FAST).
    pub matched_percent: f64,
    pub inliers: f64,
    pub outliers: f64,
    /// Printed without a definition; it does not follow from the other columns (KAZE: 375
    /// inliers of 675 matches and a precision of 1.0).
    pub precision: f64,
}

/// Table 6: stereo matching with the ORB descriptor, per detector.
pub const TABLE6_ORB: [Table6Row; 5] = [
    Table6Row {
        right: 3904.0,
        left: 5159.0,
        matches: 2257.0,
        matched_percent: 57.8,
        inliers: 1124.0,
        outliers: 1133.0,
        precision: 0.61,
    },
    Table6Row {
        right: 1996.0,
        left: 2290.0,
        matches: 1228.0,
        matched_percent: 61.5,
        inliers: 704.0,
        outliers: 524.0,
        precision: 0.41,
    },
    Table6Row {
        right: 2967.0,
        left: 2977.0,
        matches: 1719.0,
        matched_percent: 57.9,
        inliers: 995.0,
        outliers: 742.0,
        precision: 0.66,
    },
    Table6Row {
        right: 1751.0,
        left: 2205.0,
        matches: 1012.0,
        matched_percent: 57.8,
        inliers: 519.0,
        outliers: 493.0,
        precision: 0.58,
    },
    Table6Row {
        right: 1149.0,
        left: 1282.0,
        matches: 675.0,
        matched_percent: 58.7,
        inliers: 375.0,
        outliers: 300.0,
        precision: 1.0,
    },
];

/// One column of Table 7 (ORB descriptor, means over the scenes).
#[derive(Debug, Clone, Copy)]
pub struct Table7Column {
    pub detection_ms: f64,
    pub keypoints: f64,
    pub matches: f64,
    pub matching_ms: f64,
    pub total_ms: f64,
    pub cpu_percent: f64,
    pub memory_mb: f64,
}

/// Table 7: detection and matching times with the ORB descriptor, per detector.
pub const TABLE7: [Table7Column; 5] = [
    Table7Column {
        detection_ms: 3.00,
        keypoints: 3904.0,
        matches: 2257.0,
        matching_ms: 11.00,
        total_ms: 14.00,
        cpu_percent: 12.5,
        memory_mb: 62.0,
    },
    Table7Column {
        detection_ms: 43.00,
        keypoints: 1996.0,
        matches: 1228.0,
        matching_ms: 5.00,
        total_ms: 48.00,
        cpu_percent: 18.0,
        memory_mb: 102.0,
    },
    Table7Column {
        detection_ms: 14.00,
        keypoints: 2967.0,
        matches: 1719.0,
        matching_ms: 9.00,
        total_ms: 23.00,
        cpu_percent: 15.2,
        memory_mb: 86.0,
    },
    Table7Column {
        detection_ms: 36.03,
        keypoints: 1751.0,
        matches: 1012.0,
        matching_ms: 8.01,
        total_ms: 44.04,
        cpu_percent: 17.8,
        memory_mb: 110.0,
    },
    Table7Column {
        detection_ms: 427.05,
        keypoints: 1149.0,
        matches: 675.0,
        matching_ms: 5.00,
        total_ms: 432.05,
        cpu_percent: 25.0,
        memory_mb: 210.0,
    },
];

/// Table 7's printed "Keypoints/Time ratio" row (keypoints per ms of detection).
pub const TABLE7_KEYPOINTS_PER_MS: [f64; 5] = [1299.57, 46.42, 211.90, 48.60, 2.69];

/// Table 7's printed "Matches/Time ratio" row. It is not matches / matching time (FAST:
/// 2257 / 11 = 205, printed 354.97).
pub const TABLE7_MATCHES_PER_MS: [f64; 5] = [354.97, 399.40, 329.71, 218.70, 229.77];

/// Section 3.2.1: the drift D at the last frame of the paper's route (m), per detector.
pub const DRIFT_FINAL_M: [f64; 5] = [88.25, 75.66, 74.76, 85.76, 83.86];

/// Section 3.2.1: the length of the paper's drift route (m).
pub const DRIFT_ROUTE_LENGTH_M: f64 = 2299.0;

/// Section 3.2.2: the real-time budget per stereo pair (ms), from its 2.5 Hz frame rate.
pub const REAL_TIME_BUDGET_MS: f64 = 400.0;

/// The paper's machine (Section 3).
pub const MACHINE: &str = "Intel Core i5-7300HQ @ 2.50 GHz, 8 GB RAM, GeForce GTX 1050";

/// The paper's index of a detector name (case-insensitive), if it is one of its five.
pub fn detector_index(name: &str) -> Option<usize> {
    DETECTORS.iter().position(|d| d.eq_ignore_ascii_case(name))
}
