//! The raw EuRoC rig end to end: rectification puts matched features on one row, and the
//! stereo odometry on the rectified V1_01_easy frames (the MAV standing on the ground) reports
//! no motion. The carried 4 pairs run on a fresh clone; the 95 pairs of `../shared/data` when
//! they are beside the checkout.

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::euroc::open_euroc;
use vo_dataset::kalibr::{open_kalibr, KalibrInput};
use vo_dataset::testdata::{carried_euroc_dir, carried_kalibr_camchain, shared_euroc_dir};
use vo_dataset::{FrameSelection, GrayImage, StereoDataset};
use vo_vision::convert::gray_as_mat;
use vo_vision::rectified::RectifiedSequence;
use vo_vision::rectify::Side;
use vo_vision::runner::run_sequence;

use opencv::boxed_ref::BoxedRef;
use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::{imgproc, video};

/// Matched features of a rectified pair must share a row to better than this (median, px).
const MAX_RECTIFIED_MEDIAN_DY_PX: f64 = 0.15;
/// … and the raw pair must be clearly off, so the check can fail.
const MIN_RAW_MEDIAN_DY_PX: f64 = 3.0;

fn rectified(dir: &std::path::Path) -> RectifiedSequence {
    RectifiedSequence::new(open_euroc(dir, FrameSelection::default()).unwrap()).unwrap()
}

fn median(mut v: Vec<f64>) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Corners of the left image followed into the right image by pyramidal Lucas–Kanade (OpenCV),
/// kept when tracking back lands within 0.1 px of the start: sub-pixel correspondences found
/// without any row constraint, so they do not assume what is being tested. (Whole-pixel
/// keypoints would put up to ±0.5 px of rounding into every |Δy|.)
fn match_whole_image(left: &GrayImage, right: &GrayImage) -> Vec<([f64; 2], [f64; 2])> {
    let (l, r) = (gray_as_mat(left).unwrap(), gray_as_mat(right).unwrap());
    let mut corners = Vector::<Point2f>::new();
    imgproc::good_features_to_track(
        &l,
        &mut corners,
        1000,
        0.01,
        10.0,
        &Mat::default(),
        3,
        false,
        0.04,
    )
    .unwrap();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        50,
        0.001,
    )
    .unwrap();
    let track = |from: &BoxedRef<Mat>, to: &BoxedRef<Mat>, points: &Vector<Point2f>| {
        let mut next = points.clone();
        let (mut status, mut err) = (Vector::<u8>::new(), Vector::<f32>::new());
        video::calc_optical_flow_pyr_lk(
            from,
            to,
            points,
            &mut next,
            &mut status,
            &mut err,
            Size::new(21, 21),
            4,
            criteria,
            video::OPTFLOW_USE_INITIAL_FLOW,
            1e-4,
        )
        .unwrap();
        (next, status)
    };
    let (forward, ok_forward) = track(&l, &r, &corners);
    let (back, ok_back) = track(&r, &l, &forward);
    (0..corners.len())
        .filter(|&i| ok_forward.get(i).unwrap() == 1 && ok_back.get(i).unwrap() == 1)
        .filter_map(|i| {
            let (c, f, b) = (
                corners.get(i).unwrap(),
                forward.get(i).unwrap(),
                back.get(i).unwrap(),
            );
            ((c.x - b.x).hypot(c.y - b.y) < 0.1).then(|| {
                (
                    [f64::from(c.x), f64::from(c.y)],
                    [f64::from(f.x), f64::from(f.y)],
                )
            })
        })
        .collect()
}

/// Median |Δy| of matched features: raw, the raw matches moved by the rectification, and
/// features matched afresh in the rectified images.
fn row_offsets(seq: &RectifiedSequence, i: usize) -> (f64, f64, f64, usize) {
    let (raw_left, raw_right) = seq.raw().load_raw(i).unwrap();
    let raw = match_whole_image(&raw_left, &raw_right);
    let (l, r): (Vec<[f64; 2]>, Vec<[f64; 2]>) = raw.iter().copied().unzip();
    let rl = seq.rectifier().rectify_points(Side::Left, &l).unwrap();
    let rr = seq.rectifier().rectify_points(Side::Right, &r).unwrap();
    // Keep the matches with a plausible rectified disparity (in front of the rig, ≥ 0.3 m).
    let keep: Vec<usize> = (0..raw.len())
        .filter(|&k| (0.0..170.0).contains(&(rl[k][0] - rr[k][0])))
        .collect();
    let raw_dy = median(keep.iter().map(|&k| (l[k][1] - r[k][1]).abs()).collect());
    let moved_dy = median(keep.iter().map(|&k| (rl[k][1] - rr[k][1]).abs()).collect());
    let frame = seq.load(i).unwrap();
    let fresh = match_whole_image(&frame.left, &frame.right);
    let fresh_dy = median(fresh.iter().map(|(a, b)| (a[1] - b[1]).abs()).collect());
    (raw_dy, moved_dy, fresh_dy, keep.len())
}

