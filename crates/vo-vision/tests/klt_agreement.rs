//! The plain-Rust Lucas–Kanade (`klt::refine_matches`) against OpenCV's `calcOpticalFlowPyrLK`
//! at one pyramid level with the same window, criteria and thresholds, on the real KITTI 06
//! frames the project carries: GFTT corners of frame k, started one pixel off (a detector's
//! quantisation), tracked into frame k + 1.

use nalgebra::Point2;
use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector, CV_8UC1};
use opencv::prelude::*;
use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, GrayImage, KittiSequence, StereoDataset};
use vo_vision::klt::{
    refine_matches, KLT_CONVERGED_PX, KLT_MAX_CORRECTION_PX, KLT_MAX_ITERATIONS, KLT_WINDOW_PX,
};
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
fn opencv_lk(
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

struct Case {
    reference: GrayImage,
    current: GrayImage,
    points: Vec<Point2<f64>>,
    guesses: Vec<Point2<f64>>,
}

/// GFTT corners of each carried frame, their positions in the next frame found by OpenCV from
/// the same spot, and guesses one pixel off diagonally from those.
fn cases() -> Vec<Case> {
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

#[test]
fn agrees_with_opencv_on_real_frames() {
    let mut differences = Vec::new();
    let (mut both, mut only_ours, mut only_opencv) = (0usize, 0usize, 0usize);
    for case in cases() {
        let ours =
            refine_matches(&case.reference, &case.current, &case.points, &case.guesses).unwrap();
        let theirs = opencv_lk(&case.reference, &case.current, &case.points, &case.guesses);
        for (a, b) in ours.iter().zip(&theirs) {
            match (a, b) {
                (Some(a), Some(b)) => {
                    both += 1;
                    differences.push((a - b).norm());
                }
                (Some(_), None) => only_ours += 1,
                (None, Some(_)) => only_opencv += 1,
                (None, None) => {}
            }
        }
    }
    differences.sort_by(f64::total_cmp);
    let quantile = |q: f64| differences[((differences.len() - 1) as f64 * q) as usize];
    eprintln!(
        "{both} tracked by both ({only_ours} only by ours, {only_opencv} only by OpenCV); \
         |ours - OpenCV| median {:.4} px, 90 % {:.4} px, 99 % {:.4} px",
        quantile(0.5),
        quantile(0.9),
        quantile(0.99)
    );
    assert!(both > 5_000, "{both}");
    // The two differ in fixed- versus floating-point arithmetic and in border handling (OpenCV
    // replicates the border; this one refuses windows that leave the image).
    assert!(quantile(0.5) < 0.01, "median {}", quantile(0.5));
    assert!(quantile(0.9) < 0.05, "90 % {}", quantile(0.9));
    let disagree = (only_ours + only_opencv) as f64 / both as f64;
    assert!(disagree < 0.02, "{only_ours} + {only_opencv} of {both}");
}

#[test]
fn time_against_opencv() {
    // Not an assertion on speed (that is `vobench bench`'s job): prints both implementations'
    // time on the same points, alternating, for the closing notes. OpenCV at one thread, as in
    // the odometry.
    vo_vision::set_opencv_threads(1).unwrap();
    let cases = cases();
    let points: usize = cases.iter().map(|c| c.points.len()).sum();
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        let t = std::time::Instant::now();
        for c in &cases {
            std::hint::black_box(
                refine_matches(&c.reference, &c.current, &c.points, &c.guesses).unwrap(),
            );
        }
        ours.push(t.elapsed().as_secs_f64());
        let t = std::time::Instant::now();
        for c in &cases {
            std::hint::black_box(opencv_lk(&c.reference, &c.current, &c.points, &c.guesses));
        }
        theirs.push(t.elapsed().as_secs_f64());
    }
    ours.sort_by(f64::total_cmp);
    theirs.sort_by(f64::total_cmp);
    eprintln!(
        "{points} points: ours {:.2} µs/point, OpenCV {:.2} µs/point (medians of 5)",
        ours[2] * 1e6 / points as f64,
        theirs[2] * 1e6 / points as f64
    );
}
