//! Validates the plain-Rust Mikolajczyk–Schmid repeatability against OpenCV's
//! `evaluateFeatureDetector` on OpenCV's graf1/graf3 pair with its ground-truth homography
//! H1to3p.xml (from `../shared/data/opencv-samples`; skipped with a NOTE when absent).

use opencv::core::{KeyPoint, Mat, Vector};
use vo_config::{DetectorKind, DetectorParams};
use vo_dataset::{load_gray_png, testdata::shared_data_dir};
use vo_harness::measure::regions;
use vo_harness::repeatability::{
    evaluate, evaluate_with_grid, parse_opencv_matrix_xml, Homography, FAST_GRID_SAMPLES,
};
use vo_vision::convert::gray_as_mat;
use vo_vision::{FeatureExtractor, Keypoint};

fn to_cv(kps: &[Keypoint]) -> Vector<KeyPoint> {
    kps.iter()
        .map(|k| KeyPoint::new_coords_def(k.x, k.y, k.size).unwrap())
        .collect()
}

#[test]
fn graf1_graf3_repeatability_matches_opencv() {
    let Some(dir) = shared_data_dir().map(|d| d.join("opencv-samples")) else {
        eprintln!("NOTE: ../shared/data absent: graf1/graf3 repeatability validation skipped");
        return;
    };
    let img1 = load_gray_png(&dir.join("graf1.png")).unwrap();
    let img3 = load_gray_png(&dir.join("graf3.png")).unwrap();
    let xml = std::fs::read_to_string(dir.join("H1to3p.xml")).unwrap();
    let h = parse_opencv_matrix_xml(&xml).unwrap();
    let hom = Homography::new(h).unwrap();
    let mut params = DetectorParams::default();
    params.orb.nfeatures = 1500;
    for det in [DetectorKind::Fast, DetectorKind::Orb, DetectorKind::Brisk] {
        let mut fx = FeatureExtractor::new(det, det.default_descriptor(), &params).unwrap();
        let mut k1 = fx.detect(&img1).unwrap();
        let mut k3 = fx.detect(&img3).unwrap();
        // Keep the evaluation quick: the strongest 1500 of each.
        for k in [&mut k1, &mut k3] {
            k.sort_by(|a, b| b.response.total_cmp(&a.response));
            k.truncate(1500);
        }
        let ours = evaluate(&regions(&k1), img1.size(), &regions(&k3), img3.size(), &hom);
        let m1 = gray_as_mat(&img1).unwrap();
        let m3 = gray_as_mat(&img3).unwrap();
        let hm = Mat::from_slice_2d(&h).unwrap();
        let (mut cv1, mut cv3) = (to_cv(&k1), to_cv(&k3));
        let (mut rep, mut count) = (0f32, 0i32);
        opencv::features2d::evaluate_feature_detector_def(
            &m1, &m3, &hm, &mut cv1, &mut cv3, &mut rep, &mut count,
        )
        .unwrap();
        let r = ours.repeatability.unwrap();
        eprintln!(
            "{det}: ours repeatability {r:.4} ({} correspondences, visible {}/{}), OpenCV {rep:.4} ({count})",
            ours.correspondences, ours.visible1, ours.visible2
        );
        let fast = evaluate_with_grid(
            &regions(&k1),
            img1.size(),
            &regions(&k3),
            img3.size(),
            &hom,
            FAST_GRID_SAMPLES,
        )
        .repeatability
        .unwrap();
        eprintln!("{det}: ours with the sweep's coarser grid {fast:.4}");
        assert!(
            (fast - f64::from(rep)).abs() < 0.01,
            "{det}: {fast} vs {rep}"
        );
        assert!(
            (r - f64::from(rep)).abs() < 0.01,
            "{det}: ours {r} vs OpenCV {rep}"
        );
    }
}
