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
use vo_vision::{FrameRecord, FrameStatus};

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
            FrameStatus::Lost {
                reason, fallback, ..
            } => Some((r.frame, reason.clone(), fallback.clone())),
            _ => None,
        })
        .collect();
    let frames: Vec<usize> = lost.iter().map(|l| l.0).collect();
    assert_eq!(frames, vec![3, 6, 8], "{lost:?}");
    assert!(
        lost[0].1.contains("uniform (every pixel 0)"),
        "{:?}",
        lost[0]
    );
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

/// Damages a copy of the carried excerpt with one hole of each kind; returns the root.
/// Frames 0, 1, 3 and 6 stay intact; 2 has no left image, 4 a truncated PNG, 5 a zero-byte
/// right image, 7 repeats 6, 8 is of another size, 9 all black, 10 saturated (all 255).
fn sequence_with_every_kind_of_hole(dir: &Path) -> std::path::PathBuf {
    let root = dir.join("kitti");
    copy_dir(&carried_kitti_root(), &root);
    let seq_dir = root.join("sequences/06");
    let png = |side: &str, frame: usize| seq_dir.join(side).join(format!("{frame:06}.png"));
    std::fs::remove_file(png("image_0", 2)).unwrap();
    let bytes = std::fs::read(png("image_0", 4)).unwrap();
    std::fs::write(png("image_0", 4), &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(png("image_1", 5), b"").unwrap();
    for side in ["image_0", "image_1"] {
        std::fs::copy(png(side, 6), png(side, 7)).unwrap();
        save_gray_png(&png(side, 8), &GrayImage::filled(620, 185, 90)).unwrap();
        save_gray_png(&png(side, 9), &GrayImage::filled(1226, 370, 0)).unwrap();
        save_gray_png(&png(side, 10), &GrayImage::filled(1226, 370, 255)).unwrap();
    }
    root
}

#[test]
fn every_kind_of_hole_gets_a_pose_a_cause_and_a_count() {
    use vo_vision::LossCause::*;
    let dir = tempfile::tempdir().unwrap();
    let root = sequence_with_every_kind_of_hole(dir.path());
    let seq =
        KittiSequence::open(&root, "06", CameraPair::Gray, FrameSelection::default()).unwrap();
    assert_eq!(seq.len(), 11, "the missing frame stays in the sequence");
    let out = run_sequence(
        &seq,
        &OdometryConfig::with_detector(DetectorKind::Fast),
        |_, _| {},
    )
    .unwrap();
    assert_eq!(out.poses_cam0.len(), 11);
    assert_eq!(out.records.len(), 11);
    assert!(out
        .poses_cam0
        .iter()
        .all(|p| p.to_homogeneous().iter().all(|v| v.is_finite())));
    let causes: Vec<Option<vo_vision::LossCause>> = out
        .records
        .iter()
        .map(|r| match &r.status {
            FrameStatus::Lost { cause, .. } => Some(*cause),
            _ => None,
        })
        .collect();
    assert_eq!(
        causes,
        vec![
            None,
            None,
            Some(MissingImage),
            None,
            Some(CorruptImage),
            Some(EmptyImage),
            None,
            Some(RepeatedImage),
            Some(WrongImageSize),
            Some(UniformImage),
            Some(UniformImage),
        ],
        "{:#?}",
        out.records.iter().map(|r| &r.status).collect::<Vec<_>>()
    );
    for (frame, words) in [
        (2, "image_0/000002.png: image missing"),
        (4, "image_0/000004.png"),
        (5, "image_1/000005.png: empty file"),
        (8, "(620, 185)"),
        (9, "every pixel 0"),
        (10, "every pixel 255"),
    ] {
        let FrameStatus::Lost { reason, .. } = &out.records[frame].status else {
            unreachable!()
        };
        assert!(reason.contains(words), "frame {frame}: {reason}");
    }
    let summary = RunSummary::from_records(&out.records);
    assert_eq!((summary.lost_frames, summary.unreadable_frames), (7, 4));
    // The unreadable frames did no work; the medians are over the seven that were read.
    let read: Vec<&FrameRecord> = out
        .records
        .iter()
        .filter(|r| !r.status.is_unreadable())
        .collect();
    assert_eq!(read.len(), 7);
    assert_eq!(
        summary.median_frame_ms,
        vo_vision::runner::median(read.iter().map(|r| r.timings.total_ms).collect())
    );
    assert_eq!(
        summary.median_detect_ms,
        vo_vision::runner::median(read.iter().map(|r| r.timings.detect_ms).collect())
    );
    assert!(summary.median_detect_ms > 0.0);
    let counts: Vec<(String, usize)> = summary
        .lost_by_cause
        .iter()
        .map(|(c, n)| (c.name().to_string(), *n))
        .collect();
    assert_eq!(
        counts,
        [
            ("missing_image", 1),
            ("empty_image", 1),
            ("corrupt_image", 1),
            ("wrong_image_size", 1),
            ("uniform_image", 2),
            ("repeated_image", 1),
        ]
        .map(|(c, n)| (c.to_string(), n))
    );
    // Serialised, the summary is a map by cause name.
    let json = serde_json::to_value(&summary).unwrap();
    assert_eq!(json["lost_by_cause"]["uniform_image"], 2);
    // The constant-velocity fallback keeps the trajectory near the ground truth over the holes
    // (the car moves 1.2 m a frame).
    let gt = seq.ground_truth().unwrap();
    for (i, (p, g)) in out.poses_cam0.iter().zip(gt).enumerate() {
        let err = (p.translation.vector - g.translation.vector).norm();
        assert!(err < 0.5, "frame {i}: {err:.3} m");
    }
}
