//! The KITTI reader on real images: the excerpt the project carries, the shared 51-frame
//! excerpt when it is beside the checkout, and every bad input the reader must name.

use std::path::{Path, PathBuf};

use vo_dataset::testdata::{carried_kitti_root, shared_data_dir, CARRIED_KITTI_SEQUENCE};
use vo_dataset::{
    save_gray_png, CameraPair, DatasetError, FrameSelection, GrayImage, KittiSequence,
    StereoDataset, Trajectory,
};

fn open(root: &Path, selection: FrameSelection) -> Result<KittiSequence, DatasetError> {
    KittiSequence::open(root, CARRIED_KITTI_SEQUENCE, CameraPair::Gray, selection)
}

/// A writable copy of the carried excerpt, for damaging.
fn copy_of_carried() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&carried_kitti_root(), &dir.path().join("kitti"));
    let root = dir.path().join("kitti");
    (dir, root)
}

fn copy_dir(from: &Path, to: &Path) {
    vo_dataset::testdata::copy_tree(from, to).unwrap();
}

fn seq_dir(root: &Path) -> PathBuf {
    root.join("sequences").join(CARRIED_KITTI_SEQUENCE)
}

#[test]
fn carried_excerpt_reads_with_rig_ground_truth_and_default_times() {
    let seq = open(&carried_kitti_root(), FrameSelection::default()).unwrap();
    assert_eq!(seq.len(), 11);
    let rig = seq.rig();
    assert_eq!((rig.width, rig.height), (1226, 370));
    assert_eq!(rig.camera.fx, 707.0912);
    assert_eq!(rig.camera.cx, 601.8873);
    assert!((rig.baseline - 0.5372).abs() < 1e-4, "{}", rig.baseline);
    // No times.txt: 0.1 s spacing, and the reader says so.
    assert!((seq.timestamp(10) - 1.0).abs() < 1e-12);
    assert!(
        seq.notes().iter().any(|n| n.contains("times.txt")),
        "{:?}",
        seq.notes()
    );
    // Ground truth: frame 1 of 06 is 1.199 m ahead of frame 0.
    let gt = seq.ground_truth().unwrap();
    assert_eq!(gt.len(), 11);
    assert!((gt[1].translation.z - 1.198998).abs() < 1e-6);
    let frame = seq.load(3).unwrap();
    assert_eq!(frame.frame, 3);
    assert_eq!(frame.left.size(), (1226, 370));
    assert_ne!(frame.left.data, frame.right.data);
    // Real image content, not a blank frame.
    let mean =
        frame.left.data.iter().map(|&v| f64::from(v)).sum::<f64>() / frame.left.data.len() as f64;
    assert!(mean > 20.0 && mean < 235.0, "{mean}");
}

#[test]
fn frame_selection_first_last_step() {
    let sel = FrameSelection {
        first: 2,
        last: Some(8),
        step: 3,
    };
    let seq = open(&carried_kitti_root(), sel).unwrap();
    let frames: Vec<usize> = (0..seq.len()).map(|i| seq.frame_number(i)).collect();
    assert_eq!(frames, vec![2, 5, 8]);
    let full = open(&carried_kitti_root(), FrameSelection::default()).unwrap();
    assert_eq!(
        seq.ground_truth().unwrap()[1],
        full.ground_truth().unwrap()[5]
    );
    assert_eq!(seq.load(2).unwrap().left, full.load(8).unwrap().left);

    let err = open(
        &carried_kitti_root(),
        FrameSelection {
            first: 5,
            last: Some(2),
            step: 1,
        },
    )
    .unwrap_err();
    assert!(matches!(err, DatasetError::Selection(_)), "{err}");
    let err = open(
        &carried_kitti_root(),
        FrameSelection {
            first: 50,
            last: None,
            step: 1,
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("frames run to 10"), "{err}");
}

#[test]
fn root_may_be_the_folder_holding_dataset_and_sequence_may_be_unpadded() {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&carried_kitti_root(), &dir.path().join("dataset"));
    let seq =
        KittiSequence::open(dir.path(), "6", CameraPair::Gray, FrameSelection::default()).unwrap();
    assert_eq!(seq.name(), "kitti/06");
    assert!(seq.ground_truth().is_some());
}

#[test]
fn shared_excerpt_reads_all_51_frames() {
    let Some(data) = shared_data_dir() else {
        eprintln!("NOTE: ../shared/data not beside the checkout; the 51-frame test reads nothing");
        return;
    };
    let seq = open(&data.join("kitti"), FrameSelection::default()).unwrap();
    assert_eq!(seq.len(), 51);
    let gt = seq.ground_truth().unwrap();
    let path_length: f64 = gt
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum();
    assert!((55.0..65.0).contains(&path_length), "{path_length}");
    for i in 0..seq.len() {
        let f = seq.load(i).unwrap();
        assert_eq!(f.left.size(), (1226, 370));
    }
}

