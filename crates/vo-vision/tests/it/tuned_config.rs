//! The tuned values in `OdometryConfig` (`temporal.retry_radius_factor`,
//! `temporal.weak_tracking_fraction`, `pnp.max_translation_per_frame_m`, `refinement.*`,
//! `klt.*`, `stereo.offset_learning.*`) reach the odometry: on the carried KITTI 06 excerpt, their defaults give the default
//! run and a changed value changes what it should.

use crate::common;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence};
use vo_vision::runner::{run_sequence, RunOutput};
use vo_vision::{FrameStatus, LossCause};

fn carried() -> KittiSequence {
    KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap()
}

fn run(seq: &KittiSequence, config: &OdometryConfig) -> RunOutput {
    run_sequence(seq, config, |_, _| {}).unwrap()
}

fn same(a: &RunOutput, b: &RunOutput) -> bool {
    a.poses_cam0 == b.poses_cam0
        && common::without_timings(&a.records) == common::without_timings(&b.records)
}

fn fast() -> OdometryConfig {
    OdometryConfig::with_detector(DetectorKind::Fast)
}

#[test]
fn the_defaults_written_out_are_the_default_run() {
    let seq = carried();
    let default = run(&seq, &fast());
    let explicit: OdometryConfig = vo_config::from_json_str(
        r#"{"detector": "fast",
            "temporal": {"retry_radius_factor": 3.0, "weak_tracking_fraction": 0.1},
            "pnp": {"max_translation_per_frame_m": 10.0},
            "refinement": {"huber_threshold_px": 1.0, "max_iterations": 10,
                           "reselection_iterations": 2, "reselection_threshold_px": 2.0,
                           "converged_step": 1e-5},
            "stereo": {"offset_learning": {"prior_sigma_px": 0.2, "frame_sigma_px": 0.5,
                                           "held_sigma_px": 1e-4, "forgetting": 0.99,
                                           "warmup_frames": 10}},
            "klt": {"max_correction_px": 2.0, "max_iterations": 20, "converged_px": 0.01}}"#,
        "c.json",
    )
    .unwrap();
    assert_eq!(explicit, fast());
    assert!(same(&run(&seq, &explicit), &default));
    assert!(default
        .records
        .iter()
        .skip(1)
        .all(|r| r.status == FrameStatus::Ok));
}

/// A 2 px window about the prior leaves the motions weakly supported, so they are retried.
/// With a factor of 1 the retry searches the same window and finds what the first search
/// found: the run is the one that retries nothing (weak fraction 0: no frame fails here).
/// With a factor of 10 (20 px, the default window) the retries find better-supported motions.
#[test]
fn a_retry_factor_of_one_makes_the_retry_no_wider() {
    let seq = carried();
    let narrow = |fraction: f64, factor: f64| {
        let mut c = fast();
        c.temporal.search_radius_px = 2.0;
        c.temporal.weak_tracking_fraction = fraction;
        c.temporal.retry_radius_factor = factor;
        run(&seq, &c)
    };
    let inliers = |o: &RunOutput| o.records.iter().map(|r| r.pnp_inliers).sum::<usize>();
    let no_retry = narrow(0.0, 1.0);
    assert!(no_retry.records.iter().skip(1).all(|r| !r.status.is_lost()));
    let same_window = narrow(1.0, 1.0);
    assert!(same(&same_window, &no_retry));
    let wider = narrow(1.0, 10.0);
    assert!(
        inliers(&wider) > inliers(&same_window),
        "the wider retry found no better motion: {} vs {} inliers",
        inliers(&wider),
        inliers(&same_window)
    );
}

