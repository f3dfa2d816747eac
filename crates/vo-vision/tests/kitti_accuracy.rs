//! Accuracy of the stereo odometry on real KITTI frames.

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::{carried_kitti_root, shared_data_dir};
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_geometry::Pose;
use vo_vision::runner::run_sequence;

struct Accuracy {
    mean_rel_translation_m: f64,
    mean_rel_rotation_deg: f64,
    end_point_percent: f64,
}

fn accuracy(gt: &[Pose], est: &[Pose]) -> Accuracy {
    let mut t_sum = 0.0;
    let mut r_sum = 0.0;
    let n = gt.len() - 1;
    for i in 0..n {
        let g = gt[i].inverse() * gt[i + 1];
        let p = est[i].inverse() * est[i + 1];
        let e = g.inverse() * p;
        t_sum += e.translation.vector.norm();
        r_sum += e.rotation.angle().to_degrees();
    }
    let length: f64 = gt
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum();
    let end = (gt[n].translation.vector - est[n].translation.vector).norm();
    Accuracy {
        mean_rel_translation_m: t_sum / n as f64,
        mean_rel_rotation_deg: r_sum / n as f64,
        end_point_percent: 100.0 * end / length,
    }
}

fn run(root: &std::path::Path, detector: DetectorKind) -> Accuracy {
    let seq = KittiSequence::open(root, "06", CameraPair::Gray, FrameSelection::default()).unwrap();
    let out = run_sequence(&seq, &OdometryConfig::with_detector(detector), |_, _| {}).unwrap();
    assert_eq!(out.poses_cam0.len(), seq.len());
    assert!(
        out.records.iter().skip(1).all(|r| !r.status.is_lost()),
        "lost frames: {:?}",
        out.records
            .iter()
            .filter(|r| r.status.is_lost())
            .map(|r| (r.frame, &r.status))
            .collect::<Vec<_>>()
    );
    let acc = accuracy(seq.ground_truth().unwrap(), &out.poses_cam0);
    let s = vo_vision::runner::RunSummary::from_records(&out.records);
    eprintln!(
        "{detector:>5}: rel t {:.2} cm, rel r {:.4} deg, end {:.2} %, kp {:.0}, stereo {:.0}, temporal {:.0}, inliers {:.0}, {:.1} ms/frame",
        acc.mean_rel_translation_m * 100.0, acc.mean_rel_rotation_deg, acc.end_point_percent, s.mean_keypoints_left, s.mean_stereo_matches, s.mean_temporal_matches, s.mean_pnp_inliers, s.median_frame_ms
    );
    acc
}

#[test]
fn carried_excerpt_every_detector_tracks() {
    for d in DetectorKind::PAPER {
        let acc = run(&carried_kitti_root(), d);
        assert!(acc.mean_rel_translation_m < 0.03, "{d}");
    }
}

#[test]
fn shared_51_frames_meet_the_accuracy_bar() {
    let Some(data) = shared_data_dir() else {
        eprintln!("NOTE: ../shared/data absent; the 51-frame accuracy test reads nothing");
        return;
    };
    for d in DetectorKind::PAPER {
        let acc = run(&data.join("kitti"), d);
        assert!(
            acc.mean_rel_translation_m <= 0.012,
            "{d}: {:.4} m",
            acc.mean_rel_translation_m
        );
        assert!(
            acc.mean_rel_rotation_deg <= 0.05,
            "{d}: {:.4} deg",
            acc.mean_rel_rotation_deg
        );
        assert!(
            acc.end_point_percent <= 1.0,
            "{d}: {:.3} %",
            acc.end_point_percent
        );
    }
}
