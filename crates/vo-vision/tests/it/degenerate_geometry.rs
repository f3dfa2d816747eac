//! Degenerate geometry on copies of the carried KITTI excerpt: no keypoints, every keypoint at
//! zero disparity (infinity), temporal matches that are all outliers, a pure rotation. Nothing
//! panics, every frame gets a finite pose, and no NaN reaches the records or the summary.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Rotation3, Vector3};
use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::{carried_kitti_root, copy_tree};
use vo_dataset::{
    load_gray_png, save_gray_png, CameraPair, FrameSelection, GrayImage, KittiSequence,
    StereoDataset,
};
use vo_geometry::Pose;
use vo_vision::runner::{run_sequence, RunOutput, RunSummary};
use vo_vision::{FrameStatus, LossCause};

fn carried_copy(dir: &Path) -> PathBuf {
    let root = dir.join("kitti");
    copy_tree(&carried_kitti_root(), &root).unwrap();
    root
}

fn png(root: &Path, side: &str, frame: usize) -> PathBuf {
    root.join("sequences/06")
        .join(side)
        .join(format!("{frame:06}.png"))
}

fn open(root: &Path, last: usize) -> KittiSequence {
    KittiSequence::open(
        root,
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

/// Every pose finite, and neither the records nor the summary hold a NaN (serde_json writes
/// a non-finite number as `null`).
fn assert_finite_outputs(out: &RunOutput, what: &str) {
    for (i, p) in out.poses_cam0.iter().enumerate() {
        assert!(
            p.to_homogeneous().iter().all(|v| v.is_finite()),
            "{what}: frame {i} pose {p:?}"
        );
    }
    let records = serde_json::to_string(&out.records).unwrap();
    let summary = serde_json::to_string(&RunSummary::from_records(&out.records)).unwrap();
    for json in [records, summary] {
        assert!(
            !json.contains("null") && !json.contains("NaN"),
            "{what}: {json}"
        );
    }
}

fn cause(out: &RunOutput, i: usize) -> Option<LossCause> {
    match &out.records[i].status {
        FrameStatus::Lost { cause, .. } => Some(*cause),
        _ => None,
    }
}

#[test]
fn smooth_images_without_keypoints() {
    let dir = tempfile::tempdir().unwrap();
    let root = carried_copy(dir.path());
    // Smooth ramps (not uniform, so they reach the detectors): no corner, blob or edge.
    for frame in 0..4 {
        let mut img = GrayImage::filled(1226, 370, 0);
        for y in 0..370 {
            for x in 0..1226 {
                img.data[y * 1226 + x] = (40 + x / 12 + y / 8 + frame * 3) as u8;
            }
        }
        for side in ["image_0", "image_1"] {
            save_gray_png(&png(&root, side, frame), &img).unwrap();
        }
    }
    let seq = open(&root, 3);
    for d in DetectorKind::PAPER {
        let out = run_sequence(&seq, &OdometryConfig::with_detector(d), |_, _| {}).unwrap();
        assert_eq!(out.poses_cam0.len(), 4, "{d}");
        assert_finite_outputs(&out, d.name());
        assert!(out.records.iter().all(|r| r.reference_features == 0), "{d}");
        for i in 1..4 {
            assert_eq!(
                cause(&out, i),
                Some(LossCause::NoReference),
                "{d} frame {i}"
            );
        }
        assert!(
            out.poses_cam0
                .iter()
                .all(|p| p.translation.vector.norm() == 0.0),
            "{d}: no motion was ever measured, so none may be predicted"
        );
    }
}

#[test]
fn identical_left_and_right_images_put_every_point_at_infinity() {
    let dir = tempfile::tempdir().unwrap();
    let root = carried_copy(dir.path());
    for frame in 0..=5 {
        std::fs::copy(png(&root, "image_0", frame), png(&root, "image_1", frame)).unwrap();
    }
    let seq = open(&root, 5);
    let defaults = OdometryConfig::with_detector(DetectorKind::Fast);
    // With a minimum disparity of 0 the zero-disparity matches reach triangulation.
    let mut zero_min = defaults.clone();
    zero_min.stereo.min_disparity_px = 0.0;
    let intact = run_sequence(&open(&carried_kitti_root(), 5), &defaults, |_, _| {}).unwrap();
    for (label, config) in [("default", defaults), ("min disparity 0", zero_min)] {
        let out = run_sequence(&seq, &config, |_, _| {}).unwrap();
        assert_finite_outputs(&out, label);
        assert_eq!(out.records.len(), 6);
        if config.stereo.min_disparity_px == 0.0 {
            // Depths of f·B/d for d near 0 leave the translation unobservable: PnP returns
            // hundreds of metres a frame, which the plausibility check refuses, and the
            // fallback (no velocity was ever measured) keeps the camera still.
            for i in 1..=5 {
                assert_eq!(
                    cause(&out, i),
                    Some(LossCause::ImplausibleMotion),
                    "{label} {i}"
                );
                assert!(
                    out.poses_cam0[i].translation.vector.norm() < 1e-9,
                    "{label} {i}"
                );
            }
            continue;
        }
        for i in 0..=5 {
            // The true matches lie at zero disparity; only look-alikes elsewhere on the row
            // survive the ratio test and the left–right check, a small fraction of the
            // intact pair's matches.
            let (now, before) = (
                out.records[i].stereo_matches,
                intact.records[i].stereo_matches,
            );
            assert!(
                5 * now < before,
                "{label} frame {i}: {now} stereo matches, intact {before}"
            );
            for side in [
                out.records[i].reference_features,
                out.records[i].pnp_inliers,
            ] {
                assert!(side < before, "{label} frame {i}");
            }
        }
    }
}

#[test]
fn temporal_matches_that_are_all_outliers() {
    let dir = tempfile::tempdir().unwrap();
    let root = carried_copy(dir.path());
    // Frame 2 shows frame 9's scene upside down: its stereo pairs are valid (a vertical flip
    // keeps the rows), but nothing in it matches frame 1 consistently.
    for side in ["image_0", "image_1"] {
        let img = load_gray_png(&png(&root, side, 9)).unwrap();
        let (w, h) = (img.width as usize, img.height as usize);
        let mut flipped = img.clone();
        for y in 0..h {
            flipped.data[y * w..(y + 1) * w]
                .copy_from_slice(&img.data[(h - 1 - y) * w..(h - y) * w]);
        }
        save_gray_png(&png(&root, side, 2), &flipped).unwrap();
    }
    let seq = open(&root, 6);
    for d in [DetectorKind::Fast, DetectorKind::Orb] {
        let out = run_sequence(&seq, &OdometryConfig::with_detector(d), |_, _| {}).unwrap();
        assert_finite_outputs(&out, d.name());
        // Frame 2 against frame 1, and frame 3 against the flipped frame 2: no consistent motion.
        for i in [2, 3] {
            assert!(
                matches!(
                    cause(&out, i),
                    Some(LossCause::TooFewMatches | LossCause::TooFewInliers)
                ),
                "{d} frame {i}: {:?}",
                out.records[i]
            );
        }
        for i in [4, 5, 6] {
            assert_eq!(out.records[i].status, FrameStatus::Ok, "{d} frame {i}");
        }
        // The fallback carried the trajectory over the two lost frames.
        let gt = seq.ground_truth().unwrap();
        let err = (out.poses_cam0[6].translation.vector - gt[6].translation.vector).norm();
        assert!(
            err < 0.5,
            "{d}: {err:.3} m from the ground truth at frame 6"
        );
    }
}

/// Resamples `img` as seen by a camera turned by `r_new_old` about its centre: a pixel x of the
/// new view shows the old view at K R⁻¹ K⁻¹ x (bilinear; black outside).
fn rotate_view(img: &GrayImage, k: &Matrix3<f64>, r_new_old: &Rotation3<f64>) -> GrayImage {
    let (w, h) = (img.width as usize, img.height as usize);
    let to_old = k * r_new_old.inverse().matrix() * k.try_inverse().unwrap();
    let mut out = GrayImage::filled(img.width, img.height, 0);
    for y in 0..h {
        for x in 0..w {
            let p = to_old * Vector3::new(x as f64, y as f64, 1.0);
            let (u, v) = (p.x / p.z, p.y / p.z);
            if u < 0.0 || v < 0.0 || u >= (w - 1) as f64 || v >= (h - 1) as f64 {
                continue;
            }
            let (x0, y0) = (u.floor() as usize, v.floor() as usize);
            let (fx, fy) = (u - x0 as f64, v - y0 as f64);
            let at = |xx: usize, yy: usize| f64::from(img.data[yy * w + xx]);
            let value = (1.0 - fy) * ((1.0 - fx) * at(x0, y0) + fx * at(x0 + 1, y0))
                + fy * ((1.0 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
            out.data[y * w + x] = value.round() as u8;
        }
    }
    out
}

#[test]
fn pure_rotation_is_measured_as_rotation() {
    let dir = tempfile::tempdir().unwrap();
    let root = carried_copy(dir.path());
    let seq0 = open(&root, 0);
    let c = seq0.rig().camera;
    let k = Matrix3::new(c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
    // Frames 1–4 turn the rig about the vertical axis by 0.5° a frame, without moving it. Each
    // camera of the pair is rotated about its own centre, which for the right camera is off a
    // rigid rig rotation by (R − I)·baseline: under 5 mm a frame here.
    let step_deg: f64 = 0.5;
    let left0 = load_gray_png(&png(&root, "image_0", 0)).unwrap();
    let right0 = load_gray_png(&png(&root, "image_1", 0)).unwrap();
    for frame in 1..=4 {
        let r =
            Rotation3::from_axis_angle(&Vector3::y_axis(), (step_deg * frame as f64).to_radians());
        save_gray_png(&png(&root, "image_0", frame), &rotate_view(&left0, &k, &r)).unwrap();
        save_gray_png(&png(&root, "image_1", frame), &rotate_view(&right0, &k, &r)).unwrap();
    }
    let seq = open(&root, 4);
    for d in [DetectorKind::Fast, DetectorKind::Orb] {
        let out = run_sequence(&seq, &OdometryConfig::with_detector(d), |_, _| {}).unwrap();
        assert_finite_outputs(&out, d.name());
        for i in 1..=4 {
            assert_eq!(
                out.records[i].status,
                FrameStatus::Ok,
                "{d} frame {i}: {:?}",
                out.records[i]
            );
            let truth =
                Rotation3::from_axis_angle(&Vector3::y_axis(), (step_deg * i as f64).to_radians());
            let pose: &Pose = &out.poses_cam0[i];
            // The world pose of the camera is the inverse of the view rotation.
            let error_deg = (pose.rotation.to_rotation_matrix() * truth)
                .angle()
                .to_degrees();
            let moved = pose.translation.vector.norm();
            assert!(
                error_deg < 0.05,
                "{d} frame {i}: rotation off by {error_deg:.4}°"
            );
            assert!(
                moved < 0.03,
                "{d} frame {i}: a pure rotation moved the camera {moved:.3} m"
            );
        }
    }
}
