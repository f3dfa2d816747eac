//! The stereo odometry on generated sequences (issue 7): the `Turn` route (120 m straight, a 90°
//! left turn of 10 m radius, 200 m straight) rendered by `vo-synth`, its exact ground truth, and
//! the project's own metrics (`vo-metrics`).
//!
//! One deliberate departure, because of how the route is generated, not to make the odometry
//! look better:
//! - 280 of the route's 302 frames: the synthetic world ends with the route, so the last ~20
//!   frames look into empty ground (PnP inliers fall from ~250 at frame 270 to 0 at frame 299 and
//!   the last one or two frames are lost with every detector). That is the generator's edge,
//!   not odometry.
//!
//! The route's arcs join the straights without a transition curve, so the yaw rate steps from 0
//! to 2.56°/frame within one frame (≈ 32 px at the image centre, beyond the 20 px window):
//! the odometry's retry in the wide window is what keeps frame 103 tracked, with the defaults.

use crate::common;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::CameraPair;
use vo_geometry::Pose;
use vo_metrics::{align, ape, rpe, AlignMode, Delta};
use vo_synth::{Route, SynthConfig};
use vo_vision::odometry::FrameRecord;
use vo_vision::runner::RunSummary;

const FRAMES: usize = 280;

/// Yaw (about the camera's y axis, degrees) from pose `a` to pose `b`: the heading change.
fn yaw_deg(a: &Pose, b: &Pose) -> f64 {
    let forward = (a.rotation.inverse() * b.rotation) * nalgebra::Vector3::z();
    forward.x.atan2(forward.z).to_degrees()
}

#[derive(Debug)]
struct Measured {
    rpe_t_mean_m: f64,
    rpe_r_mean_deg: f64,
    ape_rmse_m: f64,
    end_point_percent: f64,
    yaw_error_deg: f64,
    records: Vec<FrameRecord>,
}

fn generate(moving_objects: bool, seed: u64) -> tempfile::TempDir {
    let config = SynthConfig {
        frames: Some(FRAMES),
        seed,
        route: Route::Turn,
        moving_objects,
        ..SynthConfig::default()
    };
    let (dir, summary) = common::render(&config, &format!("moving objects {moving_objects}"));
    assert_eq!(summary.frames, FRAMES);
    dir
}

fn run(root: &std::path::Path, detector: DetectorKind, label: &str) -> Measured {
    let config = OdometryConfig::with_detector(detector);
    let common::Tracked { out, gt, seconds } = common::track(
        root,
        CameraPair::Gray,
        &config,
        &format!("{label} {detector}"),
    );
    assert_eq!(gt.len(), FRAMES);
    let est = &out.poses_cam0;

    let alignment = align(est, &gt, AlignMode::Se3, None).unwrap();
    let ape = ape(&gt, &alignment.apply(est)).unwrap();
    let rpe = rpe(&gt, est, Delta::Frames(1)).unwrap();
    let (rpe_t, rpe_r) = (rpe.translation_m.unwrap(), rpe.rotation_deg.unwrap());
    let length: f64 = gt
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum();
    let n = FRAMES - 1;
    let end = (gt[n].translation.vector - est[n].translation.vector).norm();
    let (yaw_gt, yaw_est) = (yaw_deg(&gt[0], &gt[n]), yaw_deg(&est[0], &est[n]));
    let s = RunSummary::from_records(&out.records);
    let m = Measured {
        rpe_t_mean_m: rpe_t.mean,
        rpe_r_mean_deg: rpe_r.mean,
        ape_rmse_m: ape.translation_m.rmse,
        end_point_percent: 100.0 * end / length,
        yaw_error_deg: yaw_est - yaw_gt,
        records: out.records,
    };
    eprintln!(
        "{label} {detector:>5}: RPE t mean {:.2} cm (max {:.2}), r mean {:.4}° (max {:.3}); APE rmse {:.3} m (rot rmse {:.2}°); end {:.3} m = {:.3} % of {:.1} m; yaw gt {:.2}° est {:.2}° (err {:+.3}°); kp {:.0} stereo {:.0} temporal {:.0} inliers {:.0} outliers {}; {:.1} s ({:.1} ms/frame)",
        100.0 * m.rpe_t_mean_m, 100.0 * rpe_t.max, m.rpe_r_mean_deg, rpe_r.max, m.ape_rmse_m,
        ape.rotation_deg.rmse, end, m.end_point_percent, length, yaw_gt, yaw_est, m.yaw_error_deg,
        s.mean_keypoints_left, s.mean_stereo_matches, s.mean_temporal_matches, s.mean_pnp_inliers,
        m.records.iter().map(|r| r.pnp_outliers).sum::<usize>(), seconds, s.median_frame_ms
    );
    m
}

