//! Accuracy of the stereo odometry on real KITTI frames, measured with the project's metrics.
//!
//! Issue 3's bar on KITTI 06 frames 0–50, asserted for every paper detector with the defaults:
//! per-frame relative translation error ≤ 1.2 cm, rotation ≤ 0.05°, end-point error ≤ 1.0 % of
//! the path, APE RMSE after SE(3) alignment ≤ 0.10 m. Measured (docs/odometry.md): 0.89–1.02 cm,
//! 0.0395–0.0412°, 0.68–0.73 %, 0.024–0.039 m. Without the learnt disparity offset the scale
//! is 0.7 % long and the APE 0.11–0.13 m. XFeat, the learned detector beyond the paper, is held
//! to the same bar.

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::{carried_kitti_root, shared_data_dir};
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_metrics::RunAccuracy;
use vo_vision::runner::{run_sequence, RunSummary};

/// The paper's five and XFeat.
fn detectors() -> impl Iterator<Item = DetectorKind> {
    DetectorKind::PAPER.into_iter().chain([DetectorKind::Xfeat])
}

fn run(root: &std::path::Path, detector: DetectorKind) -> RunAccuracy {
    let seq = KittiSequence::open(root, "06", CameraPair::Gray, FrameSelection::default()).unwrap();
    let out = run_sequence(&seq, &OdometryConfig::with_detector(detector), |_, _| {}).unwrap();
    assert_eq!(out.poses_cam0.len(), seq.len());
    let lost: Vec<_> = out
        .records
        .iter()
        .filter(|r| r.status.is_lost())
        .map(|r| (r.frame, r.status.clone()))
        .collect();
    assert!(lost.is_empty(), "{detector}: lost frames {lost:?}");
    let acc = RunAccuracy::compute(seq.ground_truth().unwrap(), &out.poses_cam0).unwrap();
    let s = RunSummary::from_records(&out.records);
    eprintln!(
        "{detector:>5}: per frame {:.2} cm {:.4} deg, end {:.2} %, APE {:.3} m; kp {:.0}, stereo {:.0}, temporal {:.0}, inliers {:.0}",
        acc.rpe_translation_mean_m * 100.0,
        acc.rpe_rotation_mean_deg,
        acc.end_point_error_percent,
        acc.ape_se3_rmse_m,
        s.mean_keypoints_left,
        s.mean_stereo_matches,
        s.mean_temporal_matches,
        s.mean_pnp_inliers
    );
    acc
}

/// One test per detector, so the test threads run them side by side.
#[test]
fn carried_excerpt_fast_tracks() {
    carried_excerpt_tracks(DetectorKind::Fast);
}

#[test]
fn carried_excerpt_gftt_tracks() {
    carried_excerpt_tracks(DetectorKind::Gftt);
}

#[test]
fn carried_excerpt_orb_tracks() {
    carried_excerpt_tracks(DetectorKind::Orb);
}

#[test]
fn carried_excerpt_brisk_tracks() {
    carried_excerpt_tracks(DetectorKind::Brisk);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): KAZE, about 1 s a frame, 21 s"]
fn carried_excerpt_kaze_tracks() {
    carried_excerpt_tracks(DetectorKind::Kaze);
}

#[test]
fn carried_excerpt_xfeat_tracks() {
    carried_excerpt_tracks(DetectorKind::Xfeat);
}

#[test]
fn every_detector_has_its_carried_excerpt_test() {
    // The tests above, by name: a detector added to the paper's list needs its own.
    let tested = [
        DetectorKind::Fast,
        DetectorKind::Gftt,
        DetectorKind::Orb,
        DetectorKind::Brisk,
        DetectorKind::Kaze,
        DetectorKind::Xfeat,
    ];
    assert!(detectors().all(|d| tested.contains(&d)));
}

fn carried_excerpt_tracks(d: DetectorKind) {
    {
        let acc = run(&carried_kitti_root(), d);
        // 11 frames, 12 m: the 51-frame translation bound. The ground truth's rotation jitters
        // by 0.1–0.15° a frame over these first frames (every detector sees the same), so the
        // rotation bound is looser than the 51-frame mean's.
        assert!(
            acc.rpe_translation_mean_m < 0.0135,
            "{d}: {:.4} m",
            acc.rpe_translation_mean_m
        );
        assert!(
            acc.rpe_rotation_mean_deg < 0.15,
            "{d}: {:.4} deg",
            acc.rpe_rotation_mean_deg
        );
    }
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): 51 shared frames"]
fn shared_51_frames_accuracy() {
    let Some(data) = shared_data_dir() else {
        eprintln!("NOTE: ../shared/data absent; the 51-frame accuracy test reads nothing");
        return;
    };
    for d in detectors() {
        let acc = run(&data.join("kitti"), d);
        let (t_bound, ape_bound) = (0.012, 0.10);
        assert!(
            acc.rpe_translation_mean_m <= t_bound,
            "{d}: {:.4} m",
            acc.rpe_translation_mean_m
        );
        assert!(
            acc.rpe_rotation_mean_deg <= 0.05,
            "{d}: {:.4} deg",
            acc.rpe_rotation_mean_deg
        );
        assert!(
            acc.end_point_error_percent <= 1.0,
            "{d}: {:.3} %",
            acc.end_point_error_percent
        );
        assert!(
            acc.ape_se3_rmse_m <= ape_bound,
            "{d}: {:.3} m",
            acc.ape_se3_rmse_m
        );
    }
}
