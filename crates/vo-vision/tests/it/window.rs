//! The sliding window behind the stereo front-end (`odometry.backend: window`, issue 34) on the
//! carried KITTI 06 frames: every frame has a window record and a finite pose, a lost frame
//! falls back and the next one anchors the window again, and the window's accuracy stays the
//! front-end's on frames where the front-end is already good. Reads the frames the project
//! carries (crates/vo-dataset/testdata), nothing from ../shared.

use crate::common;

use vo_config::{Backend, DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{
    save_gray_png, CameraPair, FrameSelection, GrayImage, KittiSequence, StereoDataset,
};
use vo_metrics::RunAccuracy;
use vo_vision::runner::run_sequence;
use vo_vision::{WindowFallback, WindowStep};

/// Between what anchored tracks fit to on the carried frames (0.047 px²) and what tracks
/// that drift with each frame's detected feature fit to (0.091 px²).
const MAX_MEDIAN_COST_PER_OBSERVATION: f64 = 0.065;

fn windowed(detector: DetectorKind) -> OdometryConfig {
    OdometryConfig {
        backend: Backend::Window(Box::default()),
        ..OdometryConfig::with_detector(detector)
    }
}

#[test]
fn every_frame_goes_through_the_window_and_the_accuracy_holds() {
    let seq = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let gt = seq.ground_truth().unwrap().to_vec();
    let plain = run_sequence(
        &seq,
        &OdometryConfig::with_detector(DetectorKind::Fast),
        |_, _| {},
    )
    .unwrap();
    let out = run_sequence(&seq, &windowed(DetectorKind::Fast), |_, _| {}).unwrap();
    assert!(plain
        .records
        .iter()
        .all(|r| r.window.is_none() && r.timings.window_ms.is_none()));
    let steps: Vec<WindowStep> = out
        .records
        .iter()
        .map(|r| r.window.as_ref().expect("a window record").step)
        .collect();
    assert_eq!(steps[0], WindowStep::Anchor);
    // About a metre a frame: every frame moves beyond the keyframe distance.
    assert!(
        steps[1..].iter().all(|s| *s == WindowStep::Keyframe),
        "{steps:?}"
    );
    for r in &out.records[1..] {
        let w = r.window.as_ref().unwrap();
        assert!(
            w.observations > 1000 && w.final_cost <= w.initial_cost,
            "{w:?}"
        );
        assert!(r.timings.window_ms.is_some_and(|ms| ms > 0.0));
    }
    // A track's observations stay on the point its first sighting saw (TrackPoint): the
    // adjusted window fits them to 0.047 px² per observation (median). Tracks that followed
    // each frame's detected feature instead drifted off it and fitted to 0.091.
    let mut per_observation: Vec<f64> = out.records[1..]
        .iter()
        .map(|r| {
            let w = r.window.as_ref().unwrap();
            w.final_cost / w.observations as f64
        })
        .collect();
    per_observation.sort_by(f64::total_cmp);
    let median = per_observation[per_observation.len() / 2];
    assert!(
        median < MAX_MEDIAN_COST_PER_OBSERVATION,
        "median robust cost {median:.4} px² per observation"
    );
    let a = RunAccuracy::compute(&gt, &plain.poses_cam0).unwrap();
    let b = RunAccuracy::compute(&gt, &out.poses_cam0).unwrap();
    eprintln!(
        "APE {:.4} m front-end, {:.4} m window",
        a.ape_se3_rmse_m, b.ape_se3_rmse_m
    );
    assert!(
        b.ape_se3_rmse_m < 1.5 * a.ape_se3_rmse_m + 0.005,
        "{} {}",
        b.ape_se3_rmse_m,
        a.ape_se3_rmse_m
    );
    assert_ne!(
        plain.poses_cam0, out.poses_cam0,
        "the window moved the poses"
    );
}

#[test]
fn a_lost_frame_falls_back_and_the_next_anchors_the_window_again() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("kitti");
    vo_dataset::testdata::copy_tree(&carried_kitti_root(), &root).unwrap();
    for side in ["image_0", "image_1"] {
        let path = root.join("sequences/06").join(side).join("000004.png");
        save_gray_png(&path, &GrayImage::filled(1226, 370, 0)).unwrap();
    }
    let seq =
        KittiSequence::open(&root, "06", CameraPair::Gray, FrameSelection::default()).unwrap();
    let out = run_sequence(&seq, &windowed(DetectorKind::Orb), |_, _| {}).unwrap();
    let w = |i: usize| out.records[i].window.clone().expect("a window record");
    assert!(out.records[4].status.is_lost());
    assert_eq!(w(4).fallback, Some(WindowFallback::LostFrame), "{:?}", w(4));
    assert_eq!(w(5).step, WindowStep::Anchor, "{:?}", w(5));
    assert_eq!(w(6).step, WindowStep::Keyframe, "{:?}", w(6));
    assert!(out
        .poses_cam0
        .iter()
        .all(|p| p.translation.vector.iter().all(|v| v.is_finite())));
    let text = serde_json::to_string(&common::without_timings(&out.records)).unwrap();
    assert!(!text.contains("NaN"), "records hold no NaN");
}
