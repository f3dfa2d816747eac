//! `vobench info`, `run` and `eval` on raw rigs: the EuRoC/ASL layout (`--euroc`) and a Kalibr
//! calibration (`--camchain --left --right`), on the carried V1_01_easy frames and, when it is
//! beside the checkout, the 95-pair shared excerpt (the "done when" command).

use std::path::Path;
use std::process::Command;

use vo_dataset::testdata::{carried_euroc_dir, carried_kalibr_camchain, shared_euroc_dir};
use vo_dataset::{Trajectory, TrajectoryFormat};

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_vobench"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn info_prints_the_rectified_euroc_rig() {
    let dir = carried_euroc_dir();
    let (code, out, err) = run(&["info", "--euroc", s(&dir)]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("sequence   euroc/V1_01_easy-standing"),
        "{out}"
    );
    assert!(out.contains("frames     4"), "{out}");
    assert!(out.contains("raw cam0   752x480  fx 458.6540"), "{out}");
    assert!(out.contains("radial-tangential"), "{out}");
    // The rectified rig: new K, the 11 cm baseline and the valid region.
    assert!(out.contains("camera     fx 436.2346  fy 436.2346"), "{out}");
    assert!(out.contains("baseline   0.1100"), "{out}");
    assert!(out.contains("valid      x 0 … 751, y 0 … 479"), "{out}");
    assert!(out.contains("truth      4 of 4 frames"), "{out}");
}

#[test]
fn euroc_bad_input_is_exit_3_naming_the_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    vo_dataset::testdata::copy_tree(&carried_euroc_dir(), tmp.path()).unwrap();
    let yaml = tmp.path().join("mav0/cam0/sensor.yaml");
    let text = std::fs::read_to_string(&yaml).unwrap();
    std::fs::write(&yaml, text.replace("radial-tangential", "fov")).unwrap();
    let (code, _, err) = run(&["info", "--euroc", s(tmp.path())]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("cam0/sensor.yaml: key distortion_model: unknown distortion model \"fov\""),
        "{err}"
    );
    // --euroc and --kitti together is a usage error.
    let (code, _, _) = run(&["info", "--euroc", s(tmp.path()), "--kitti", s(tmp.path())]);
    assert_eq!(code, 2);
}

#[test]
fn run_on_the_carried_euroc_frames_writes_kitti_and_tum_and_pairs_by_timestamp() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("traj.txt");
    let gt = tmp.path().join("gt.tum");
    let stats = tmp.path().join("stats.json");
    let (code, stdout, err) = run(&[
        "run",
        "--euroc",
        s(&carried_euroc_dir()),
        "--detector",
        "gftt",
        "--out",
        s(&out),
        "--gt-out",
        s(&gt),
        "--stats",
        s(&stats),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("frames     4 (0 lost"), "{stdout}");
    assert!(
        stdout.contains("paired     by timestamp (within 0.01 s): 4 of 4 frames have ground truth"),
        "{stdout}"
    );
    let kitti = Trajectory::read(&out, Some(TrajectoryFormat::Kitti)).unwrap();
    let tum = Trajectory::read(&tmp.path().join("traj.tum"), Some(TrajectoryFormat::Tum)).unwrap();
    assert_eq!(kitti.len(), 4);
    assert_eq!(tum.poses.len(), 4);
    let stamps = tum.stamps.unwrap();
    assert!(
        (stamps[0] - 1_403_715_273.262_143).abs() < 1e-6,
        "{stamps:?}"
    );
    assert!((stamps[3] - stamps[0] - 0.15).abs() < 1e-5, "{stamps:?}");
    for (a, b) in kitti.poses.iter().zip(&tum.poses) {
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-8);
    }
    // Standing still: the estimate stays within a few millimetres.
    assert!(kitti.poses[3].translation.vector.norm() < 0.005);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(
        json["accuracy"]["ape_se3_rmse_m"].as_f64().unwrap() < 0.005,
        "{json}"
    );
    assert!(json["accuracy_pairing"]
        .as_str()
        .unwrap()
        .starts_with("by timestamp"));
    let truth = Trajectory::read(&gt, Some(TrajectoryFormat::Tum)).unwrap();
    assert_eq!(truth.stamps.unwrap(), stamps);
    assert!(
        truth.poses[0].translation.vector.norm() < 1e-9,
        "the ground truth starts at the identity"
    );
}

