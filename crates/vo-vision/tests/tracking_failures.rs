//! Frames where tracking must fail — black, repeated, unreadable — on a copy of the carried KITTI
//! excerpt: nothing panics, every frame gets a pose, the record names the reason and the
//! fallback, and tracking resumes on the next good frame.

use std::path::Path;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{
    save_gray_png, CameraPair, FrameSelection, GrayImage, KittiSequence, StereoDataset,
};
use vo_vision::runner::{run_sequence, RunSummary};
use vo_vision::FrameStatus;

fn copy_dir(from: &Path, to: &Path) {
    vo_dataset::testdata::copy_tree(from, to).unwrap();
}

#[test]
fn black_repeated_and_unreadable_frames_get_poses_and_reasons() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("kitti");
    copy_dir(&carried_kitti_root(), &root);
    let seq_dir = root.join("sequences/06");
    // Frame 3 black, frame 6 a repeat of frame 5, frame 8's right image truncated.
    for side in ["image_0", "image_1"] {
        save_gray_png(
            &seq_dir.join(side).join("000003.png"),
            &GrayImage::filled(1226, 370, 0),
        )
        .unwrap();
        std::fs::copy(
            seq_dir.join(side).join("000005.png"),
            seq_dir.join(side).join("000006.png"),
        )
        .unwrap();
    }
    let right8 = seq_dir.join("image_1/000008.png");
    let bytes = std::fs::read(&right8).unwrap();
    std::fs::write(&right8, &bytes[..bytes.len() / 3]).unwrap();

    let seq =
        KittiSequence::open(&root, "06", CameraPair::Gray, FrameSelection::default()).unwrap();
    let out = run_sequence(
        &seq,
        &OdometryConfig::with_detector(DetectorKind::Fast),
        |_, _| {},
    )
    .unwrap();
    assert_eq!(out.poses_cam0.len(), 11);
    assert!(out
        .poses_cam0
        .iter()
        .all(|p| p.to_homogeneous().iter().all(|v| v.is_finite())));

    let lost: Vec<(usize, String, String)> = out
        .records
        .iter()
        .filter_map(|r| match &r.status {
            FrameStatus::Lost { reason, fallback } => {
                Some((r.frame, reason.clone(), fallback.clone()))
            }
            _ => None,
        })
        .collect();
    let frames: Vec<usize> = lost.iter().map(|l| l.0).collect();
    assert_eq!(frames, vec![3, 6, 8], "{lost:?}");
    assert!(lost[0].1.contains("temporal matches"), "{:?}", lost[0]);
    assert!(
        lost[1].1.contains("repeats the previous frame"),
        "{:?}",
        lost[1]
    );
    assert!(
        lost[2].1.contains("image unreadable") && lost[2].1.contains("000008.png"),
        "{:?}",
        lost[2]
    );
    assert!(lost.iter().all(|l| l.2 == "constant_velocity"), "{lost:?}");
    // Tracking resumed after each: frames 4, 7 and 9 are tracked against the last good frame.
    for f in [4, 7, 9] {
        assert_eq!(
            out.records[f].status,
            FrameStatus::Ok,
            "frame {f}: {:?}",
            out.records[f]
        );
    }
    let summary = RunSummary::from_records(&out.records);
    assert_eq!((summary.lost_frames, summary.unreadable_frames), (3, 1));

    // The constant-velocity fallback keeps the trajectory on course: no frame is further than
    // 0.3 m from the ground truth (the car moves 1.2 m a frame).
    let gt = seq.ground_truth().unwrap();
    for (i, (p, g)) in out.poses_cam0.iter().zip(gt).enumerate() {
        let err = (p.translation.vector - g.translation.vector).norm();
        assert!(err < 0.3, "frame {i}: {err:.3} m");
    }
}

#[test]
fn no_keypoints_at_all_gives_identity_motion_without_nan() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("kitti");
    copy_dir(&carried_kitti_root(), &root);
    let seq_dir = root.join("sequences/06");
    for i in 0..4 {
        for side in ["image_0", "image_1"] {
            save_gray_png(
                &seq_dir.join(side).join(format!("{i:06}.png")),
                &GrayImage::filled(1226, 370, 128 + i as u8),
            )
            .unwrap();
        }
    }
    let seq = KittiSequence::open(
        &root,
        "06",
        CameraPair::Gray,
        FrameSelection {
            first: 0,
            last: Some(3),
            step: 1,
        },
    )
    .unwrap();
    for d in DetectorKind::PAPER {
        let out = run_sequence(&seq, &OdometryConfig::with_detector(d), |_, _| {}).unwrap();
        assert_eq!(out.poses_cam0.len(), 4);
        for p in &out.poses_cam0 {
            assert!(
                p.translation.vector.norm() < 1e-12,
                "{d}: blank frames moved the camera"
            );
        }
        assert!(
            out.records.iter().skip(1).all(|r| r.status.is_lost()),
            "{d}"
        );
        let json = serde_json::to_string(&out.records).unwrap();
        assert!(
            !json.contains("NaN") && !json.contains("null"),
            "{d}: {json}"
        );
    }
}
