//! The speed benchmark's bookkeeping and the parallel extraction it times, on the carried KITTI
//! excerpt. No assertion here is about speed (that is `vobench bench`'s job): they check that
//! the figures are formed as documented and that two-thread extraction changes nothing but
//! the time.

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_vision::bench::bench_odometry;
use vo_vision::runner::run_sequence;

fn carried(last: usize) -> KittiSequence {
    KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection {
            first: 0,
            last: Some(last),
            step: 1,
        },
    )
    .unwrap()
}

#[test]
fn bench_figures_are_medians_of_the_tracked_frames() {
    let seq = carried(3);
    let frames: Vec<_> = (0..seq.len()).map(|i| seq.load(i).unwrap()).collect();
    let config = OdometryConfig::with_detector(DetectorKind::Fast);
    let result = bench_odometry(&frames, seq.rig(), &config, 2).unwrap();
    assert_eq!(result.repeats.len(), 2);
    assert_eq!(
        result.timed_frames, 3,
        "4 frames, the first only starts the track"
    );
    for r in &result.repeats {
        assert!(r.floor_ms > 0.0 && r.frame_ms > 0.0);
        assert!((r.ratio - r.frame_ms / r.floor_ms).abs() < 1e-12);
        // FAST with ORB descriptors: separate detect and describe calls, both timed.
        assert!(r.detect_ms > 0.0 && r.describe_ms > 0.0);
        // Every tracked frame matched in stereo and in time and estimated a motion.
        assert!(r.stereo_match_ms > 0.0 && r.temporal_match_ms > 0.0 && r.pnp_ms > 0.0);
        // The stages are parts of the frame: their medians cannot exceed the frame's median
        // by more than the spread between frames, which is far below a whole frame here.
        let stages =
            r.detect_ms + r.describe_ms + r.stereo_match_ms + r.temporal_match_ms + r.pnp_ms;
        assert!(
            stages < 1.5 * r.frame_ms,
            "stages {stages} ms vs frame {} ms",
            r.frame_ms
        );
    }
    let median_ratio = result.median_of(|r| r.ratio);
    let (lo, hi) = (
        result
            .repeats
            .iter()
            .map(|r| r.ratio)
            .fold(f64::INFINITY, f64::min),
        result.repeats.iter().map(|r| r.ratio).fold(0.0, f64::max),
    );
    assert!(lo <= median_ratio && median_ratio <= hi);
}

#[test]
fn parallel_extraction_gives_the_same_trajectory_and_records() {
    let seq = carried(6);
    for detector in [DetectorKind::Gftt, DetectorKind::Orb] {
        let sequential = OdometryConfig::with_detector(detector);
        let parallel = OdometryConfig {
            parallel_extraction: true,
            ..sequential.clone()
        };
        let a = run_sequence(&seq, &sequential, |_, _| {}).unwrap();
        let b = run_sequence(&seq, &parallel, |_, _| {}).unwrap();
        assert_eq!(a.poses_cam0, b.poses_cam0, "{detector}");
        for (ra, rb) in a.records.iter().zip(&b.records) {
            let mut rb = rb.clone();
            rb.timings = ra.timings;
            assert_eq!(ra, &rb, "{detector} frame {}", ra.frame);
        }
        assert!(a.records.iter().skip(1).all(|r| !r.status.is_lost()));
    }
}
