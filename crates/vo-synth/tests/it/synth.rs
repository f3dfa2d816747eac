//! The synthetic sequences end to end: geometry of the renders, the written KITTI layout,
//! determinism, routes, moving objects and exposure.

use std::path::Path;

use nalgebra::Point3;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset, Trajectory};
use vo_synth::{
    render_frame, render_view, write_sequence, CameraConfig, GroundPose, Material, RigError, Route,
    Scene, SceneBox, SynthConfig, SynthError, World,
};

/// KITTI's rig at a third of the resolution: the same geometry, nine times fewer pixels.
fn small_camera() -> CameraConfig {
    let k = CameraConfig::default();
    let s = 1.0 / 3.0;
    CameraConfig {
        width: 414,
        height: 125,
        fx: k.fx * s,
        fy: k.fy * s,
        cx: (k.cx + 0.5) * s - 0.5,
        cy: (k.cy + 0.5) * s - 0.5,
        ..k
    }
}

fn small_config(route: Route, frames: usize) -> SynthConfig {
    SynthConfig {
        frames: Some(frames),
        route,
        camera: small_camera(),
        ..SynthConfig::default()
    }
}

/// Intensity-weighted centroid of the pixels brighter than `background` in a window.
fn bright_centroid(
    img: &vo_dataset::GrayImage,
    around: (f64, f64),
    half: i64,
    background: f64,
) -> (f64, f64) {
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in (around.1 as i64 - half)..=(around.1 as i64 + half) {
        for x in (around.0 as i64 - half)..=(around.0 as i64 + half) {
            let w = (f64::from(img.get(x as u32, y as u32)) - background).max(0.0);
            sw += w;
            sx += w * x as f64;
            sy += w * y as f64;
        }
    }
    assert!(sw > 0.0, "no bright pixels near {around:?}");
    (sx / sw, sy / sw)
}

/// A bright square panel (0.3 m, unlit, untextured) in front of a dark wall, seen by a
/// camera that is off the origin and turned, so nothing lines up by accident: the scene, the
/// eye and the panel face's centre (world coordinates, y down from camera height).
fn marker_scene(config: &SynthConfig) -> (Scene, GroundPose, Point3<f64>) {
    let eye = GroundPose {
        x: 0.7,
        z: 3.0,
        heading: 0.08,
    };
    let (fx, fz) = eye.forward();
    let (rx, rz) = eye.right();
    let mut world = World::empty();
    let (lateral, ahead, height) = (-1.3, 14.0, 2.4);
    let marker_centre = (
        eye.x + ahead * fx + lateral * rx,
        eye.z + ahead * fz + lateral * rz,
    );
    let half_thickness = 0.001;
    world.boxes.push(SceneBox {
        centre_x: marker_centre.0,
        centre_z: marker_centre.1,
        heading: eye.heading,
        half_length: half_thickness,
        half_width: 0.15,
        bottom: height - 0.15,
        top: height + 0.15,
        material: Material::Flat(0.9),
        id: 1,
        moving: false,
    });
    world.boxes.push(SceneBox {
        centre_x: eye.x + (ahead + 3.0) * fx,
        centre_z: eye.z + (ahead + 3.0) * fz,
        heading: eye.heading,
        half_length: 1.0,
        half_width: 30.0,
        bottom: 0.0,
        top: 20.0,
        material: Material::Flat(0.1),
        id: 2,
        moving: false,
    });
    let scene = Scene::with_world(config, world).unwrap();
    let face = Point3::new(
        marker_centre.0 - half_thickness * fx,
        config.camera.height_above_road - height,
        marker_centre.1 - half_thickness * fz,
    );
    (scene, eye, face)
}

