//! The EuRoC/ASL and Kalibr readers on the carried V1_01_easy frames (and the 95-pair shared
//! excerpt when it is beside the checkout), and every bad input the issue lists.

use std::path::{Path, PathBuf};

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use vo_dataset::euroc::{open_euroc, read_sensor_yaml};
use vo_dataset::kalibr::{open_kalibr, read_camchain, KalibrInput};
use vo_dataset::raw_stereo::stamp_seconds;
use vo_dataset::testdata::{
    carried_euroc_dir, carried_kalibr_camchain, copy_tree, shared_euroc_dir,
};
use vo_dataset::{DatasetError, DistortionModel, FrameSelection, RawStereoSequence};
use vo_geometry::Pose;

const STAMPS: [u64; 4] = [
    1_403_715_273_262_142_976,
    1_403_715_273_312_143_104,
    1_403_715_273_362_142_976,
    1_403_715_273_412_143_104,
];

fn open(dir: &Path) -> Result<RawStereoSequence, DatasetError> {
    open_euroc(dir, FrameSelection::default())
}

/// A writable copy of the carried excerpt: (temp dir guard, the `mav0` folder).
fn copy() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    copy_tree(&carried_euroc_dir(), tmp.path()).unwrap();
    let mav0 = tmp.path().join("mav0");
    (tmp, mav0)
}

fn edit(path: &Path, f: impl FnOnce(String) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    std::fs::write(path, f(text)).unwrap();
}

/// The first ground-truth row of the excerpt: body pose in the world frame.
fn first_body_pose() -> Pose {
    Pose::from_parts(
        Translation3::new(0.878895, 2.1834, 0.948427),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            0.069433, -0.824237, -0.106942, -0.551702,
        )),
    )
}

