//! The sliding window behind the monocular pipeline (`mono.backend: window`, issue 34): every
//! tracked frame goes through it, a lost frame ends it, and on a synthetic town drive it holds
//! the map's scale where the report's pipeline drifts. The carried excerpt always; the town
//! drive (rendered by vo-synth) in the slow tier.

use vo_config::{Backend, MonoConfig};
use vo_dataset::testdata::{carried_kitti_root, CARRIED_KITTI_SEQUENCE};
use vo_dataset::{FrameSelection, LeftCamera};
use vo_metrics::{align, ape, AlignMode};
use vo_mono::{run_mono, MonoSequence, MonoStatus};
use vo_vision::{WindowFallback, WindowStep};

fn windowed() -> MonoConfig {
    MonoConfig {
        backend: Backend::Window(Box::default()),
        ..MonoConfig::default()
    }
}

fn carried() -> MonoSequence {
    MonoSequence::kitti(
        &carried_kitti_root(),
        CARRIED_KITTI_SEQUENCE,
        LeftCamera::Gray,
        FrameSelection::default(),
    )
    .unwrap()
}

fn ape_sim3(poses: &[vo_geometry::Pose], gt: &[vo_geometry::Pose]) -> f64 {
    let a = align(poses, gt, AlignMode::Sim3, None).unwrap();
    ape(gt, &a.apply(poses)).unwrap().translation_m.rmse
}

#[test]
fn every_tracked_frame_goes_through_the_window() {
    let seq = carried();
    vo_vision::set_threads(1).unwrap();
    let out = run_mono(&seq, &windowed(), false, |_, _| {}).unwrap();
    let tracked: Vec<_> = out
        .records
        .iter()
        .filter(|r| r.status == MonoStatus::Ok)
        .collect();
    // The bootstrap takes the first frames of the eleven.
    assert!(tracked.len() >= 4, "{} tracked frames", tracked.len());
    for r in &tracked {
        let w = r.window.as_ref().expect("a tracked frame's window record");
        assert!(w.fallback.is_none(), "{w:?}");
        assert!(r.timings.window_ms.is_some());
    }
    assert_eq!(tracked[0].window.as_ref().unwrap().step, WindowStep::Anchor);
    // Over a few frames the camera moves less than half the bootstrap baseline (the map's
    // unit): the frames are localised against the window's landmarks.
    for r in &tracked[1..] {
        let w = r.window.as_ref().unwrap();
        assert!(
            matches!(w.step, WindowStep::Localised | WindowStep::Keyframe) && w.observations > 100,
            "{w:?}"
        );
    }
    let gt = seq.ground_truth().unwrap();
    let e = ape_sim3(&out.poses, gt);
    assert!(e < 0.05, "APE Sim(3) {e} m");
    // Without a back-end the records carry no window.
    let plain = run_mono(&seq, &MonoConfig::default(), false, |_, _| {}).unwrap();
    assert!(plain.records.iter().all(|r| r.window.is_none()));
}

#[test]
fn a_lost_frame_ends_the_window() {
    let seq = carried();
    let mut config = windowed();
    config.recovery.min_landmarks = 1_000_000;
    config.bootstrap.baseline_frames = Some(2);
    let out = run_mono(&seq, &config, false, |_, _| {}).unwrap();
    let lost: Vec<_> = out.records.iter().filter(|r| r.status.is_lost()).collect();
    assert!(!lost.is_empty());
    for r in lost {
        let w = r.window.as_ref().expect("the loss is in the window record");
        assert_eq!(w.fallback, Some(WindowFallback::LostFrame), "{w:?}");
    }
    assert!(out
        .poses
        .iter()
        .all(|p| p.translation.vector.iter().all(|v| v.is_finite())));
}

/// Measured: APE Sim(3) 1.847 m without the window, 0.314 m with it, over the first 160
/// frames of the loop (docs/odometry.md, The sliding window).
#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): 160 rendered frames, run twice at ~100 ms a frame"]
fn the_window_holds_the_scale_on_a_synthetic_town_drive() {
    let dir = tempfile::tempdir().unwrap();
    let config = vo_synth::SynthConfig {
        frames: Some(160),
        ..vo_synth::SynthConfig::default()
    };
    vo_synth::write_sequence(&config, dir.path(), "00").unwrap();
    let seq = MonoSequence::kitti(
        dir.path(),
        "00",
        LeftCamera::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    vo_vision::set_threads(1).unwrap();
    let gt = seq.ground_truth().unwrap().to_vec();
    let plain = run_mono(&seq, &MonoConfig::default(), false, |_, _| {}).unwrap();
    let window = run_mono(&seq, &windowed(), false, |_, _| {}).unwrap();
    let (a, b) = (ape_sim3(&plain.poses, &gt), ape_sim3(&window.poses, &gt));
    eprintln!("town drive, 160 frames: APE Sim(3) {a:.3} m without the window, {b:.3} m with it");
    assert!(b <= 1.0, "APE Sim(3) {b} m with the window");
    assert!(b < 0.5 * a, "{b} m with the window, {a} m without");
}
