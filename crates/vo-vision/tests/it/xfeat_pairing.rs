//! XFeat as a detector and as a descriptor, alone and paired with OpenCV's, on a carried KITTI
//! frame; and the errors a run that asks for it gets.

use vo_config::{DescriptorKind, DetectorKind, DetectorParams};
use vo_dataset::testdata::carried_kitti_root;
use vo_vision::{Descriptors, FeatureExtractor, VisionError};

fn frame() -> vo_dataset::GrayImage {
    let path = carried_kitti_root().join("sequences/06/image_0/000000.png");
    vo_dataset::load_gray_png(&path).unwrap()
}

fn float_rows(d: &Descriptors) -> (&[f32], usize) {
    match d {
        Descriptors::Float { data, dims } => (data, *dims),
        Descriptors::Binary { .. } => panic!("expected float descriptors"),
    }
}

#[test]
fn native_xfeat_gives_unit_64_float_descriptors_and_describing_its_own_keypoints_agrees() {
    let image = frame();
    let params = DetectorParams::default();
    let mut native =
        FeatureExtractor::new(DetectorKind::Xfeat, DescriptorKind::Xfeat, &params).unwrap();
    assert!(native.is_native());
    let e = native.extract(&image).unwrap();
    assert_eq!(e.keypoints.len(), params.xfeat.top_k);
    let (data, dims) = float_rows(&e.descriptors);
    assert_eq!(dims, 64);
    for row in data.chunks_exact(dims) {
        let norm: f32 = row.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-4, "norm {norm}");
    }
    // Scores descend, and are the keypoints' responses.
    assert!(e
        .keypoints
        .windows(2)
        .all(|w| w[0].response >= w[1].response));
    // Describing the same positions through the descriptor path gives the same rows.
    let (kept, again) = native.describe(&image, &e.keypoints[..50]).unwrap();
    assert_eq!(kept.len(), 50);
    let (again, _) = float_rows(&again);
    let worst = again
        .iter()
        .zip(&data[..50 * dims])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 1e-6,
        "describe differs from detect-and-compute by {worst}"
    );
}

#[test]
fn xfeat_pairs_with_opencv_either_way() {
    let image = frame();
    let params = DetectorParams::default();
    // FAST keypoints, XFeat descriptors: every keypoint described.
    let mut fast_xfeat =
        FeatureExtractor::new(DetectorKind::Fast, DescriptorKind::Xfeat, &params).unwrap();
    let e = fast_xfeat.extract(&image).unwrap();
    let (data, dims) = float_rows(&e.descriptors);
    assert!(
        e.keypoints.len() > 1000,
        "{} FAST keypoints",
        e.keypoints.len()
    );
    assert_eq!(data.len(), e.keypoints.len() * dims);
    assert!(e.describe_ms > 0.0);
    // XFeat keypoints, ORB descriptors: binary rows, a few border keypoints may be dropped.
    let mut xfeat_orb =
        FeatureExtractor::new(DetectorKind::Xfeat, DescriptorKind::Orb, &params).unwrap();
    let e = xfeat_orb.extract(&image).unwrap();
    match &e.descriptors {
        Descriptors::Binary { bytes_per_row, .. } => assert_eq!(*bytes_per_row, 32),
        Descriptors::Float { .. } => panic!("ORB gave floats"),
    }
    assert_eq!(e.descriptors.len(), e.keypoints.len());
    assert!(e.keypoints.len() > 3000 && e.keypoints.len() <= params.xfeat.top_k);
}

#[test]
fn missing_weights_fail_only_runs_that_ask_for_xfeat() {
    let mut params = DetectorParams::default();
    params.xfeat.weights = Some("/nonexistent/xfeat.pt".into());
    FeatureExtractor::new(DetectorKind::Fast, DescriptorKind::Orb, &params).unwrap();
    for (det, desc) in [
        (DetectorKind::Xfeat, DescriptorKind::Xfeat),
        (DetectorKind::Gftt, DescriptorKind::Xfeat),
    ] {
        match FeatureExtractor::new(det, desc, &params) {
            Err(VisionError::Xfeat(e)) => {
                assert!(e.to_string().contains("scripts/setup.sh"), "{e}");
                assert!(e.is_input_error());
            }
            Err(e) => panic!("{det}/{desc}: {e}"),
            Ok(_) => panic!("{det}/{desc}: loaded without weights"),
        }
    }
}

#[test]
fn an_image_smaller_than_32_px_is_an_input_error() {
    let params = DetectorParams::default();
    let mut x = FeatureExtractor::new(DetectorKind::Xfeat, DescriptorKind::Xfeat, &params).unwrap();
    let tiny = vo_dataset::GrayImage::filled(40, 20, 128);
    match x.extract(&tiny) {
        Err(VisionError::Xfeat(e)) => assert!(e.to_string().contains("40x20"), "{e}"),
        other => panic!("{other:?}"),
    }
}
