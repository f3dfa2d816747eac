//! Epipolar rectification end to end on OpenCV's stereo chessboard sample (13 real pairs, 9×6
//! inner corners, carried in `testdata/stereo-chessboard`): calibrate the rig with
//! `stereoCalibrate`, rectify the images, re-detect the corners in the rectified images and check
//! that corresponding corners lie on one row.

use std::path::PathBuf;

use vo_dataset::GrayImage;
use vo_vision::rectify::{calibrate_stereo_detailed, find_chessboard, read_gray, Rectifier, Side};

/// Inner corners of the sample board (columns, rows).
const BOARD: (i32, i32) = (9, 6);
/// The sample's square side, in an arbitrary unit (OpenCV's `stereo_calib.cpp` uses 1.0): it only
/// scales T and the baseline.
const SQUARE: f64 = 1.0;
/// Rectified corners must share a row to better than this (median |Δy|, pixels).
const MAX_RECTIFIED_MEDIAN_DY_PX: f64 = 0.5;
/// The raw pairs must be clearly worse, so that the check can fail.
const MIN_RAW_MEDIAN_DY_PX: f64 = 2.0;

fn carried_pairs() -> Vec<(String, GrayImage, GrayImage)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("testdata/stereo-chessboard");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("left") && n.ends_with(".jpg"))
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|left| {
            let right = left.replacen("left", "right", 1);
            (
                left.clone(),
                read_gray(&dir.join(&left)).unwrap(),
                read_gray(&dir.join(&right)).unwrap(),
            )
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// |y_left − y_right| of every corner of every pair where the board is found in both images, and
/// the number of such pairs.
fn row_offsets(pairs: &[(GrayImage, GrayImage)]) -> (Vec<f64>, usize) {
    let mut dy = Vec::new();
    let mut found = 0;
    for (left, right) in pairs {
        if let (Some(l), Some(r)) = (
            find_chessboard(left, BOARD).unwrap(),
            find_chessboard(right, BOARD).unwrap(),
        ) {
            found += 1;
            dy.extend(l.iter().zip(&r).map(|(a, b)| (a[1] - b[1]).abs()));
        }
    }
    (dy, found)
}

#[test]
fn rectified_chessboard_corners_share_a_row() {
    let named = carried_pairs();
    assert_eq!(named.len(), 13, "the carried sample has 13 pairs");
    let pairs: Vec<(GrayImage, GrayImage)> = named
        .iter()
        .map(|(_, l, r)| (l.clone(), r.clone()))
        .collect();

    let result = calibrate_stereo_detailed(&pairs, BOARD, SQUARE).unwrap();
    eprintln!(
        "stereoCalibrate: RMS {:.3} px over {} pairs ({} skipped)",
        result.rms_px, result.pairs_used, result.pairs_skipped
    );
    assert!(result.pairs_used >= 10, "{result:?}");
    assert!(result.rms_px < 1.0, "{result:?}");

    let rectifier = Rectifier::new(&result.calibration).unwrap();
    let rig = rectifier.rig();
    eprintln!("rectified rig: {rig:?}");
    assert!(rig.baseline > 0.0 && rig.camera.fx > 0.0);

    let (raw_dy, raw_found) = row_offsets(&pairs);
    let raw_median = median(raw_dy.clone());

    let rectified: Vec<(GrayImage, GrayImage)> = pairs
        .iter()
        .map(|(l, r)| rectifier.rectify(l, r).unwrap())
        .collect();
    let (rect_dy, rect_found) = row_offsets(&rectified);
    let rect_median = median(rect_dy.clone());
    let rect_max = rect_dy.iter().copied().fold(0.0, f64::max);

    // The same corners through undistortPoints with R1/P1, R2/P2 (no image resampling).
    let mut point_dy = Vec::new();
    for (left, right) in &pairs {
        if let (Some(l), Some(r)) = (
            find_chessboard(left, BOARD).unwrap(),
            find_chessboard(right, BOARD).unwrap(),
        ) {
            let l = rectifier.rectify_points(Side::Left, &l).unwrap();
            let r = rectifier.rectify_points(Side::Right, &r).unwrap();
            point_dy.extend(l.iter().zip(&r).map(|(a, b)| (a[1] - b[1]).abs()));
        }
    }
    let point_median = median(point_dy);

    eprintln!(
        "median |y_left − y_right|: raw {raw_median:.3} px ({} corners, {raw_found} pairs), \
         rectified images {rect_median:.3} px (max {rect_max:.3}; {} corners, {rect_found} \
         pairs), rectified points {point_median:.3} px",
        raw_dy.len(),
        rect_dy.len()
    );
    assert!(
        rect_found >= 10,
        "board re-detected in {rect_found} rectified pairs"
    );
    assert!(
        rect_median < MAX_RECTIFIED_MEDIAN_DY_PX,
        "rectified median |Δy| {rect_median:.3} px"
    );
    assert!(
        point_median < MAX_RECTIFIED_MEDIAN_DY_PX,
        "rectified-points median |Δy| {point_median:.3} px"
    );
    assert!(
        raw_median > MIN_RAW_MEDIAN_DY_PX && raw_median > 4.0 * rect_median,
        "raw median |Δy| {raw_median:.3} px is not clearly worse than {rect_median:.3} px"
    );
}