// Bounds for the static scene. The ground truth is exact (no GPS/INS noise as on KITTI) and the
// renderer is exact to ~0.03 px, so what remains is the odometry's own error: feature
// localisation on the rendered textures (corners of flat-shaded boxes, procedural road texture),
// 8-bit quantisation and the σ = 2 sensor noise, and the triangulation error of far points at a
// 0.54 m baseline. Each bound is ~1.5–2× the worst detector's measured value (measured in release
// on 2 shared cores; the test prints them).
//
// Mean per-frame translation error (RPE Δ = 1 frame): FAST 5.1 mm, GFTT 5.1 mm
// (0.45 m/frame in the turn, up to 1.4 m/frame at 14 m/s).
const RPE_T_MEAN_M: f64 = 0.008;
// Mean per-frame rotation error: FAST 0.0086°, GFTT 0.0088°.
const RPE_R_MEAN_DEG: f64 = 0.015;
// APE RMSE after SE(3) alignment over ~300 m: FAST 0.136 m, GFTT 0.102 m.
const APE_RMSE_M: f64 = 0.25;
// End-point error over the path length: FAST 0.32 %, GFTT 0.20 % of 303.6 m
// (KITTI's bar in kitti_accuracy.rs is 1 % over 51 frames).
const END_POINT_PERCENT: f64 = 0.6;
// Heading change over the 90° turn: FAST −0.31°, GFTT −0.21° of −90°.
const YAW_ERROR_DEG: f64 = 0.5;

fn check(m: &Measured, factor: f64, what: &str) {
    let bounds = [
        ("RPE t mean (m)", m.rpe_t_mean_m, RPE_T_MEAN_M),
        ("RPE r mean (deg)", m.rpe_r_mean_deg, RPE_R_MEAN_DEG),
        ("APE rmse (m)", m.ape_rmse_m, APE_RMSE_M),
        ("end point (%)", m.end_point_percent, END_POINT_PERCENT),
        ("yaw error (deg)", m.yaw_error_deg.abs(), YAW_ERROR_DEG),
    ];
    for (name, value, bound) in bounds {
        assert!(
            value <= factor * bound,
            "{what}: {name} {value:.4} exceeds {:.4}",
            factor * bound
        );
    }
}

/// The static turn, rendered once per test binary and shared by the tests.
fn static_turn() -> &'static tempfile::TempDir {
    static DIR: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    DIR.get_or_init(|| generate(false, 0))
}

/// FAST on the static turn, run once and shared: its bounds and the moving-objects comparison.
fn static_fast() -> &'static Measured {
    static RUN: std::sync::OnceLock<Measured> = std::sync::OnceLock::new();
    RUN.get_or_init(|| run(static_turn().path(), DetectorKind::Fast, "static"))
}

/// FAST (the fastest) and GFTT on the static turn recover the exact ground truth.
#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the 280-frame turn rendered and run, 20 s (the carried KITTI frames' accuracy per detector stays in the command)"]
fn turn_route_recovers_the_ground_truth_fast() {
    check(static_fast(), 1.0, "static FAST");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): GFTT on the turn, 20 s"]
fn turn_route_recovers_the_ground_truth_gftt() {
    let m = run(static_turn().path(), DetectorKind::Gftt, "static");
    check(&m, 1.0, "static GFTT");
}

/// With cars driving ahead, oncoming and crossing, RANSAC keeps the pose: no frame lost and the
/// errors within 1.5× the static bounds (the cars take features off the static scene and some of
/// their matches survive as inliers when a car moves almost like the camera, e.g. the car ahead).
/// Same seed as the static run, so the static world is the same and only the cars differ: more
/// matches must be rejected as outliers than in the static run.
#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a second 280-frame rendering"]
fn turn_route_with_moving_objects_ransac_holds() {
    let moving_dir = generate(true, 0);
    let d = DetectorKind::Fast;
    let s = static_fast();
    let m = run(moving_dir.path(), d, "moving");
    check(&m, 1.5, &format!("moving objects {d}"));
    let fraction = |r: &[FrameRecord]| {
        let out: usize = r.iter().map(|r| r.pnp_outliers).sum();
        let all: usize = r.iter().map(|r| r.pnp_outliers + r.pnp_inliers).sum();
        out as f64 / all as f64
    };
    let (fs, fm) = (fraction(&s.records), fraction(&m.records));
    eprintln!("outlier fraction: static {fs:.4}, moving {fm:.4}");
    assert!(fm > fs, "moving {fm:.4} vs static {fs:.4}");
}