/// Where the marker's centre is rendered in the left and right images.
fn marker_centroids(scene: &Scene, eye: &GroundPose, face: &Point3<f64>) -> [(f64, f64); 2] {
    let pair = render_view(scene, eye, 0.0, 0);
    let rig = scene.rig();
    let in_left = eye.camera_pose().inverse() * face;
    let in_right = Point3::new(in_left.x - rig.baseline, in_left.y, in_left.z);
    let expected_left = rig.camera.project(&in_left).unwrap();
    let expected_right = rig.camera.project(&in_right).unwrap();
    let background = 0.1 * 255.0 + 1.0;
    // The search windows (±20 px) hold rig errors of a few pixels.
    [
        bright_centroid(
            &pair.left,
            (expected_left.x, expected_left.y),
            20,
            background,
        ),
        bright_centroid(
            &pair.right,
            (expected_right.x, expected_right.y),
            20,
            background,
        ),
    ]
}

fn exact_marker_config() -> SynthConfig {
    SynthConfig {
        supersampling: 4,
        noise_sigma: 0.0,
        exposure_variation: 0.0,
        ..SynthConfig::default()
    }
}

#[test]
fn known_point_projects_where_it_is_rendered_in_both_images() {
    let config = exact_marker_config();
    let (scene, eye, face) = marker_scene(&config);
    let [left, right] = marker_centroids(&scene, &eye, &face);
    let rig = scene.rig();
    let in_left = eye.camera_pose().inverse() * face;
    let in_right = Point3::new(in_left.x - rig.baseline, in_left.y, in_left.z);
    let expected_left = rig.camera.project(&in_left).unwrap();
    let expected_right = rig.camera.project(&in_right).unwrap();
    let err_left = (left.0 - expected_left.x).hypot(left.1 - expected_left.y);
    let err_right = (right.0 - expected_right.x).hypot(right.1 - expected_right.y);
    eprintln!("marker centroid error: left {err_left:.4} px, right {err_right:.4} px ({left:?} vs {expected_left:?}, {right:?} vs {expected_right:?})");
    assert!(
        err_left < 0.05 && err_right < 0.05,
        "{err_left} {err_right}"
    );
    // Stereo: same row, disparity f·B/Z.
    let disparity = left.0 - right.0;
    let expected = rig.camera.fx * rig.baseline / in_left.z;
    assert!(
        (disparity - expected).abs() < 0.05,
        "{disparity} vs {expected}"
    );
}