#[test]
fn fewer_iterations_change_the_refined_pose() {
    let seq = carried();
    let default = run(&seq, &fast());
    let mut one = fast();
    one.refinement.max_iterations = 1;
    let one = run(&seq, &one);
    assert_ne!(
        one.poses_cam0, default.poses_cam0,
        "refinement.max_iterations"
    );
    // The records count the same features: only the final adjustment changed.
    assert_eq!(
        one.records
            .iter()
            .map(|r| r.pnp_inliers)
            .collect::<Vec<_>>(),
        default
            .records
            .iter()
            .map(|r| r.pnp_inliers)
            .collect::<Vec<_>>()
    );

    let mut huber = fast();
    huber.refinement.huber_threshold_px = 0.25;
    assert_ne!(
        run(&seq, &huber).poses_cam0,
        default.poses_cam0,
        "refinement.huber_threshold_px"
    );

    let mut klt = fast();
    klt.klt.max_iterations = 1;
    assert!(!same(&run(&seq, &klt), &default), "klt.max_iterations");

    let mut correction = fast();
    correction.klt.max_correction_px = 0.05;
    let correction = run(&seq, &correction);
    let matches = |o: &RunOutput| o.records.iter().map(|r| r.temporal_matches).sum::<usize>();
    assert!(
        matches(&correction) < matches(&default),
        "klt.max_correction_px: {} vs {}",
        matches(&correction),
        matches(&default)
    );
}

#[test]
fn a_tiny_translation_bound_declares_every_motion_implausible() {
    let seq = carried();
    let mut config = fast();
    config.pnp.max_translation_per_frame_m = 1e-3;
    let out = run(&seq, &config);
    for r in out.records.iter().skip(1) {
        assert!(
            matches!(
                &r.status,
                FrameStatus::Lost {
                    cause: LossCause::ImplausibleMotion,
                    ..
                }
            ),
            "frame {}: {:?}",
            r.frame,
            r.status
        );
    }
}

/// One change to the default configuration.
type Change = fn(&mut OdometryConfig);

/// The learnt offset's keys: a tight prior keeps it at the configured zero, and every other
/// key moves the poses it gives; a convergence bound of 1 stops each adjustment after its
/// first step.
#[test]
fn offset_learning_and_convergence_keys_change_the_run() {
    let seq = carried();
    let default = run(&seq, &fast());
    let offsets =
        |o: &RunOutput| -> Vec<f64> { o.records.iter().map(|r| r.disparity_offset_px).collect() };
    let largest = |o: &RunOutput| offsets(o).iter().fold(0.0_f64, |m, d| m.max(d.abs()));
    assert!(
        largest(&default) > 0.01,
        "the default run learns no offset: {:?}",
        offsets(&default)
    );

    let mut tight = fast();
    tight.stereo.offset_learning.prior_sigma_px = 1e-4;
    let tight = run(&seq, &tight);
    assert!(
        largest(&tight) < 1e-3,
        "stereo.offset_learning.prior_sigma_px: {:?}",
        offsets(&tight)
    );

    let variants: [(&str, Change); 4] = [
        ("frame_sigma_px", |c| {
            c.stereo.offset_learning.frame_sigma_px = 0.01
        }),
        ("forgetting", |c| c.stereo.offset_learning.forgetting = 0.0),
        ("warmup_frames", |c| {
            c.stereo.offset_learning.warmup_frames = 0
        }),
        ("refinement.converged_step", |c| {
            c.refinement.converged_step = 1.0
        }),
    ];
    for (key, change) in variants {
        let mut config = fast();
        change(&mut config);
        let changed = run(&seq, &config);
        assert_ne!(changed.poses_cam0, default.poses_cam0, "{key}");
    }

    // The held σ applies after the warm-up, which the carried 11 frames end only when it is
    // shorter than the default 10.
    let short_warmup = |held_sigma_px: f64| {
        let mut c = fast();
        c.stereo.offset_learning.warmup_frames = 2;
        c.stereo.offset_learning.held_sigma_px = held_sigma_px;
        run(&seq, &c).poses_cam0
    };
    assert_ne!(short_warmup(1.0), short_warmup(1e-4), "held_sigma_px");
}