#[test]
fn sensor_yaml_is_read_with_its_opencv_header() {
    let cam0 = read_sensor_yaml(&carried_euroc_dir().join("mav0/cam0/sensor.yaml")).unwrap();
    let c = &cam0.camera;
    assert_eq!(
        (c.fx, c.fy, c.cx, c.cy),
        (458.654, 457.296, 367.215, 248.375)
    );
    assert_eq!((c.width, c.height), (752, 480));
    assert_eq!(c.distortion_model, DistortionModel::RadialTangential);
    assert_eq!(
        c.distortion,
        vec![-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
    );
    assert_eq!(cam0.rate_hz, Some(20.0));
    let t = cam0.body_from_camera.translation.vector;
    assert!((t - Vector3::new(-0.0216401454975, -0.064676986768, 0.00981073058949)).norm() < 1e-12);
    let r = cam0.body_from_camera.rotation.to_rotation_matrix();
    assert!((r[(0, 1)] - -0.999880929698).abs() < 1e-9, "{r}");
    assert!((r[(1, 0)] - 0.999557249008).abs() < 1e-9, "{r}");
}

#[test]
fn the_carried_excerpt_reads_as_four_pairs_with_ground_truth() {
    let seq = open(&carried_euroc_dir()).unwrap();
    assert_eq!(seq.name, "euroc/V1_01_easy-standing");
    let stamps: Vec<u64> = seq.frames.iter().map(|f| f.stamp_ns).collect();
    assert_eq!(stamps, STAMPS);
    assert_eq!(seq.frame_numbers, vec![0, 1, 2, 3]);
    for f in &seq.frames {
        assert!(f.left.ends_with(format!("cam0/data/{}.png", f.stamp_ns)));
        assert!(f.right.ends_with(format!("cam1/data/{}.png", f.stamp_ns)));
    }
    // T_cam1_cam0 = T_BS(cam1)⁻¹ · T_BS(cam0): 11 cm along −x (the right camera is at +x).
    let t = seq.rig.right_from_left.translation.vector;
    assert!(
        (t - Vector3::new(-0.110_073_808, 0.000_399_122, -0.000_853_703)).norm() < 1e-8,
        "{t}"
    );
    assert!(seq.rig.right_from_left.rotation.angle().to_degrees() < 1.0);
    let (left, right) = seq.load_raw(0).unwrap();
    assert_eq!(left.size(), (752, 480));
    assert_eq!(right.size(), (752, 480));

    // Ground truth at the image times: camera-0 poses = body pose · T_BS(cam0).
    let gt = seq.ground_truth.as_ref().unwrap();
    assert!(gt.path.ends_with("state_groundtruth_estimate0/data.csv"));
    assert!(gt.poses.iter().all(Option::is_some));
    let cam0 = read_sensor_yaml(&carried_euroc_dir().join("mav0/cam0/sensor.yaml")).unwrap();
    let expected = first_body_pose() * cam0.body_from_camera;
    let got = gt.poses[0].unwrap();
    assert!((got.translation.vector - expected.translation.vector).norm() < 1e-12);
    assert!(got.rotation.angle_to(&expected.rotation) < 1e-12);
    // Standing still: the camera moves by well under a centimetre.
    let moved = (gt.poses[3].unwrap().translation.vector - got.translation.vector).norm();
    assert!(moved < 0.005, "{moved}");
    assert!(seq.notes.is_empty(), "{:?}", seq.notes);
}

#[test]
fn the_folder_may_be_mav0_itself_or_the_one_holding_it() {
    let a = open(&carried_euroc_dir()).unwrap();
    let b = open(&carried_euroc_dir().join("mav0")).unwrap();
    assert_eq!(a.frames, b.frames);
    assert_eq!(a.name, b.name);
    let err = open(&carried_euroc_dir().join("mav0/cam0/data")).unwrap_err();
    assert!(matches!(err, DatasetError::MissingLayout { .. }), "{err}");
    assert!(err.to_string().contains("mav0/cam0/data.csv"), "{err}");
}

#[test]
fn frames_are_selected_by_their_pair_index() {
    let seq = open_euroc(
        &carried_euroc_dir(),
        FrameSelection {
            first: 1,
            last: Some(3),
            step: 2,
        },
    )
    .unwrap();
    assert_eq!(seq.frame_numbers, vec![1, 3]);
    assert_eq!(seq.frames[1].stamp_ns, STAMPS[3]);
    assert_eq!(seq.ground_truth.unwrap().poses.len(), 2);
    let none = open_euroc(
        &carried_euroc_dir(),
        FrameSelection {
            first: 10,
            last: None,
            step: 1,
        },
    );
    assert!(matches!(none, Err(DatasetError::Selection(_))));
}

#[test]
fn a_stamp_in_one_camera_only_is_reported_and_skipped() {
    let (_tmp, mav0) = copy();
    // cam1 loses its second row, cam0 its last.
    edit(&mav0.join("cam1/data.csv"), |t| {
        t.lines()
            .filter(|l| !l.starts_with(&STAMPS[1].to_string()))
            .map(|l| format!("{l}\n"))
            .collect()
    });
    edit(&mav0.join("cam0/data.csv"), |t| {
        t.lines()
            .filter(|l| !l.starts_with(&STAMPS[3].to_string()))
            .map(|l| format!("{l}\n"))
            .collect()
    });
    let seq = open(&mav0).unwrap();
    let stamps: Vec<u64> = seq.frames.iter().map(|f| f.stamp_ns).collect();
    assert_eq!(stamps, vec![STAMPS[0], STAMPS[2]]);
    let notes = seq.notes.join("\n");
    assert!(
        notes.contains(&format!(
            "1 image stamp(s) only in cam0 (the first: {} ns)",
            STAMPS[1]
        )),
        "{notes}"
    );
    assert!(
        notes.contains(&format!(
            "1 image stamp(s) only in cam1 (the first: {} ns)",
            STAMPS[3]
        )),
        "{notes}"
    );
}

#[test]
fn ground_truth_is_interpolated_between_samples_and_absent_outside_them() {
    let (_tmp, mav0) = copy();
    let csv = mav0.join("state_groundtruth_estimate0/data.csv");
    let original = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = original.lines().collect();
    // Keep the header and the samples at frames 1 and 2 … but shift frame 2's sample 10 ms
    // later, so frame 2 sits between the two and frames 0 and 3 fall outside.
    let sample = |line: &str, stamp: u64| {
        let (_, rest) = line.split_once(',').unwrap();
        format!("{stamp},{rest}")
    };
    let later = STAMPS[2] + 10_000_000;
    std::fs::write(
        &csv,
        format!("{}\n{}\n{}\n", rows[0], rows[2], sample(rows[3], later)),
    )
    .unwrap();
    let seq = open(&mav0).unwrap();
    let gt = seq.ground_truth.unwrap();
    assert!(gt.poses[0].is_none() && gt.poses[3].is_none());
    let exact = read_sensor_yaml(&mav0.join("cam0/sensor.yaml"))
        .unwrap()
        .body_from_camera;
    let parse = |line: &str| -> Pose {
        let v: Vec<f64> = line
            .split(',')
            .skip(1)
            .take(7)
            .map(|x| x.parse().unwrap())
            .collect();
        Pose::from_parts(
            Translation3::new(v[0], v[1], v[2]),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v[3], v[4], v[5], v[6])),
        )
    };
    let (a, b) = (parse(rows[2]), parse(rows[3]));
    let got = gt.poses[1].unwrap();
    assert!((got.translation.vector - (a * exact).translation.vector).norm() < 1e-12);
    // Frame 2 is at 50 / 60 of the way from the sample at frame 1 to the shifted one.
    let s = (STAMPS[2] - STAMPS[1]) as f64 / (later - STAMPS[1]) as f64;
    let body = Pose::from_parts(
        Translation3::from(a.translation.vector.lerp(&b.translation.vector, s)),
        a.rotation.slerp(&b.rotation, s),
    );
    let want = body * exact;
    let got = gt.poses[2].unwrap();
    assert!((got.translation.vector - want.translation.vector).norm() < 1e-9);
    assert!(got.rotation.angle_to(&want.rotation) < 1e-9);
    let notes = seq.notes.join("\n");
    assert!(
        notes.contains("1 frame(s) lie before the ground truth's span"),
        "{notes}"
    );
    assert!(
        notes.contains("1 frame(s) lie after the ground truth's span"),
        "{notes}"
    );
    assert!(notes.contains("they have no ground truth"), "{notes}");
}

