//! The stereo odometry on vo-synth's highway route (issue 23, item 5): 1 km of motorway at
//! 27 m/s (2.7 m a frame at KITTI's 10 Hz), gentle curves of 600 m and 450 m radius, few near
//! features (guard rails, lamp posts in the median, sparse trees beyond the verges), far
//! buildings and hills, and cars overtaking in the left lane and oncoming beyond the median.
//! The bar: KITTI's segment metric t_rel (the devkit's 100–800 m segments, `vo-metrics`)
//! ≤ 1.0 % for FAST, GFTT and ORB, with the defaults and no frame lost.
//!
//! Rendering: KITTI's gray rig at full resolution (1241 × 376), 10 Hz, one sample per pixel,
//! sensor noise σ = 2, ±8 % exposure drift, moving objects on: the route's defaults, nothing
//! eased for the odometry. The sequence is rendered once per test binary and shared.
//!
//! The slow tier: a kilometre is what the segment metric needs, and rendering it is most of a
//! minute. README's test command covers the odometry on synthetic routes with the turn
//! (tests/it/synthetic.rs).

use crate::common;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::CameraPair;
use vo_metrics::RunAccuracy;
use vo_synth::{Route, SynthConfig};
use vo_vision::runner::RunSummary;

/// The bar on the highway.
const T_REL_BOUND_PERCENT: f64 = 1.0;

fn highway_config() -> SynthConfig {
    SynthConfig {
        route: Route::Highway,
        moving_objects: true,
        ..SynthConfig::default()
    }
}

fn highway() -> &'static tempfile::TempDir {
    static DIR: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    DIR.get_or_init(|| common::render(&highway_config(), "highway").0)
}

/// Runs `detector` on the highway and returns its accuracy (printed with the run's figures).
fn measure(detector: DetectorKind) -> RunAccuracy {
    let label = format!("highway {detector}");
    let run = common::track(
        highway().path(),
        CameraPair::Gray,
        &OdometryConfig::with_detector(detector),
        &label,
    );
    let acc = RunAccuracy::compute(&run.gt, &run.out.poses_cam0).unwrap();
    let s = RunSummary::from_records(&run.out.records);
    eprintln!(
        "{label:>13}: t_rel {:.3} %, r_rel {:.4} deg/100 m, APE {:.3} m, end {:.3} % of {:.0} m, per frame {:.2} cm {:.4} deg; kp {:.0} stereo {:.0} temporal {:.0} inliers {:.0}; {:.1} s",
        acc.kitti.t_rel_percent().unwrap_or(f64::NAN),
        acc.kitti.r_rel_deg_per_100m().unwrap_or(f64::NAN),
        acc.ape_se3_rmse_m,
        acc.end_point_error_percent,
        acc.gt_path_length_m,
        100.0 * acc.rpe_translation_mean_m,
        acc.rpe_rotation_mean_deg,
        s.mean_keypoints_left,
        s.mean_stereo_matches,
        s.mean_temporal_matches,
        s.mean_pnp_inliers,
        run.seconds
    );
    acc
}

fn check(detector: DetectorKind) {
    let acc = measure(detector);
    let t_rel = acc
        .kitti
        .t_rel_percent()
        .unwrap_or_else(|| panic!("{detector}: no KITTI segment fits: {:?}", acc.kitti));
    assert!(
        acc.gt_path_length_m > 900.0,
        "the route is {} m",
        acc.gt_path_length_m
    );
    assert!(
        t_rel <= T_REL_BOUND_PERCENT,
        "{detector}: t_rel {t_rel:.3} % exceeds {T_REL_BOUND_PERCENT} % ({:?})",
        acc.kitti
    );
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a 371-frame, 1 km route"]
fn highway_t_rel_within_one_percent_fast() {
    check(DetectorKind::Fast);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a 371-frame, 1 km route"]
fn highway_t_rel_within_one_percent_gftt() {
    check(DetectorKind::Gftt);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a 371-frame, 1 km route"]
fn highway_t_rel_within_one_percent_orb() {
    check(DetectorKind::Orb);
}

/// BRISK is held to the same bar in the slow tier (about a minute more). KAZE is not: it
/// measured t_rel 0.98 % here (docs/odometry.md, The highway), too near the bar to hold it,
/// and the issue asks the bar of FAST, GFTT and ORB only.
#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): beyond the issue's three detectors"]
fn highway_t_rel_within_one_percent_brisk() {
    check(DetectorKind::Brisk);
}

/// The sliding window on the highway (issue 34), moving objects on: every frame goes through
/// it without a fallback; FAST's drift stays the front-end's and GFTT's falls. Measured here:
/// FAST t_rel 0.349 % → 0.351 %, GFTT 0.364 % → 0.306 % (docs/odometry.md, The sliding
/// window). The bounds fail a window that drifts, diverges, or lets GFTT's gain go.
#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a 371-frame, 1 km route, four times"]
fn the_window_keeps_fasts_drift_and_lowers_gftts_on_the_highway() {
    for (detector, max_ratio) in [(DetectorKind::Fast, 1.05), (DetectorKind::Gftt, 0.92)] {
        let front_end = measure(detector);
        let label = format!("highway {detector}+window");
        let config = OdometryConfig {
            backend: vo_config::Backend::Window(Default::default()),
            ..OdometryConfig::with_detector(detector)
        };
        let run = common::track(highway().path(), CameraPair::Gray, &config, &label);
        let window = RunAccuracy::compute(&run.gt, &run.out.poses_cam0).unwrap();
        let steps: Vec<_> = run
            .out
            .records
            .iter()
            .filter_map(|r| r.window.as_ref())
            .collect();
        assert_eq!(
            steps.len(),
            run.out.records.len(),
            "every frame has its window record"
        );
        let fallbacks = steps.iter().filter(|w| w.fallback.is_some()).count();
        let rejected: usize = steps.iter().map(|w| w.rejected_tracks).sum();
        let t_rel = |a: &RunAccuracy| a.kitti.t_rel_percent().unwrap_or(f64::NAN);
        eprintln!(
            "{label}: t_rel {:.3} %, r_rel {:.4} deg/100 m, end {:.3} %, APE {:.3} m; \
             {fallbacks} fallbacks, {rejected} tracks taken out",
            t_rel(&window),
            window.kitti.r_rel_deg_per_100m().unwrap_or(f64::NAN),
            window.end_point_error_percent,
            window.ape_se3_rmse_m,
        );
        assert_eq!(fallbacks, 0, "{label}");
        assert!(
            t_rel(&window) <= T_REL_BOUND_PERCENT,
            "{label}: t_rel {:.3} %",
            t_rel(&window)
        );
        assert!(
            t_rel(&window) < max_ratio * t_rel(&front_end),
            "{label}: t_rel {:.3} % with the window, {:.3} % without",
            t_rel(&window),
            t_rel(&front_end)
        );
    }
}
