//! The KLT cases of the agreement test and the KLT benchmark: the real KITTI 06 frames the
//! project carries, GFTT corners of frame k started one pixel off, and OpenCV's tracker as the
//! reference.

use nalgebra::Point2;
use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector, CV_8UC1};
use opencv::prelude::*;
use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, GrayImage, KittiSequence, StereoDataset};
use vo_vision::klt::{KLT_CONVERGED_PX, KLT_MAX_CORRECTION_PX, KLT_MAX_ITERATIONS, KLT_WINDOW_PX};
use vo_vision::FeatureExtractor;

fn mat(image: &GrayImage) -> Mat {
    let m = Mat::new_rows_cols_with_data(image.height as i32, image.width as i32, &image.data)
        .unwrap()
        .try_clone()
        .unwrap();
    assert_eq!(m.typ(), CV_8UC1);
    m
}

/// OpenCV's pyramidal LK at level 0 with the module's constants (the implementation this
/// project used before the plain-Rust one).
pub fn opencv_lk(
    reference: &GrayImage,
    current: &GrayImage,
    points: &[Point2<f64>],
    guesses: &[Point2<f64>],
) -> Vec<Option<Point2<f64>>> {
    let prev: Vector<Point2f> = points
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let mut next: Vector<Point2f> = guesses
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let mut status = Vector::<u8>::new();
    let mut err = Vector::<f32>::new();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        KLT_MAX_ITERATIONS,
        KLT_CONVERGED_PX,
    )
    .unwrap();
    opencv::video::calc_optical_flow_pyr_lk(
        &mat(reference),
        &mat(current),
        &prev,
        &mut next,
        &mut status,
        &mut err,
        Size::new(KLT_WINDOW_PX, KLT_WINDOW_PX),
        0,
        criteria,
        opencv::video::OPTFLOW_USE_INITIAL_FLOW,
        1e-4,
    )
    .unwrap();
    guesses
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let p = next.get(i).unwrap();
            let p = Point2::new(f64::from(p.x), f64::from(p.y));
            (status.get(i).unwrap() != 0 && (p - g).norm() <= KLT_MAX_CORRECTION_PX).then_some(p)
        })
        .collect()
}

/// A frame pair, the points of the first and the guesses of their positions in the second.
pub struct Case {
    pub reference: GrayImage,
    pub current: GrayImage,
    pub points: Vec<Point2<f64>>,
    pub guesses: Vec<Point2<f64>>,
}

/// GFTT corners of each carried frame, their positions in the next frame found by OpenCV from
/// the same spot, and guesses one pixel off diagonally from those.
pub fn cases() -> Vec<Case> {
    let seq = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let config = OdometryConfig::with_detector(DetectorKind::Gftt);
    let mut gftt = FeatureExtractor::new(
        config.detector,
        config.descriptor(),
        &config.detector_params,
    )
    .unwrap();
    (0..seq.len() - 1)
        .map(|k| {
            let reference = seq.load(k).unwrap().left;
            let current = seq.load(k + 1).unwrap().left;
            let points: Vec<Point2<f64>> = gftt
                .detect(&reference)
                .unwrap()
                .iter()
                .map(|kp| Point2::new(f64::from(kp.x), f64::from(kp.y)))
                .collect();
            let tracked = opencv_lk(&reference, &current, &points, &points);
            let (points, guesses) = points
                .iter()
                .zip(tracked)
                .filter_map(|(p, t)| {
                    t.map(|t| (*p, Point2::new(t.x.round() + 1.0, t.y.round() - 1.0)))
                })
                .unzip();
            Case {
                reference,
                current,
                points,
                guesses,
            }
        })
        .collect()
}
