//! Scaffolding of the tests on vo-synth sequences: render a configuration into a temporary
//! KITTI root, and run the odometry on it insisting that no frame is lost.

// The offset_statistics example includes this module too and uses only part of it.
#![allow(dead_code)]

pub mod offset_rigs;

use std::path::Path;
use std::time::Instant;

use vo_config::OdometryConfig;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_geometry::Pose;
use vo_synth::{write_sequence, SynthConfig, SynthSummary};
use vo_vision::runner::{run_sequence, RunOutput};
use vo_vision::{FrameRecord, StageTimings};

/// Renders `config` as sequence 00 of a temporary KITTI root (printing how long it took).
pub fn render(config: &SynthConfig, label: &str) -> (tempfile::TempDir, SynthSummary) {
    let dir = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let summary = write_sequence(config, dir.path(), "00").unwrap();
    eprintln!(
        "{label}: rendered {} frames, {:.1} m of route {} in {:.1} s",
        summary.frames,
        summary.route_length_m,
        config.route,
        t.elapsed().as_secs_f64()
    );
    (dir, summary)
}

/// One odometry run on a rendered sequence, with its ground truth.
pub struct Tracked {
    pub out: RunOutput,
    pub gt: Vec<Pose>,
    pub seconds: f64,
}

/// Runs the odometry on sequence 00 under `root` and asserts that every frame was tracked.
pub fn track(root: &Path, pair: CameraPair, config: &OdometryConfig, label: &str) -> Tracked {
    let seq = KittiSequence::open(root, "00", pair, FrameSelection::default()).unwrap();
    let gt = seq.ground_truth().unwrap().to_vec();
    let t = Instant::now();
    let out = run_sequence(&seq, config, |_, _| {}).unwrap();
    let seconds = t.elapsed().as_secs_f64();
    assert_eq!(out.poses_cam0.len(), gt.len(), "{label}");
    let lost: Vec<_> = out
        .records
        .iter()
        .filter(|r| r.status.is_lost())
        .map(|r| (r.frame, r.status.clone()))
        .collect();
    assert!(lost.is_empty(), "{label}: lost frames {lost:?}");
    Tracked { out, gt, seconds }
}

/// Records without their timings (which differ from run to run), for comparing two runs.
pub fn without_timings(records: &[FrameRecord]) -> Vec<FrameRecord> {
    records
        .iter()
        .map(|r| FrameRecord {
            timings: StageTimings::default(),
            ..r.clone()
        })
        .collect()
}
