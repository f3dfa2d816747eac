//! A cluster task killed in the middle of a long VO job continues it from its checkpoint.

use std::path::Path;

use vo_config::{BenchConfig, DetectorKind, DetectorParams, OdometryConfig};
use vo_dataset::{CameraPair, FrameSelection, KittiSequence};
use vo_harness::measure::VoMeasurement;
use vo_harness::shard::ShardSpec;
use vo_harness::sweep::{plan_config, run_sweep, Record, SweepOptions};

/// VO only: FAST over the carried frames 0–10.
fn config() -> BenchConfig {
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let text = serde_json::json!({
        "name": "checkpoint-test",
        "datasets": [{ "name": "kitti", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 10 }],
        "detectors": [{ "detector": "fast" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"] },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
    })
    .to_string();
    vo_config::from_json_str(&text, "checkpoint-test").unwrap()
}

fn options(out: &Path) -> SweepOptions {
    SweepOptions {
        jobs: 1,
        out_dir: Some(out.to_path_buf()),
        shard: Some(ShardSpec::new(0, 1).unwrap()),
        checkpoint_every: 4,
        ..SweepOptions::default()
    }
}

fn vo_measurement(out: &Path, id: &str) -> VoMeasurement {
    let text = std::fs::read_to_string(out.join("jobs").join(format!("{id}.json"))).unwrap();
    match serde_json::from_str::<Record>(&text).unwrap() {
        Record::Vo { measurement, .. } => measurement,
        r => panic!("not a VO record: {r:?}"),
    }
}

/// What a resumed run must reproduce: everything but the timings.
fn non_timing(m: &VoMeasurement) -> serde_json::Value {
    serde_json::json!({
        "frames": m.frames, "lost": m.lost_frames, "keypoints": m.mean_keypoints_left,
        "matches": m.mean_stereo_matches, "inliers": m.mean_pnp_inliers,
        "accuracy": m.accuracy, "series": m.series,
    })
}

/// The checkpoint the sweep's VO job writes after `frames` frames, made by running the same
/// odometry and stopping there, as a kill would.
fn checkpoint_after(frames: usize) -> vo_vision::runner::RunCheckpoint {
    let seq = KittiSequence::open(
        &vo_dataset::testdata::carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection {
            first: 0,
            last: Some(10),
            step: 1,
        },
    )
    .unwrap();
    let odo = OdometryConfig {
        detector: DetectorKind::Fast,
        descriptor: Some(DetectorKind::Fast.default_descriptor()),
        detector_params: DetectorParams::default(),
        ..OdometryConfig::default()
    };
    let mut kept = None;
    let stopped = vo_vision::runner::run_sequence_checkpointed(
        &seq,
        &odo,
        None,
        frames,
        |_, _| {},
        |c| {
            kept = Some(c.clone());
            Err(vo_vision::VisionError::CheckpointWrite {
                path: "killed".into(),
                source: "the test stops the run here".into(),
            })
        },
    );
    assert!(stopped.is_err(), "the run stops at its first checkpoint");
    let c = kept.unwrap();
    assert_eq!(c.next_index, frames);
    c
}

#[test]
fn a_vo_job_continues_from_its_checkpoint_and_ends_as_the_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let config = config();
    let plan = plan_config(&config, tmp.path(), None, None, false).unwrap();
    assert_eq!(plan.jobs.len(), 1);
    let id = &plan.jobs[0].id;

    let whole = tmp.path().join("whole");
    run_sweep(&config, tmp.path(), &options(&whole)).unwrap();
    let uninterrupted = vo_measurement(&whole, id);
    assert_eq!(uninterrupted.frames, 11);
    assert!(
        !whole
            .join("checkpoints")
            .join(format!("{id}.json"))
            .exists(),
        "removed once the record is written"
    );

    // Killed after 4 frames: the rerun continues from the checkpoint to the same result.
    let resumed = tmp.path().join("resumed");
    std::fs::create_dir_all(resumed.join("checkpoints")).unwrap();
    let checkpoint = checkpoint_after(4);
    let path = resumed.join("checkpoints").join(format!("{id}.json"));
    std::fs::write(&path, serde_json::to_vec(&checkpoint).unwrap()).unwrap();
    run_sweep(&config, tmp.path(), &options(&resumed)).unwrap();
    assert_eq!(
        non_timing(&vo_measurement(&resumed, id)),
        non_timing(&uninterrupted)
    );
    assert!(!path.exists());

    // It did continue rather than start over: frames 0–3 of a tampered checkpoint show.
    let tampered_dir = tmp.path().join("tampered");
    std::fs::create_dir_all(tampered_dir.join("checkpoints")).unwrap();
    let mut tampered = checkpoint_after(4);
    for r in &mut tampered.records {
        r.keypoints_left = 100_000;
    }
    std::fs::write(
        tampered_dir.join("checkpoints").join(format!("{id}.json")),
        serde_json::to_vec(&tampered).unwrap(),
    )
    .unwrap();
    run_sweep(&config, tmp.path(), &options(&tampered_dir)).unwrap();
    let m = vo_measurement(&tampered_dir, id);
    assert_eq!(m.frames, 11);
    assert!(
        m.mean_keypoints_left > uninterrupted.mean_keypoints_left + 10_000.0,
        "{} vs {}",
        m.mean_keypoints_left,
        uninterrupted.mean_keypoints_left
    );

    // A checkpoint of another run is ignored: the job starts over.
    let other_dir = tmp.path().join("other");
    std::fs::create_dir_all(other_dir.join("checkpoints")).unwrap();
    let mut other = checkpoint_after(4);
    other.dataset = "another sequence".into();
    std::fs::write(
        other_dir.join("checkpoints").join(format!("{id}.json")),
        serde_json::to_vec(&other).unwrap(),
    )
    .unwrap();
    run_sweep(&config, tmp.path(), &options(&other_dir)).unwrap();
    assert_eq!(
        non_timing(&vo_measurement(&other_dir, id)),
        non_timing(&uninterrupted)
    );
}