#[test]
fn without_ground_truth_the_sequence_says_so() {
    let (_tmp, mav0) = copy();
    std::fs::remove_dir_all(mav0.join("state_groundtruth_estimate0")).unwrap();
    let seq = open(&mav0).unwrap();
    assert!(seq.ground_truth.is_none());
    assert!(
        seq.notes.join(" ").contains("no ground truth"),
        "{:?}",
        seq.notes
    );
}

/// Opens a damaged copy and returns the error's text, checking it names `file`.
fn error_of(damage: impl FnOnce(&Path), file: &str) -> (DatasetError, String) {
    let (_tmp, mav0) = copy();
    damage(&mav0);
    let err = open(&mav0).expect_err("damaged input was accepted");
    let text = err.to_string();
    assert!(text.contains(file), "{text} does not name {file}");
    (err, text)
}

#[test]
fn sensor_yaml_without_intrinsics_names_the_key() {
    let (err, text) = error_of(
        |m| {
            edit(&m.join("cam1/sensor.yaml"), |t| {
                t.lines()
                    .filter(|l| !l.starts_with("intrinsics"))
                    .map(|l| format!("{l}\n"))
                    .collect()
            })
        },
        "cam1/sensor.yaml",
    );
    assert!(
        matches!(&err, DatasetError::Key { key, .. } if key == "intrinsics"),
        "{text}"
    );
    assert!(text.contains("key intrinsics: missing"), "{text}");
}

#[test]
fn a_wrong_number_of_distortion_coefficients_names_the_key() {
    let (err, text) = error_of(
        |m| {
            edit(&m.join("cam0/sensor.yaml"), |t| {
                t.replace(
                    "[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]",
                    "[-0.28340811, 0.07395907, 0.00019359]",
                )
            })
        },
        "cam0/sensor.yaml",
    );
    assert!(
        matches!(&err, DatasetError::Key { key, .. } if key == "distortion_coefficients"),
        "{text}"
    );
    assert!(text.contains("3 values, expected 4"), "{text}");
}

#[test]
fn an_unknown_distortion_model_names_the_key() {
    let (err, text) = error_of(
        |m| {
            edit(&m.join("cam0/sensor.yaml"), |t| {
                t.replace("radial-tangential", "omnidirectional")
            })
        },
        "cam0/sensor.yaml",
    );
    assert!(
        matches!(&err, DatasetError::Key { key, .. } if key == "distortion_model"),
        "{text}"
    );
    assert!(text.contains("\"omnidirectional\""), "{text}");
}