#[test]
fn missing_sequence_folder_is_named() {
    let err = open(Path::new("/nonexistent/kitti"), FrameSelection::default()).unwrap_err();
    assert!(matches!(err, DatasetError::MissingSequence { .. }));
    assert!(
        err.to_string().contains("/nonexistent/kitti/sequences/06"),
        "{err}"
    );
}

#[test]
fn left_image_without_right_image_is_named() {
    let (_dir, root) = copy_of_carried();
    // Mid-sequence the frame stays listed (it gets a pose in a run) and loading it fails; at
    // the first frame, which the rig is read from, the sequence refuses to open.
    std::fs::remove_file(seq_dir(&root).join("image_1/000004.png")).unwrap();
    let seq = open(&root, FrameSelection::default()).unwrap();
    assert_eq!(seq.len(), 11);
    assert!(seq
        .notes()
        .iter()
        .any(|n| n.contains("1 frame(s) have no right image")));
    let err = seq.load(4).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, DatasetError::MissingRightImage { .. }));
    assert!(
        msg.contains("image_0/000004.png") && msg.contains("image_1/000004.png"),
        "{msg}"
    );
    std::fs::remove_file(seq_dir(&root).join("image_1/000000.png")).unwrap();
    let err = open(&root, FrameSelection::default()).unwrap_err();
    assert!(
        matches!(err, DatasetError::MissingRightImage { .. }),
        "{err}"
    );
}

#[test]
fn missing_left_images_are_holes_kept_in_the_frame_list() {
    let (_dir, root) = copy_of_carried();
    std::fs::remove_file(seq_dir(&root).join("image_0/000005.png")).unwrap();
    std::fs::remove_file(seq_dir(&root).join("image_0/000006.png")).unwrap();
    std::fs::remove_file(seq_dir(&root).join("image_1/000006.png")).unwrap();
    let seq = open(&root, FrameSelection::default()).unwrap();
    assert_eq!(seq.len(), 11);
    assert_eq!(seq.frame_number(5), 5);
    assert!(
        seq.notes()
            .iter()
            .any(|n| n.contains("2 frame(s) have no left image") && n.contains("frame 5")),
        "{:?}",
        seq.notes()
    );
    for i in [5, 6] {
        let err = seq.load(i).unwrap_err();
        assert!(matches!(err, DatasetError::MissingImage { .. }), "{err}");
        assert!(
            err.to_string().contains(&format!("image_0/00000{i}.png")),
            "{err}"
        );
    }
    assert!(seq.load(7).is_ok());
    assert_eq!(seq.ground_truth().unwrap().len(), 11);
    // With a step, only the selected holes are listed.
    let stepped = open(
        &root,
        FrameSelection {
            first: 0,
            last: None,
            step: 2,
        },
    )
    .unwrap();
    let numbers: Vec<usize> = (0..stepped.len())
        .map(|i| stepped.frame_number(i))
        .collect();
    assert_eq!(numbers, vec![0, 2, 4, 6, 8, 10]);
}

#[test]
fn a_stray_huge_frame_number_is_refused_not_filled() {
    let (_dir, root) = copy_of_carried();
    for side in ["image_0", "image_1"] {
        std::fs::copy(
            seq_dir(&root).join(side).join("000001.png"),
            seq_dir(&root).join(side).join("999999999.png"),
        )
        .unwrap();
    }
    let err = open(&root, FrameSelection::default()).unwrap_err();
    assert!(err.to_string().contains("too many missing frames"), "{err}");
    assert!(err.to_string().contains("image_0"), "{err}");
    // An explicit range that stays within the real frames still opens.
    let seq = open(
        &root,
        FrameSelection {
            first: 0,
            last: Some(10),
            step: 1,
        },
    )
    .unwrap();
    assert_eq!(seq.len(), 11);
}

#[test]
fn left_and_right_of_different_sizes() {
    let (_dir, root) = copy_of_carried();
    // At the first frame the sequence refuses to open; later, loading that frame fails.
    save_gray_png(
        &seq_dir(&root).join("image_1/000000.png"),
        &GrayImage::filled(620, 185, 90),
    )
    .unwrap();
    let err = open(&root, FrameSelection::default()).unwrap_err();
    assert!(matches!(err, DatasetError::SizeMismatch { .. }), "{err}");
    assert!(err.to_string().contains("(620, 185)"), "{err}");

    save_gray_png(
        &seq_dir(&root).join("image_1/000006.png"),
        &GrayImage::filled(620, 185, 90),
    )
    .unwrap();
    let seq = open(
        &root,
        FrameSelection {
            first: 1,
            last: None,
            step: 1,
        },
    )
    .unwrap();
    let err = seq.load(5).unwrap_err();
    assert!(matches!(err, DatasetError::SizeMismatch { .. }), "{err}");
    assert!(err.to_string().contains("image_1/000006.png"), "{err}");
    // A left image of another size than the sequence's.
    save_gray_png(
        &seq_dir(&root).join("image_0/000007.png"),
        &GrayImage::filled(620, 185, 90),
    )
    .unwrap();
    let err = seq.load(6).unwrap_err();
    assert!(
        matches!(err, DatasetError::FrameSizeChanged { .. }),
        "{err}"
    );
}