#[test]
fn rig_errors_move_the_right_image_only_and_the_calibration_stays_nominal() {
    let nominal = exact_marker_config();
    let error = RigError {
        disparity_offset_px: 0.3,
        vertical_misalignment_px: -0.4,
        baseline_scale_error: 0.02,
    };
    let with_error = SynthConfig {
        rig_error: error,
        ..nominal.clone()
    };
    let (scene, eye, face) = marker_scene(&nominal);
    let (scene_err, _, _) = marker_scene(&with_error);
    let [left, right] = marker_centroids(&scene, &eye, &face);
    let [left_err, right_err] = marker_centroids(&scene_err, &eye, &face);
    assert_eq!(
        render_view(&scene, &eye, 0.0, 0).left,
        render_view(&scene_err, &eye, 0.0, 0).left,
        "the left camera is the reference: unchanged"
    );
    assert_eq!(left, left_err);
    // The right image: shifted by the offset, the misalignment, and the parallax of the
    // longer baseline (f·ΔB/Z, about 0.6 px here).
    let rig = scene.rig();
    let z = (eye.camera_pose().inverse() * face).z;
    let expected_dx =
        error.disparity_offset_px - rig.camera.fx * rig.baseline * error.baseline_scale_error / z;
    let (dx, dy) = (right_err.0 - right.0, right_err.1 - right.1);
    eprintln!("right marker moved by ({dx:.4}, {dy:.4}) px, expected ({expected_dx:.4}, -0.4)");
    assert!((dx - expected_dx).abs() < 0.03, "{dx} vs {expected_dx}");
    assert!((dy - error.vertical_misalignment_px).abs() < 0.03, "{dy}");
    // The sequence on disk carries the nominal calibration.
    let dir = tempfile::tempdir().unwrap();
    let small = SynthConfig {
        rig_error: error,
        ..small_config(Route::Straight, 2)
    };
    write_sequence(&small, dir.path(), "00").unwrap();
    let seq = KittiSequence::open(
        dir.path(),
        "00",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let read = seq.rig();
    let expected = small.camera.rig();
    assert!((read.camera.cx - expected.camera.cx).abs() < 1e-9);
    assert!((read.camera.cy - expected.camera.cy).abs() < 1e-9);
    assert!((read.baseline - expected.baseline).abs() < 1e-9);
    // Out-of-range errors are refused, naming the knob.
    for (bad, name) in [
        (
            RigError {
                disparity_offset_px: 9.0,
                ..RigError::default()
            },
            "disparity offset",
        ),
        (
            RigError {
                vertical_misalignment_px: f64::NAN,
                ..RigError::default()
            },
            "vertical misalignment",
        ),
        (
            RigError {
                baseline_scale_error: -0.5,
                ..RigError::default()
            },
            "baseline scale",
        ),
    ] {
        let refused = Scene::new(&SynthConfig {
            rig_error: bad,
            ..SynthConfig::default()
        });
        assert!(
            matches!(&refused, Err(SynthError::Config(m)) if m.contains(name)),
            "{name}: {refused:?}"
        );
    }
}

fn read_poses(path: &Path) -> Vec<vo_geometry::Pose> {
    Trajectory::read(path, None).unwrap().poses
}

#[test]
fn poses_file_is_the_exact_camera_path_and_the_reader_gets_the_rig() {
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig {
        seed: 3,
        ..small_config(Route::Loop, 12)
    };
    let summary = write_sequence(&config, dir.path(), "07").unwrap();
    assert_eq!(summary.frames, 12);
    let scene = Scene::new(&config).unwrap();
    let poses = read_poses(&dir.path().join("poses/07.txt"));
    assert_eq!(poses.len(), 12);
    assert!((poses[0].to_homogeneous() - nalgebra::Matrix4::identity()).norm() < 1e-15);
    for (k, p) in poses.iter().enumerate() {
        let exact = scene
            .drive()
            .pose_at(k as f64 / config.camera.frame_rate_hz);
        let err = (p.to_homogeneous() - exact.to_homogeneous()).abs().max();
        assert!(err <= 1e-9, "frame {k}: {err}");
    }
    // Summary: distance driven at up to 14 m/s over 1.1 s.
    assert!((summary.route_length_m - scene.distance(11)).abs() < 1e-12);
    assert!(summary.route_length_m > 10.0 && summary.route_length_m < 16.0);

    let seq = KittiSequence::open(
        dir.path(),
        "07",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    assert_eq!(seq.len(), 12);
    let rig = seq.rig();
    let c = &config.camera;
    assert_eq!((rig.width, rig.height), (c.width, c.height));
    for (got, want) in [
        (rig.camera.fx, c.fx),
        (rig.camera.fy, c.fy),
        (rig.camera.cx, c.cx),
        (rig.camera.cy, c.cy),
        (rig.baseline, c.baseline),
    ] {
        assert!(
            (got - want).abs() < 1e-9 * want.abs().max(1.0),
            "{got} vs {want}"
        );
    }
    assert_eq!(rig.left_offset_in_cam0, [0.0; 3]);
    assert!(seq.notes().is_empty(), "{:?}", seq.notes());
    assert!((seq.timestamp(11) - 1.1).abs() < 1e-12);
    let gt = seq.ground_truth().unwrap();
    assert_eq!(gt.len(), 12);
    // The images on disk are the renders.
    let frame = seq.load(5).unwrap();
    let pair = render_frame(&scene, 5);
    assert_eq!(frame.left, pair.left);
    assert_eq!(frame.right, pair.right);
}

fn all_files(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(root).unwrap().display().to_string();
                out.push((rel, std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_config_writes_the_same_bytes() {
    let config = SynthConfig {
        seed: 11,
        moving_objects: true,
        exposure_steps: true,
        supersampling: 2,
        ..small_config(Route::Turn, 4)
    };
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    write_sequence(&config, a.path(), "00").unwrap();
    write_sequence(&config, b.path(), "00").unwrap();
    let (fa, fb) = (all_files(a.path()), all_files(b.path()));
    assert_eq!(fa.len(), 2 * 4 + 3);
    assert!(fa == fb, "two runs of one config differ");
    // Another seed is another world and other noise.
    write_sequence(&SynthConfig { seed: 12, ..config }, c.path(), "00").unwrap();
    let fc = all_files(c.path());
    let differing = fa.iter().zip(&fc).filter(|(x, y)| x.1 != y.1).count();
    assert!(differing >= 8, "{differing} files differ between seeds");
}

/// Frames are rendered on the pool and written by the calling thread, or one at a time when
/// the caller is itself a pool worker: both write the same files, with progress for each.
#[test]
fn a_pool_worker_writes_the_same_bytes_and_a_failed_write_names_its_file() {
    let config = SynthConfig {
        seed: 3,
        ..small_config(Route::Turn, 5)
    };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let mut reported = Vec::new();
    vo_synth::write_sequence_with_progress(&config, a.path(), "00", &mut |done, total| {
        reported.push((done, total))
    })
    .unwrap();
    assert_eq!(reported, (0..=5).map(|k| (k, 5)).collect::<Vec<_>>());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| write_sequence(&config, b.path(), "00"))
        .unwrap();
    assert!(
        all_files(a.path()) == all_files(b.path()),
        "pool worker wrote other files"
    );

    // A directory where frame 3's left image goes: the rename onto it fails, the error names
    // the file and the other frames' workers stop instead of waiting forever.
    let c = tempfile::tempdir().unwrap();
    let blocked = c.path().join("sequences/00/image_0/000003.png");
    std::fs::create_dir_all(blocked.join("occupied")).unwrap();
    let err = write_sequence(&config, c.path(), "00").unwrap_err();
    assert!(matches!(err, SynthError::Write(_)), "{err}");
    assert!(err.to_string().contains("000003.png"), "{err}");
}

#[test]
fn routes_have_the_promised_turns_lengths_and_speeds() {
    let config = SynthConfig::default();
    let scene = Scene::new(&config).unwrap();
    let path = &scene.drive().path;
    assert!(
        (1900.0..2100.0).contains(&path.length()),
        "{}",
        path.length()
    );
    let (mut lefts, mut rights, mut gentle) = (0, 0, 0);
    for p in &path.pieces {
        if let vo_synth::route::Piece::Arc { radius, angle } = *p {
            assert!((angle.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
            match (radius > 50.0, angle > 0.0) {
                (true, _) => gentle += 1,
                (false, true) => rights += 1,
                (false, false) => lefts += 1,
            }
        }
    }
    assert_eq!((lefts, rights, gentle), (4, 1, 1));
    // One lap: the ground truth turns once around and comes back to the start.
    let poses = scene.poses();
    let heading = |p: &vo_geometry::Pose| {
        let z = p.rotation * nalgebra::Vector3::z();
        z.x.atan2(z.z)
    };
    let mut turned = 0.0;
    let mut max_speed: f64 = 0.0;
    let mut min_speed = f64::INFINITY;
    for w in poses.windows(2) {
        let mut d = heading(&w[1]) - heading(&w[0]);
        d = (d + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
            - std::f64::consts::PI;
        turned += d;
        let v = (w[1].translation.vector - w[0].translation.vector).norm() * 10.0;
        max_speed = max_speed.max(v);
        min_speed = min_speed.min(v);
        // A level camera: no pitch or roll, constant height.
        assert!(w[1].translation.vector.y.abs() < 1e-12);
    }
    assert!(
        (turned + 2.0 * std::f64::consts::PI).abs() < 1e-6,
        "{turned}"
    );
    assert!(max_speed <= 15.0 && max_speed > 13.0, "{max_speed}");
    assert!(min_speed < 5.0, "no slowing down in turns: {min_speed}");
    let last = poses.last().unwrap().translation.vector;
    assert!(
        last.norm() < 15.0,
        "lap ends {} m from the start",
        last.norm()
    );

    // The turn route: about 300 frames with one 90° left turn.
    let turn = Scene::new(&SynthConfig {
        route: Route::Turn,
        ..SynthConfig::default()
    })
    .unwrap();
    assert!((295..=320).contains(&turn.frames()), "{}", turn.frames());
    let first = heading(&turn.pose(0));
    let end = heading(&turn.pose(turn.frames() - 1));
    assert!((end - first + std::f64::consts::FRAC_PI_2).abs() < 1e-9);
}

#[test]
fn moving_objects_change_their_pixels_only() {
    let statics = SynthConfig {
        seed: 5,
        ..small_config(Route::Loop, 200)
    };
    let dynamic = SynthConfig {
        moving_objects: true,
        ..statics.clone()
    };
    let (a, b) = (Scene::new(&statics).unwrap(), Scene::new(&dynamic).unwrap());
    let mut moving_pixels = 0;
    for frame in [0, 60, 150] {
        assert_eq!(a.pose(frame), b.pose(frame), "ground truth must not move");
        let (pa, pb) = (render_frame(&a, frame), render_frame(&b, frame));
        assert!(pa.left_moving.iter().all(|m| !m));
        for (img_a, img_b, mask) in [
            (&pa.left, &pb.left, &pb.left_moving),
            (&pa.right, &pb.right, &pb.right_moving),
        ] {
            let mut changed = 0;
            for (i, &moving) in mask.iter().enumerate() {
                if moving {
                    moving_pixels += 1;
                    changed += usize::from(img_a.data[i] != img_b.data[i]);
                } else {
                    assert_eq!(img_a.data[i], img_b.data[i], "static pixel {i} changed");
                }
            }
            assert!(changed > 0 || mask.iter().all(|m| !m));
        }
    }
    // The car ahead alone covers some hundred pixels at this resolution.
    assert!(moving_pixels > 300, "{moving_pixels}");
}

#[test]
fn exposure_drifts_within_its_amplitude_and_steps_when_asked() {
    let base = SynthConfig::default();
    let drift = Scene::new(&base).unwrap();
    let amplitude = base.exposure_variation;
    let gains: Vec<f64> = (0..3000)
        .map(|k| drift.exposure_gain(k as f64 * 0.1))
        .collect();
    let (lo, hi) = gains
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &g| (l.min(g), h.max(g)));
    assert!(lo >= (-amplitude).exp() - 1e-12 && hi <= amplitude.exp() + 1e-12);
    assert!(hi - lo > amplitude, "gain hardly varies: {lo} … {hi}");
    let max_jump = |s: &Scene| {
        (1..3000)
            .map(|k| {
                (s.exposure_gain(k as f64 * 0.1) / s.exposure_gain((k - 1) as f64 * 0.1))
                    .ln()
                    .abs()
            })
            .fold(0.0, f64::max)
    };
    let steps = Scene::new(&SynthConfig {
        exposure_steps: true,
        ..base
    })
    .unwrap();
    assert!(max_jump(&drift) < 0.05);
    assert!(max_jump(&steps) > 0.1, "{}", max_jump(&steps));
}

#[test]
fn images_have_structure_where_odometry_looks() {
    let scene = Scene::new(&SynthConfig::default()).unwrap();
    let pair = render_frame(&scene, 40);
    let img = &pair.left;
    let (w, h) = (img.width as usize, img.height as usize);
    // Mean absolute horizontal and vertical gradient in the lower half, and its spread.
    let mut grad = 0.0;
    let mut strong = 0;
    for y in h / 2..h - 1 {
        for x in 0..w - 1 {
            let p = f64::from(img.data[y * w + x]);
            let g = (p - f64::from(img.data[y * w + x + 1])).abs()
                + (p - f64::from(img.data[(y + 1) * w + x])).abs();
            grad += g;
            strong += usize::from(g > 20.0);
        }
    }
    let n = ((h / 2 - 1) * (w - 1)) as f64;
    eprintln!(
        "lower half: mean gradient {:.2}, strong-edge pixels {strong}",
        grad / n
    );
    assert!(grad / n > 2.5, "{}", grad / n);
    assert!(strong > 2000, "{strong}");
}

#[test]
fn bad_configs_are_refused_with_a_reason() {
    let too_long = Scene::new(&SynthConfig {
        route: Route::Turn,
        frames: Some(100_000),
        ..SynthConfig::default()
    });
    assert!(matches!(too_long, Err(SynthError::Config(m)) if m.contains("turn")));
    let ss = Scene::new(&SynthConfig {
        supersampling: 0,
        ..SynthConfig::default()
    });
    assert!(matches!(ss, Err(SynthError::Config(m)) if m.contains("supersampling")));
    let dir = tempfile::tempdir().unwrap();
    let name = write_sequence(&small_config(Route::Turn, 1), dir.path(), "../x");
    assert!(matches!(name, Err(SynthError::Config(_))));
    // The loop can be driven more than once.
    let laps = Scene::new(&SynthConfig {
        frames: Some(5000),
        ..SynthConfig::default()
    })
    .unwrap();
    assert_eq!(laps.frames(), 5000);
    assert!(laps.distance(4999) > 2000.0 + 1000.0);
}

#[test]
fn the_colour_pair_is_written_in_kittis_colour_layout_and_reads_as_its_luma() {
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig {
        pair: CameraPair::Colour,
        ..small_config(Route::Straight, 2)
    };
    write_sequence(&config, dir.path(), "00").unwrap();
    let seq_dir = dir.path().join("sequences/00");
    assert!(seq_dir.join("image_2/000001.png").exists());
    assert!(seq_dir.join("image_3/000001.png").exists());
    assert!(!seq_dir.join("image_0").exists());
    // The colour rig: camera 2 left of camera 0, 0.5323 m to camera 3, the nominal intrinsics.
    let seq = KittiSequence::open(
        dir.path(),
        "00",
        CameraPair::Colour,
        FrameSelection::default(),
    )
    .unwrap();
    let rig = seq.rig();
    assert!((rig.baseline - vo_synth::KITTI_COLOUR_BASELINE_M).abs() < 1e-9);
    assert!((rig.left_offset_in_cam0[0] - vo_synth::KITTI_COLOUR_LEFT_OFFSET_M).abs() < 1e-9);
    assert!((rig.camera.fx - config.camera.fx).abs() < 1e-9);
    let scene = Scene::new(&config).unwrap();
    assert!((scene.rig().baseline - rig.baseline).abs() < 1e-9);
    // The files are RGB with colour in them; read as gray they are the rendered gray.
    let pair = render_frame(&scene, 1);
    let rgb = pair.left_rgb.as_ref().unwrap();
    let chroma = rgb
        .chunks(3)
        .filter(|p| (i32::from(p[2]) - i32::from(p[0])).abs() > 20)
        .count();
    assert!(chroma > rgb.len() / 3 / 10, "{chroma} coloured pixels");
    let frame = seq.load(1).unwrap();
    assert_eq!(frame.left, pair.left);
    assert_eq!(frame.right, pair.right);
    let luma: Vec<u8> = rgb
        .chunks(3)
        .map(|p| vo_dataset::luma(p[0], p[1], p[2]))
        .collect();
    assert_eq!(luma, pair.left.data);
    // The mosaic and demosaicing leave their mark: the gray sensor's render differs.
    let gray = render_frame(
        &Scene::new(&SynthConfig {
            pair: CameraPair::Gray,
            ..config.clone()
        })
        .unwrap(),
        1,
    );
    assert!(gray.left_rgb.is_none());
    assert_ne!(gray.left, pair.left);
}

/// Lateral (camera x, right) and forward (camera z) position of a world ground point seen
/// from a frame's camera.
fn in_camera(scene: &Scene, frame: usize, x: f64, z: f64) -> (f64, f64) {
    let p = scene.pose(frame).inverse() * Point3::new(x, 0.0, z);
    (p.x, p.z)
}

#[test]
fn highway_is_a_fast_motorway_with_few_near_features_and_overtaking_traffic() {
    let config = SynthConfig {
        route: Route::Highway,
        moving_objects: true,
        ..SynthConfig::default()
    };
    let scene = Scene::new(&config).unwrap();
    let path = &scene.drive().path;
    assert!((path.length() - 1000.0).abs() < 1.0, "{}", path.length());
    let mut curves = 0;
    for p in &path.pieces {
        if let vo_synth::route::Piece::Arc { radius, angle } = *p {
            assert!(radius >= 300.0 && angle.abs() < 0.6, "{p:?}");
            curves += 1;
        }
    }
    assert!(curves >= 2, "{curves} curves");
    // Highway speed all the way (the curves are gentle enough not to slow down), town speed on
    // the streets.
    let poses = scene.poses();
    for w in poses.windows(2) {
        let v = (w[1].translation.vector - w[0].translation.vector).norm() * 10.0;
        assert!((25.0..=30.0).contains(&v), "{v} m/s");
    }
    assert!((365..=375).contains(&scene.frames()), "{}", scene.frames());
    assert_eq!(
        Route::Straight.default_max_speed(),
        vo_synth::DEFAULT_MAX_SPEED
    );
    let town = Scene::new(&small_config(Route::Straight, 20)).unwrap();
    let v = (town.pose(19).translation.vector - town.pose(18).translation.vector).norm() * 10.0;
    assert!((v - vo_synth::DEFAULT_MAX_SPEED).abs() < 1e-6, "{v}");

    // Few near features: nothing but the guard rails' posts and beams and the median's lamp
    // posts within 12 m of the camera; guard rails on both sides; hills beyond everything.
    let world = scene.world();
    assert!(world.hills.is_some());
    let (mut rails_left, mut rails_right, mut near_other) = (0, 0, Vec::new());
    for b in &world.boxes {
        for frame in (0..scene.frames()).step_by(5) {
            let (x, z) = in_camera(&scene, frame, b.centre_x, b.centre_z);
            if z.abs() > 2.0 {
                continue;
            }
            assert!(
                x.abs() > 7.0,
                "frame {frame}: {b:?} at {x:.1} m beside the camera"
            );
            if b.material == Material::GuardRail {
                if x < 0.0 {
                    rails_left += 1;
                } else {
                    rails_right += 1;
                }
            } else if x.abs() < 12.0 && b.material != Material::Pole {
                near_other.push(*b);
            }
        }
    }
    assert!(
        rails_left > 10 && rails_right > 10,
        "{rails_left} {rails_right}"
    );
    assert!(near_other.is_empty(), "{near_other:?}");

    // Cars overtake in the left lane, faster than the camera: from behind to ahead.
    let mut overtaken = 0;
    for frame in 0..scene.frames() - 10 {
        let later = frame + 10;
        for b in scene.moving_boxes(scene.time(frame)) {
            let (x, z) = in_camera(&scene, frame, b.centre_x, b.centre_z);
            if (x + 3.75).abs() > 0.1 || !(-5.0..0.0).contains(&z) {
                continue;
            }
            // The same car a second later (its id is its own).
            let same = scene
                .moving_boxes(scene.time(later))
                .into_iter()
                .find(|c| c.id == b.id)
                .unwrap();
            let (x1, z1) = in_camera(&scene, later, same.centre_x, same.centre_z);
            assert!((x1 + 3.75).abs() < 0.1 && z1 > z + 3.0, "{z} → {z1}");
            overtaken += 1;
            break;
        }
    }
    assert!(overtaken >= 5, "{overtaken} overtaking frames");
    // The first frames render and see the road, rails and hills: no empty view.
    let pair = render_frame(&Scene::new(&small_config(Route::Highway, 2)).unwrap(), 1);
    let mean = |d: &[u8]| d.iter().map(|&v| f64::from(v)).sum::<f64>() / d.len() as f64;
    assert!((60.0..200.0).contains(&mean(&pair.left.data)));
}