#[test]
fn a_non_rigid_t_bs_names_the_key() {
    let (err, text) = error_of(
        |m| {
            edit(&m.join("cam1/sensor.yaml"), |t| {
                // Scale the first row of the rotation by 1.5.
                t.replace(
                    "[0.0125552670891, -0.999755099723, 0.0182237714554,",
                    "[0.0188329, -1.4996326, 0.0273357,",
                )
            })
        },
        "cam1/sensor.yaml",
    );
    assert!(
        matches!(&err, DatasetError::Key { key, .. } if key == "T_BS"),
        "{text}"
    );
    assert!(text.contains("not a rigid transform"), "{text}");
}

#[test]
fn a_yaml_syntax_error_names_the_line() {
    let (err, text) = error_of(
        |m| {
            edit(&m.join("cam0/sensor.yaml"), |t| {
                t.replace("rate_hz: 20", "rate_hz: [20")
            })
        },
        "cam0/sensor.yaml",
    );
    assert!(matches!(err, DatasetError::Parse { .. }), "{text}");
}

#[test]
fn a_data_csv_row_naming_a_missing_image_names_the_line() {
    let (err, text) = error_of(
        |m| std::fs::remove_file(m.join(format!("cam1/data/{}.png", STAMPS[2]))).unwrap(),
        "cam1/data.csv",
    );
    assert!(matches!(err, DatasetError::Parse { line: 4, .. }), "{text}");
    assert!(text.contains("does not exist"), "{text}");
}

#[test]
fn data_csv_rows_out_of_time_order_name_the_line() {
    let (err, text) = error_of(
        |m| {
            edit(&m.join("cam0/data.csv"), |t| {
                let mut lines: Vec<&str> = t.lines().collect();
                lines.swap(2, 3);
                lines.join("\n") + "\n"
            })
        },
        "cam0/data.csv",
    );
    assert!(matches!(err, DatasetError::Parse { line: 4, .. }), "{text}");
    assert!(text.contains("time order"), "{text}");
}

#[test]
fn a_bad_ground_truth_row_names_the_line() {
    for (bad, why) in [
        ("1403715273312143104,0.878973,2.18348", "fields"),
        (
            "1403715273312143104,0.878973,2.18348,x,0.0694375,-0.824253,-0.106951,-0.551676",
            "not a finite number",
        ),
        (
            "1403715273312143104,0.878973,2.18348,0.948329,0.5,0.5,0.5,0.1",
            "norm",
        ),
        (
            "1403715273262142976,0.878973,2.18348,0.948329,0.0694375,-0.824253,-0.106951,-0.551676",
            "time order",
        ),
    ] {
        let (err, text) = error_of(
            |m| {
                edit(&m.join("state_groundtruth_estimate0/data.csv"), |t| {
                    let mut lines: Vec<String> = t.lines().map(String::from).collect();
                    lines[2] = bad.to_string();
                    lines.join("\n") + "\n"
                })
            },
            "state_groundtruth_estimate0/data.csv",
        );
        assert!(matches!(err, DatasetError::Parse { line: 3, .. }), "{text}");
        assert!(text.contains(why), "{text} should say {why}");
    }
}

#[test]
fn the_kalibr_camchain_gives_the_euroc_rig() {
    let kalibr = read_camchain(&carried_kalibr_camchain()).unwrap();
    let euroc = open(&carried_euroc_dir()).unwrap().rig;
    assert_eq!(kalibr.left, euroc.left);
    assert_eq!(kalibr.right.fx, euroc.right.fx);
    assert_eq!(
        kalibr.right.distortion_model,
        DistortionModel::RadialTangential
    );
    let d = kalibr.right_from_left.inverse() * euroc.right_from_left;
    assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-12);
}

fn kalibr_input(left: PathBuf, right: PathBuf) -> KalibrInput {
    KalibrInput {
        camchain: carried_kalibr_camchain(),
        left,
        right,
        times: None,
        ground_truth: None,
    }
}

#[test]
fn kalibr_folders_pair_by_timestamp_names() {
    let mav0 = carried_euroc_dir().join("mav0");
    let seq = open_kalibr(
        &kalibr_input(mav0.join("cam0/data"), mav0.join("cam1/data")),
        FrameSelection::default(),
    )
    .unwrap();
    let stamps: Vec<u64> = seq.frames.iter().map(|f| f.stamp_ns).collect();
    assert_eq!(stamps, STAMPS);
    assert_eq!(seq.name, "kalibr/kalibr-camchain");
    assert!(seq.ground_truth.is_none());
    assert!(seq.notes.iter().any(|n| n.contains("no --gt")));
}