#[test]
fn run_on_a_kalibr_rig_reads_the_same_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let mav0 = carried_euroc_dir().join("mav0");
    let (euroc_out, kalibr_out) = (tmp.path().join("euroc.txt"), tmp.path().join("kalibr.txt"));
    let (code, _, err) = run(&[
        "run",
        "--euroc",
        s(&mav0),
        "--detector",
        "fast",
        "--out",
        s(&euroc_out),
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, stdout, err) = run(&[
        "run",
        "--camchain",
        s(&carried_kalibr_camchain()),
        "--left",
        s(&mav0.join("cam0/data")),
        "--right",
        s(&mav0.join("cam1/data")),
        "--detector",
        "fast",
        "--out",
        s(&kalibr_out),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("accuracy   no ground truth"), "{stdout}");
    // Same rig (to the digits the camchain prints), same images: the same trajectory.
    let a = Trajectory::read(&euroc_out, Some(TrajectoryFormat::Kitti)).unwrap();
    let b = Trajectory::read(&kalibr_out, Some(TrajectoryFormat::Kitti)).unwrap();
    assert_eq!(a.len(), 4);
    for (p, q) in a.poses.iter().zip(&b.poses) {
        assert!((p.translation.vector - q.translation.vector).norm() < 1e-9);
        assert!(p.rotation.angle_to(&q.rotation) < 1e-9);
    }
    let (code, _, err) = run(&[
        "info",
        "--camchain",
        s(&carried_kalibr_camchain()),
        "--left",
        s(&mav0.join("cam0/data")),
    ]);
    assert_eq!(
        code, 2,
        "--camchain without --right is a usage error: {err}"
    );
}

/// The "done when": rectifies, tracks and reports accuracy by timestamps; then
/// `vobench eval` pairs the TUM estimate with the ground truth by timestamp.
#[test]
fn run_and_eval_on_the_shared_95_pairs() {
    let Some(dir) = shared_euroc_dir() else {
        eprintln!("NOTE: ../shared/data/euroc is not beside the checkout: this test read nothing");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("traj.txt");
    let gt = tmp.path().join("gt.tum");
    let (code, stdout, err) = run(&[
        "run",
        "--euroc",
        s(&dir),
        "--detector",
        "gftt",
        "--out",
        s(&out),
        "--gt-out",
        s(&gt),
    ]);
    assert_eq!(code, 0, "{err}");
    eprintln!("{stdout}");
    assert!(stdout.contains("frames     95 (0 lost"), "{stdout}");
    assert!(
        stdout.contains("95 of 95 frames have ground truth"),
        "{stdout}"
    );
    let tum = tmp.path().join("traj.tum");
    let report = tmp.path().join("eval.json");
    let (code, stdout, err) = run(&[
        "eval",
        "--gt",
        s(&gt),
        "--est",
        s(&tum),
        "--json",
        s(&report),
    ]);
    assert_eq!(code, 0, "{err}");
    eprintln!("{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["pairs"], 95, "{json}");
    assert_eq!(json["pairing"]["method"], "timestamp", "{json}");
    // Standing still: the estimate stays within 3 mm and 0.3° of the ground truth.
    let ape_t = json["ape"]["translation_m"]["max"].as_f64().unwrap();
    let ape_r = json["ape"]["rotation_deg"]["max"].as_f64().unwrap();
    assert!(ape_t < 0.003, "{ape_t}");
    assert!(ape_r < 0.3, "{ape_r}");
}

#[test]
fn mono_reads_the_rectified_left_camera_of_a_euroc_sequence() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("mono.txt");
    let (code, stdout, err) = run(&["mono", "--euroc", s(&carried_euroc_dir()), "--out", s(&out)]);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("mono       euroc/V1_01_easy-standing (rectified left camera)"),
        "{stdout}"
    );
    assert!(stdout.contains("frames     4 (0 lost"), "{stdout}");
    assert_eq!(
        Trajectory::read(&out, Some(TrajectoryFormat::Kitti))
            .unwrap()
            .len(),
        4
    );
    let (code, _, err) = run(&[
        "mono",
        "--euroc",
        s(&carried_euroc_dir()),
        "--parking",
        s(tmp.path()),
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 3, "two datasets at once: {err}");
}