#[test]
fn rectification_puts_matched_features_on_one_row() {
    let mut dirs = vec![carried_euroc_dir()];
    match shared_euroc_dir() {
        Some(d) => dirs.push(d),
        None => eprintln!("NOTE: ../shared/data/euroc not found: only the carried frames"),
    }
    for dir in dirs {
        let seq = rectified(&dir);
        let rig = seq.rig();
        // The EuRoC rig: 11.0 cm baseline, a rectified focal length near the raw ~457 px.
        assert!((rig.baseline - 0.1101).abs() < 0.0005, "{rig:?}");
        assert!((400.0..470.0).contains(&rig.camera.fx), "{rig:?}");
        let region = seq.valid_region();
        assert!(region.valid_fraction > 0.99, "{region:?}");
        for i in [0, seq.len() - 1] {
            let (raw, moved, fresh, n) = row_offsets(&seq, i);
            eprintln!(
                "{} frame {i}: median |dy| raw {raw:.2} px, raw matches rectified {moved:.3} px, matched in rectified images {fresh:.3} px ({n} matches)",
                dir.display()
            );
            assert!(n >= 50, "only {n} matches");
            assert!(raw >= MIN_RAW_MEDIAN_DY_PX, "raw {raw}");
            assert!(
                moved <= MAX_RECTIFIED_MEDIAN_DY_PX,
                "rectified points {moved}"
            );
            assert!(
                fresh <= MAX_RECTIFIED_MEDIAN_DY_PX,
                "rectified images {fresh}"
            );
        }
    }
}

#[test]
fn the_kalibr_rig_rectifies_as_the_euroc_one() {
    let mav0 = carried_euroc_dir().join("mav0");
    let kalibr = RectifiedSequence::new(
        open_kalibr(
            &KalibrInput {
                camchain: carried_kalibr_camchain(),
                left: mav0.join("cam0/data"),
                right: mav0.join("cam1/data"),
                times: None,
                ground_truth: None,
            },
            FrameSelection::default(),
        )
        .unwrap(),
    )
    .unwrap();
    let euroc = rectified(&carried_euroc_dir());
    let (a, b) = (kalibr.rig(), euroc.rig());
    assert!((a.camera.fx - b.camera.fx).abs() < 1e-6 && (a.baseline - b.baseline).abs() < 1e-9);
    let (ka, kb) = (kalibr.load(2).unwrap(), euroc.load(2).unwrap());
    assert_eq!(ka.left, kb.left);
    assert_eq!(ka.right, kb.right);
    assert!(kalibr.ground_truth().is_none());
}

/// End translation (m) and rotation (degrees) of a run, the largest translation on the way,
/// and the end pose's translation (m) and rotation (degrees) errors against the ground truth.
fn standing_still(seq: &RectifiedSequence, detector: DetectorKind) -> (f64, f64, f64, f64, f64) {
    let out = run_sequence(seq, &OdometryConfig::with_detector(detector), |_, _| {}).unwrap();
    let lost: Vec<_> = out
        .records
        .iter()
        .filter(|r| r.status.is_lost())
        .map(|r| r.frame)
        .collect();
    assert!(lost.is_empty(), "{detector}: lost frames {lost:?}");
    let last = out.poses_cam0.last().unwrap();
    let furthest = out
        .poses_cam0
        .iter()
        .map(|p| p.translation.vector.norm())
        .fold(0.0, f64::max);
    let gt_last = seq.timed_ground_truth().unwrap().poses.last().unwrap();
    (
        last.translation.vector.norm(),
        last.rotation.angle().to_degrees(),
        furthest,
        (last.translation.vector - gt_last.translation.vector).norm(),
        last.rotation.angle_to(&gt_last.rotation).to_degrees(),
    )
}

/// The ground truth moves about 2 mm over the 95 frames; a drifting odometry moves far more.
const MAX_STANDING_TRANSLATION_M: f64 = 0.005;
/// The "well under 0.5°". The ground truth turns 0.15° in this window, about another
/// axis than the estimates (its orientation is known to be imprecise in V1_01), so rotation is
/// checked against standing still, not against it.
const MAX_STANDING_ROTATION_DEG: f64 = 0.35;
/// The end position against the ground truth's (which moves 2.3 mm): a wrong camera frame
/// would send the estimate's millimetres along another axis.
const MAX_TRANSLATION_ERROR_M: f64 = 0.003;

#[test]
fn standing_still_every_detector_reports_no_motion_on_the_carried_pairs() {
    standing_still_every_detector(&carried_euroc_dir(), "4 carried pairs");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): 95 shared pairs"]
fn standing_still_every_detector_reports_no_motion_on_the_shared_pairs() {
    match shared_euroc_dir() {
        Some(dir) => standing_still_every_detector(&dir, "95 shared pairs"),
        None => eprintln!("NOTE: ../shared/data/euroc not found: the 95-pair run read nothing"),
    }
}

fn standing_still_every_detector(dir: &std::path::Path, what: &str) {
    let seq = rectified(dir);
    let gt = seq.timed_ground_truth().expect("ground truth");
    assert_eq!(gt.len(), seq.len());
    let gt_moved = gt.poses.last().unwrap().translation.vector.norm();
    let gt_turned = gt.poses.last().unwrap().rotation.angle().to_degrees();
    eprintln!(
        "ground truth: end {:.2} mm, {gt_turned:.4} deg",
        gt_moved * 1e3
    );
    for detector in [
        DetectorKind::Fast,
        DetectorKind::Gftt,
        DetectorKind::Orb,
        DetectorKind::Brisk,
        DetectorKind::Kaze,
    ] {
        let (t, r, furthest, t_error, r_error) = standing_still(&seq, detector);
        eprintln!(
            "{detector:>5} over {what}: end {:.2} mm, {r:.4} deg (against the ground truth {:.2} mm, {r_error:.4} deg); furthest {:.2} mm (ground truth moved {:.2} mm)",
            t * 1e3,
            t_error * 1e3,
            furthest * 1e3,
            gt_moved * 1e3
        );
        assert!(
            furthest < MAX_STANDING_TRANSLATION_M,
            "{detector}: {furthest} m"
        );
        assert!(r < MAX_STANDING_ROTATION_DEG, "{detector}: {r} deg");
        assert!(
            t_error < MAX_TRANSLATION_ERROR_M,
            "{detector}: {t_error} m off the ground truth"
        );
    }
}