#[test]
fn truncated_zero_byte_and_garbage_pngs_are_named_on_load() {
    let (_dir, root) = copy_of_carried();
    let left3 = seq_dir(&root).join("image_0/000003.png");
    let bytes = std::fs::read(&left3).unwrap();
    std::fs::write(&left3, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(seq_dir(&root).join("image_1/000005.png"), b"").unwrap();
    std::fs::write(
        seq_dir(&root).join("image_0/000008.png"),
        b"not a png at all",
    )
    .unwrap();
    let seq = open(&root, FrameSelection::default()).unwrap();
    for (i, name) in [
        (3, "image_0/000003.png"),
        (5, "image_1/000005.png"),
        (8, "image_0/000008.png"),
    ] {
        let err = seq.load(i).unwrap_err();
        if i == 5 {
            assert!(matches!(err, DatasetError::EmptyImage { .. }), "{err}");
        } else {
            assert!(matches!(err, DatasetError::Image { .. }), "{err}");
        }
        assert!(err.to_string().contains(name), "{err}");
    }
    assert!(seq.load(4).is_ok());
}

#[test]
fn bad_calib_names_file_and_line() {
    let (_dir, root) = copy_of_carried();
    let calib = seq_dir(&root).join("calib.txt");
    let text = std::fs::read_to_string(&calib).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let short = lines[1].rsplit_once(' ').unwrap().0.to_string();
    lines[1] = &short;
    std::fs::write(&calib, lines.join("\n")).unwrap();
    let err = open(&root, FrameSelection::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("calib.txt:2") && err.contains("found 11"),
        "{err}"
    );

    std::fs::write(
        &calib,
        text.replacen("7.070912000000e+02", "7.07O912e+02", 1),
    )
    .unwrap();
    let err = open(&root, FrameSelection::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("calib.txt:1") && err.contains("not a number"),
        "{err}"
    );

    std::fs::write(&calib, lines[0]).unwrap();
    let err = open(&root, FrameSelection::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("calib.txt") && err.contains("P1"), "{err}");
}

#[test]
fn bad_poses_file_names_file_and_line() {
    let (_dir, root) = copy_of_carried();
    let poses = root.join("poses/06.txt");
    let text = std::fs::read_to_string(&poses).unwrap();
    let lines: Vec<String> = text.lines().map(String::from).collect();

    let mut malformed = lines.clone();
    malformed[4] = malformed[4].replacen(' ', " ; ", 1);
    std::fs::write(&poses, malformed.join("\n")).unwrap();
    let err = open(&root, FrameSelection::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("06.txt:5") && err.contains("not a number"),
        "{err}"
    );

    let mut non_finite = lines.clone();
    let mut tokens: Vec<&str> = lines[6].split_whitespace().collect();
    tokens[3] = "inf";
    non_finite[6] = tokens.join(" ");
    std::fs::write(&poses, non_finite.join("\n")).unwrap();
    let err = open(&root, FrameSelection::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("06.txt:7") && err.contains("non-finite"),
        "{err}"
    );

    std::fs::write(&poses, lines[..9].join("\n")).unwrap();
    let err = open(&root, FrameSelection::default()).unwrap_err();
    assert!(
        matches!(
            err,
            DatasetError::TooFewPoses {
                found: 9,
                expected: 11,
                ..
            }
        ),
        "{err}"
    );
    // Fewer poses are fine when the selection ends before them.
    assert!(open(
        &root,
        FrameSelection {
            first: 0,
            last: Some(8),
            step: 1
        }
    )
    .is_ok());
}

#[test]
fn short_times_file_is_an_error_and_full_one_is_used() {
    let (_dir, root) = copy_of_carried();
    let times = seq_dir(&root).join("times.txt");
    std::fs::write(&times, "0.0\n0.103\n").unwrap();
    let err = open(&root, FrameSelection::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("times.txt") && err.contains("2 timestamps"),
        "{err}"
    );
    let text: String = (0..11)
        .map(|i| format!("{:.6e}\n", f64::from(i) * 0.1037))
        .collect();
    std::fs::write(&times, text).unwrap();
    let seq = open(&root, FrameSelection::default()).unwrap();
    assert!((seq.timestamp(10) - 1.037).abs() < 1e-9);
    assert!(seq.notes().iter().all(|n| !n.contains("times.txt")));
}

#[test]
fn ground_truth_round_trips_through_every_writer() {
    let seq = open(&carried_kitti_root(), FrameSelection::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let traj = Trajectory::new(seq.ground_truth().unwrap().to_vec());
    for format in [
        vo_dataset::TrajectoryFormat::Kitti,
        vo_dataset::TrajectoryFormat::Kitti13,
        vo_dataset::TrajectoryFormat::Tum,
    ] {
        let path = dir.path().join(format!("gt.{format}"));
        traj.write(&path, format, 0.1).unwrap();
        let back = Trajectory::read(&path, Some(format)).unwrap();
        assert_eq!(back.len(), seq.len());
        for (a, b) in back.poses.iter().zip(&traj.poses) {
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-8);
        }
    }
}
