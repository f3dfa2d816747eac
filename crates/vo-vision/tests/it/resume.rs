//! A run continued from a checkpoint (serialised to JSON and read back, as `vobench run
//! --resume` does) gives the same poses and records, timings aside, as an uninterrupted run.

use crate::common;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{save_gray_png, CameraPair, FrameSelection, GrayImage, KittiSequence};
use vo_vision::runner::{run_sequence, run_sequence_checkpointed, RunCheckpoint, RunOutput};

fn assert_same_run(a: &RunOutput, b: &RunOutput, what: &str) {
    assert_eq!(a.poses_cam0, b.poses_cam0, "{what}: poses differ");
    assert_eq!(
        common::without_timings(&a.records),
        common::without_timings(&b.records),
        "{what}: records differ"
    );
}

fn resumed_from_every_checkpoint(seq: &KittiSequence, config: &OdometryConfig, every: usize) {
    let full = run_sequence(seq, config, |_, _| {}).unwrap();
    let mut checkpoints = Vec::new();
    let again = run_sequence_checkpointed(
        seq,
        config,
        None,
        every,
        |_, _| {},
        |c| {
            checkpoints.push(serde_json::to_string(c).unwrap());
            Ok(())
        },
    )
    .unwrap();
    assert_same_run(&full, &again, "with checkpoints");
    assert_eq!(checkpoints.len(), (seq_len(seq) - 1) / every);
    for json in checkpoints {
        let checkpoint: RunCheckpoint = serde_json::from_str(&json).unwrap();
        let at = checkpoint.next_index;
        let resumed =
            run_sequence_checkpointed(seq, config, Some(checkpoint), 0, |_, _| {}, |_| Ok(()))
                .unwrap();
        assert_same_run(&full, &resumed, &format!("resumed at frame index {at}"));
    }
}

/// The carried KITTI 06 frames, all of them.
fn carried_frames() -> KittiSequence {
    KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap()
}

fn seq_len(seq: &KittiSequence) -> usize {
    vo_dataset::StereoDataset::len(seq)
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): resumes at every frame of the excerpt, 10 s (the resume after lost frames stays in the command)"]
fn resumed_runs_equal_the_uninterrupted_run() {
    let seq = carried_frames();
    // FAST+ORB (binary descriptors) on all frames, SIFT (float descriptors) on a few.
    resumed_from_every_checkpoint(&seq, &OdometryConfig::with_detector(DetectorKind::Fast), 3);
    let few = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection {
            first: 0,
            last: Some(5),
            step: 1,
        },
    )
    .unwrap();
    resumed_from_every_checkpoint(&few, &OdometryConfig::with_detector(DetectorKind::Sift), 2);
}

#[test]
fn resumed_after_lost_frames_equals_the_uninterrupted_run() {
    // A checkpoint right after a black frame holds an older reference and a stale prior.
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("kitti");
    vo_dataset::testdata::copy_tree(&carried_kitti_root(), &root).unwrap();
    for side in ["image_0", "image_1"] {
        let path = root.join("sequences/06").join(side).join("000004.png");
        save_gray_png(&path, &GrayImage::filled(1226, 370, 0)).unwrap();
    }
    std::fs::remove_file(root.join("sequences/06/image_0/000007.png")).unwrap();
    let seq =
        KittiSequence::open(&root, "06", CameraPair::Gray, FrameSelection::default()).unwrap();
    resumed_from_every_checkpoint(&seq, &OdometryConfig::with_detector(DetectorKind::Orb), 1);
    // The sliding window and its tracks are in the checkpoint too.
    let windowed = OdometryConfig {
        backend: vo_config::Backend::Window(Default::default()),
        ..OdometryConfig::with_detector(DetectorKind::Orb)
    };
    resumed_from_every_checkpoint(&seq, &windowed, 2);
}

#[test]
fn a_checkpoint_of_another_run_is_refused() {
    let seq = carried_frames();
    let config = OdometryConfig::with_detector(DetectorKind::Fast);
    let mut first = None;
    run_sequence_checkpointed(
        &seq,
        &config,
        None,
        4,
        |_, _| {},
        |c| {
            first.get_or_insert_with(|| c.clone());
            Ok(())
        },
    )
    .unwrap();
    let checkpoint = first.unwrap();
    let other = OdometryConfig::with_detector(DetectorKind::Orb);
    let err = run_sequence_checkpointed(
        &seq,
        &other,
        Some(checkpoint.clone()),
        0,
        |_, _| {},
        |_| Ok(()),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("another configuration"), "{err}");
    let shorter = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection {
            first: 0,
            last: Some(8),
            step: 1,
        },
    )
    .unwrap();
    let err = run_sequence_checkpointed(
        &shorter,
        &config,
        Some(checkpoint),
        0,
        |_, _| {},
        |_| Ok(()),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("11 frames") && err.contains("9 frames"),
        "{err}"
    );
}

#[test]
fn runs_sharing_their_extractions_equal_the_runs_alone() {
    use std::sync::Arc;
    use vo_vision::odometry::{ExtractionCache, SharedExtraction};
    use vo_vision::runner::run_sequence_shared;

    let seq = carried_frames();
    let frames = seq_len(&seq) as u64;
    // Two trials (RANSAC seeds) of FAST, on two threads: the second trial's frames are all
    // read from the first's extraction, and their first temporal search then runs after it,
    // not beside stereo matching.
    let mut first = OdometryConfig::with_detector(DetectorKind::Fast);
    first.parallel_extraction = true;
    let mut second = first.clone();
    second.pnp.seed = vo_config::trial_seed(first.pnp.seed, 1);
    let shared = SharedExtraction {
        cache: Arc::new(ExtractionCache::new(256 << 20)),
        source: "carried 06".into(),
    };
    let run_shared = |config: &OdometryConfig| {
        run_sequence_shared(&seq, config, None, 0, Some(&shared), |_| Ok(())).unwrap()
    };
    let first_shared = run_shared(&first);
    let second_shared = run_shared(&second);
    let stats = shared.cache.stats();
    assert_eq!((stats.hits, stats.misses), (frames, frames), "{stats:?}");
    assert!(second_shared
        .records
        .iter()
        .all(|r| r.timings.extraction_shared
            && r.timings.total_ms >= r.timings.detect_ms + r.timings.stereo_match_ms));
    assert!(first_shared
        .records
        .iter()
        .all(|r| !r.timings.extraction_shared));
    for (config, shared_run, what) in [
        (&first, &first_shared, "the trial that extracted"),
        (&second, &second_shared, "the trial that read"),
    ] {
        let alone = run_sequence(&seq, config, |_, _| {}).unwrap();
        assert_same_run(&alone, shared_run, what);
    }
    assert_ne!(
        first_shared.poses_cam0, second_shared.poses_cam0,
        "the seeds should move the estimate a little"
    );
    // Another detector shares nothing with FAST's entries.
    run_shared(&OdometryConfig::with_detector(DetectorKind::Orb));
    assert_eq!(shared.cache.stats().misses, 2 * frames);
}
