//! The monocular KITTI reader: one left camera, on copies of the carried excerpt without the
//! right camera (and with camera 0's images presented as camera 2's).

use std::path::{Path, PathBuf};

use vo_dataset::testdata::{
    carried_kitti_root, copy_as_camera_2, copy_left_only, CAMERA_2_OFFSET_X_M,
    CARRIED_KITTI_SEQUENCE,
};
use vo_dataset::{
    save_gray_png, CameraPair, DatasetError, FrameSelection, GrayImage, KittiMonoSequence,
    KittiSequence, LeftCamera, StereoDataset,
};

fn open(root: &Path, camera: LeftCamera) -> Result<KittiMonoSequence, DatasetError> {
    KittiMonoSequence::open(
        root,
        CARRIED_KITTI_SEQUENCE,
        camera,
        FrameSelection::default(),
    )
}

fn stereo() -> KittiSequence {
    KittiSequence::open(
        &carried_kitti_root(),
        CARRIED_KITTI_SEQUENCE,
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap()
}

fn seq_dir(root: &Path) -> PathBuf {
    root.join("sequences").join(CARRIED_KITTI_SEQUENCE)
}

#[test]
fn left_only_download_opens_with_camera_0() {
    let dir = tempfile::tempdir().unwrap();
    copy_left_only(dir.path()).unwrap();
    assert!(!seq_dir(dir.path()).join("image_1").exists());
    // The stereo reader refuses this layout; the monocular one does not need the right camera.
    let err = KittiSequence::open(
        dir.path(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, DatasetError::MissingRightImage { .. }),
        "{err}"
    );

    let seq = open(dir.path(), LeftCamera::Gray).unwrap();
    let full = stereo();
    assert_eq!(seq.name(), "kitti/06");
    assert_eq!(seq.len(), 11);
    assert_eq!((seq.width, seq.height), (1226, 370));
    assert_eq!(seq.intrinsics, full.rig().camera);
    assert_eq!(seq.offset_in_cam0, [0.0; 3]);
    assert_eq!(seq.ground_truth().unwrap(), full.ground_truth().unwrap());
    assert!((seq.timestamp(10) - full.timestamp(10)).abs() < 1e-12);
    assert_eq!(seq.load(3).unwrap(), full.load(3).unwrap().left);
    assert!(seq.image_path(3).ends_with("image_0/000003.png"));
}

#[test]
fn camera_2_reads_image_2_and_p2_and_moves_the_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    copy_as_camera_2(dir.path()).unwrap();
    assert!(!seq_dir(dir.path()).join("image_0").exists());
    let seq = open(dir.path(), LeftCamera::Colour).unwrap();
    let full = stereo();
    assert_eq!(seq.len(), 11);
    assert!(seq.image_path(0).ends_with("image_2/000000.png"));
    assert_eq!(seq.intrinsics, full.rig().camera);
    assert!((seq.offset_in_cam0[0] - CAMERA_2_OFFSET_X_M).abs() < 1e-9);
    // Camera 2's ground truth: camera 0's path seen from 6 cm to its left. The excerpt drives
    // nearly straight, so the two differ by about the lever arm's swing, never by nothing.
    let (gt, gt0) = (seq.ground_truth().unwrap(), full.ground_truth().unwrap());
    assert_eq!(gt.len(), 11);
    let shift = (gt[10].translation.vector - gt0[10].translation.vector).norm();
    assert!(shift > 1e-4 && shift < 0.06, "{shift}");
    assert_eq!(gt[10].rotation, gt0[10].rotation);
    // Camera 0 is not there: asking for it names its folder.
    let err = open(dir.path(), LeftCamera::Gray).unwrap_err();
    assert!(err.to_string().contains("image_0"), "{err}");
}

#[test]
fn missing_p2_is_named_with_the_calib_file() {
    let dir = tempfile::tempdir().unwrap();
    copy_left_only(dir.path()).unwrap();
    vo_dataset::testdata::copy_tree(
        &seq_dir(dir.path()).join("image_0"),
        &seq_dir(dir.path()).join("image_2"),
    )
    .unwrap();
    let err = open(dir.path(), LeftCamera::Colour)
        .unwrap_err()
        .to_string();
    assert!(err.contains("calib.txt") && err.contains("`P2:`"), "{err}");
}

#[test]
fn holes_stay_listed_and_a_frame_of_another_size_fails_on_load() {
    let dir = tempfile::tempdir().unwrap();
    copy_left_only(dir.path()).unwrap();
    let images = seq_dir(dir.path()).join("image_0");
    std::fs::remove_file(images.join("000004.png")).unwrap();
    save_gray_png(&images.join("000007.png"), &GrayImage::filled(620, 185, 90)).unwrap();
    let seq = open(dir.path(), LeftCamera::Gray).unwrap();
    assert_eq!(seq.len(), 11, "the hole keeps its place");
    assert_eq!(seq.frame_number(4), 4);
    assert!(
        seq.notes()
            .iter()
            .any(|n| n.contains("1 frame(s) have no image") && n.contains("frame 4")),
        "{:?}",
        seq.notes()
    );
    let err = seq.load(4).unwrap_err();
    assert!(matches!(err, DatasetError::MissingImage { .. }), "{err}");
    assert!(err.to_string().contains("image_0/000004.png"), "{err}");
    let err = seq.load(7).unwrap_err();
    assert!(
        matches!(err, DatasetError::FrameSizeChanged { .. }),
        "{err}"
    );
    assert!(seq.load(8).is_ok());
    // The first frame is where the image size comes from: a selection starting in the hole
    // does not open.
    let err = KittiMonoSequence::open(
        dir.path(),
        "06",
        LeftCamera::Gray,
        FrameSelection {
            first: 4,
            last: None,
            step: 1,
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("000004.png"), "{err}");
}