#[test]
fn kalibr_folders_pair_by_sorted_name_with_a_times_file_and_tum_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let mav0 = carried_euroc_dir().join("mav0");
    for side in ["left", "right"] {
        std::fs::create_dir(tmp.path().join(side)).unwrap();
    }
    for (i, stamp) in STAMPS.iter().enumerate() {
        std::fs::copy(
            mav0.join(format!("cam0/data/{stamp}.png")),
            tmp.path().join(format!("left/frame{i:03}.png")),
        )
        .unwrap();
        std::fs::copy(
            mav0.join(format!("cam1/data/{stamp}.png")),
            tmp.path().join(format!("right/img_{i}.png")),
        )
        .unwrap();
    }
    let times = tmp.path().join("times.txt");
    std::fs::write(&times, "0.0\n0.05\n0.1\n0.15\n").unwrap();
    // Camera-0 ground truth as TUM, at 0 and 0.1 s only: 0.05 interpolates, 0.15 is outside.
    let gt = tmp.path().join("gt.tum");
    std::fs::write(&gt, "0.0 0 0 0 0 0 0 1\n0.1 0.2 0 0 0 0 0 1\n").unwrap();
    let mut input = kalibr_input(tmp.path().join("left"), tmp.path().join("right"));
    input.times = Some(times.clone());
    input.ground_truth = Some(gt);
    let seq = open_kalibr(&input, FrameSelection::default()).unwrap();
    assert_eq!(seq.len(), 4);
    assert!(seq.frames[2].left.ends_with("left/frame002.png"));
    assert!(seq.frames[2].right.ends_with("right/img_2.png"));
    assert!((stamp_seconds(seq.frames[3].stamp_ns) - 0.15).abs() < 1e-12);
    let poses = seq.ground_truth.unwrap().poses;
    assert!((poses[1].unwrap().translation.x - 0.1).abs() < 1e-12);
    assert!(poses[3].is_none());

    // Bad inputs: unequal counts, a times file of the wrong length.
    std::fs::remove_file(tmp.path().join("right/img_3.png")).unwrap();
    let err = open_kalibr(&input, FrameSelection::default()).unwrap_err();
    assert!(err.to_string().contains("counts must be equal"), "{err}");
    std::fs::copy(
        mav0.join(format!("cam1/data/{}.png", STAMPS[3])),
        tmp.path().join("right/img_3.png"),
    )
    .unwrap();
    std::fs::write(&times, "0.0\n0.05\n0.1\n").unwrap();
    let err = open_kalibr(&input, FrameSelection::default()).unwrap_err();
    assert!(
        err.to_string().contains("3 times for 4 image pairs"),
        "{err}"
    );
}

#[test]
fn a_kalibr_file_without_t_cn_cnm1_names_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("camchain.yaml");
    let text = std::fs::read_to_string(carried_kalibr_camchain()).unwrap();
    let cut: String = text
        .lines()
        .filter(|l| !l.starts_with("  T_cn_cnm1") && !l.starts_with("  - ["))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&path, cut).unwrap();
    let err = read_camchain(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Key { key, .. } if key == "cam1.T_cn_cnm1"),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains("camchain.yaml: key cam1.T_cn_cnm1: missing"),
        "{err}"
    );
    // And an unknown distortion model there too.
    std::fs::write(
        &path,
        text.replacen("distortion_model: radtan", "distortion_model: fov", 1),
    )
    .unwrap();
    let err = read_camchain(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Key { key, .. } if key == "cam0.distortion_model"),
        "{err}"
    );
}

#[test]
fn the_shared_95_pair_excerpt_has_ground_truth_at_every_frame() {
    let Some(dir) = shared_euroc_dir() else {
        eprintln!("NOTE: ../shared/data/euroc is not beside the checkout: this test read nothing");
        return;
    };
    let seq = open(&dir).unwrap();
    assert_eq!(seq.len(), 95);
    let gt = seq.ground_truth.unwrap();
    let poses: Vec<Pose> = gt.poses.iter().map(|p| p.unwrap()).collect();
    let start = poses[0].translation.vector;
    let furthest = poses
        .iter()
        .map(|p| (p.translation.vector - start).norm())
        .fold(0.0, f64::max);
    // docs/data.md: the MAV stands on the ground, the ground truth moves about 2 mm.
    assert!(furthest < 0.004, "{furthest}");
    assert!(seq.notes.is_empty(), "{:?}", seq.notes);
}
