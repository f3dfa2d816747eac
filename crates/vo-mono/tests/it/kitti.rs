//! The monocular pipeline on real KITTI frames: the carried 11-frame excerpt (always) and the
//! 51-frame excerpt in `../shared/data/kitti` (the bar; skipped with a note if absent).

use vo_config::MonoConfig;
use vo_dataset::testdata::{carried_kitti_root, shared_data_dir, CARRIED_KITTI_SEQUENCE};
use vo_dataset::{FrameSelection, LeftCamera};
use vo_metrics::{align, ape, rpe, AlignMode, Delta};
use vo_mono::{run_mono, MonoSequence, MonoSummary};

struct Figures {
    ape_sim3_m: f64,
    ape_se3_m: f64,
    rot_deg: f64,
    ms: f64,
    bootstraps: usize,
    lost: usize,
}

fn measure(root: &std::path::Path, interval: usize, gt_scale: bool) -> Figures {
    let seq = MonoSequence::kitti(
        root,
        CARRIED_KITTI_SEQUENCE,
        LeftCamera::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let mut config = MonoConfig::default();
    config.candidates.detection_interval = interval;
    vo_vision::set_threads(1).unwrap();
    let out = run_mono(&seq, &config, gt_scale, |_, _| {}).unwrap();
    let gt = seq.ground_truth().unwrap();
    assert_eq!(out.poses.len(), gt.len(), "every frame gets a pose");
    let a = align(&out.poses, gt, AlignMode::Sim3, None).unwrap();
    let ape_sim3_m = ape(gt, &a.apply(&out.poses)).unwrap().translation_m.rmse;
    let a = align(&out.poses, gt, AlignMode::Se3, None).unwrap();
    let ape_se3_m = ape(gt, &a.apply(&out.poses)).unwrap().translation_m.rmse;
    let rot_deg = rpe(gt, &out.poses, Delta::Frames(1))
        .unwrap()
        .rotation_deg
        .map_or(f64::NAN, |s| s.mean);
    let s = MonoSummary::new(&out, &config, gt_scale);
    Figures {
        ape_sim3_m,
        ape_se3_m,
        rot_deg,
        ms: s.mean_frame_ms,
        bootstraps: out.bootstraps,
        lost: s.lost_frames,
    }
}

#[test]
fn carried_excerpt_bootstraps_and_tracks() {
    let f = measure(&carried_kitti_root(), 1, false);
    println!(
        "carried 06 0-10: APE Sim(3) {:.3} m, rot {:.4} deg/frame, {:.0} ms/frame, {} bootstraps",
        f.ape_sim3_m, f.rot_deg, f.ms, f.bootstraps
    );
    assert_eq!(f.bootstraps, 1);
    assert_eq!(f.lost, 0);
    assert!(f.ape_sim3_m < 0.05, "APE Sim(3) {} m", f.ape_sim3_m);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): 51 shared frames"]
fn shared_kitti_bar_and_detection_intervals() {
    let Some(shared) = shared_data_dir()
        .map(|d| d.join("kitti"))
        .filter(|d| d.is_dir())
    else {
        eprintln!("NOTE: ../shared/data/kitti absent; the 51-frame bar was not checked");
        return;
    };
    for gt_scale in [false, true] {
        for interval in [1, 3, 5] {
            let f = measure(&shared, interval, gt_scale);
            println!(
                "shared 06 0-50, interval {interval}, gt_scale {gt_scale}: APE Sim(3) {:.3} m, APE SE(3) {:.3} m, rot {:.4} deg/frame, {:.0} ms/frame, {} bootstraps, {} lost",
                f.ape_sim3_m, f.ape_se3_m, f.rot_deg, f.ms, f.bootstraps, f.lost
            );
            if interval == 1 {
                assert_eq!(f.bootstraps, 1, "no re-bootstrap");
                assert!(f.ape_sim3_m <= 0.3, "APE Sim(3) {} m", f.ape_sim3_m);
            }
        }
    }
}

#[test]
fn forced_losses_rebootstrap_and_every_frame_gets_a_pose() {
    // An impossible landmark threshold: every tracked frame is lost and bootstraps again.
    let seq = MonoSequence::kitti(
        &carried_kitti_root(),
        CARRIED_KITTI_SEQUENCE,
        LeftCamera::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let mut config = MonoConfig::default();
    config.recovery.min_landmarks = 1_000_000;
    config.bootstrap.baseline_frames = Some(2);
    let out = run_mono(&seq, &config, false, |_, _| {}).unwrap();
    assert_eq!(out.poses.len(), seq.len());
    assert!(out
        .poses
        .iter()
        .all(|p| p.translation.vector.iter().all(|v| v.is_finite())));
    assert!(out.bootstraps >= 2, "{} bootstraps", out.bootstraps);
    assert!(out.records.iter().any(|r| r.status.is_lost()));
    // The re-bootstrap keeps the scale of the last motion: the path keeps moving forward.
    let z: Vec<f64> = out.poses.iter().map(|p| p.translation.vector.z).collect();
    assert!(z.last().unwrap() > &z[2], "{z:?}");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a standing start on the excerpt, 7 s (the excerpt's bootstrap and forced losses stay in the command)"]
fn a_standing_start_waits_for_parallax() {
    // The carried frames with frame 0 repeated three times in front: the car stands still.
    let src = carried_kitti_root()
        .join("sequences")
        .join(CARRIED_KITTI_SEQUENCE);
    let dir = tempfile::tempdir().unwrap();
    let dst = dir.path().join("sequences/06");
    // The left camera alone: a monocular run does not read image_1.
    for cam in ["image_0"] {
        std::fs::create_dir_all(dst.join(cam)).unwrap();
        let sources = [0, 0, 0].into_iter().chain(0..11);
        for (i, s) in sources.enumerate() {
            std::fs::copy(
                src.join(format!("{cam}/{s:06}.png")),
                dst.join(format!("{cam}/{i:06}.png")),
            )
            .unwrap();
        }
    }
    std::fs::copy(src.join("calib.txt"), dst.join("calib.txt")).unwrap();
    let seq = MonoSequence::kitti(
        dir.path(),
        "06",
        LeftCamera::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let mut config = MonoConfig::default();
    // The pair (0, 2) is two copies of one image: no parallax, so the bootstrap must wait.
    config.bootstrap.baseline_frames = Some(2);
    let out = run_mono(&seq, &config, false, |_, _| {}).unwrap();
    assert_eq!(out.poses.len(), 14);
    assert_eq!(out.bootstraps, 1);
    let done = out
        .records
        .iter()
        .position(|r| matches!(&r.status, vo_mono::MonoStatus::Bootstrap { stage, .. } if stage == "done"))
        .unwrap();
    assert!(done >= 4, "bootstrapped at {done} without parallax");
    assert!(out.records.iter().all(|r| !r.status.is_lost()));
    // The path moves forward after the wait.
    assert!(out.poses[13].translation.vector.z > out.poses[done].translation.vector.z);
}

#[test]
fn a_hole_and_a_frame_of_another_size_are_lost_frames_not_a_failed_run() {
    let dir = tempfile::tempdir().unwrap();
    vo_dataset::testdata::copy_left_only(dir.path()).unwrap();
    let images = dir.path().join("sequences/06/image_0");
    std::fs::remove_file(images.join("000008.png")).unwrap();
    vo_dataset::save_gray_png(
        &images.join("000009.png"),
        &vo_dataset::GrayImage::filled(620, 185, 90),
    )
    .unwrap();
    let seq = MonoSequence::kitti(
        dir.path(),
        "06",
        LeftCamera::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let mut config = MonoConfig::default();
    config.candidates.detection_interval = 3;
    vo_vision::set_threads(1).unwrap();
    let out = run_mono(&seq, &config, false, |_, _| {}).unwrap();
    assert_eq!(out.poses.len(), 11, "every frame gets a pose");
    for (frame, what) in [(8, "image missing"), (9, "frame is (620, 185)")] {
        match &out.records[frame].status {
            vo_mono::MonoStatus::Lost { reason, .. } => assert!(
                reason.contains(&format!("{frame:06}.png")) && reason.contains(what),
                "frame {frame}: {reason}"
            ),
            other => panic!("frame {frame}: {other:?}"),
        }
    }
    assert!(!out.records[10].status.is_lost(), "tracking goes on");
}
