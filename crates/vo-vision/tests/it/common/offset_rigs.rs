//! The rigs of the learnt-offset tests (tests/it/disparity_offset.rs) and of their measurement
//! example (examples/offset_statistics.rs): vo-synth's straight route at KITTI's rig and speed,
//! error-free or with the right principal point moved, and one odometry run on such a rig.

use std::path::Path;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::CameraPair;
use vo_metrics::{align, ape, AlignMode};
use vo_synth::{RigError, Route, SynthConfig};

/// Frames of a rig's sequence.
pub const FRAMES: usize = 20;
/// The frame whose record must carry the recovered offset.
pub const CONVERGED_BY_FRAME: usize = 10;
/// The injected disparity offsets (px), issue 23.
pub const INJECTED_PX: [f64; 3] = [0.1, 0.2, 0.3];

/// The synthesis of one rig: the straight route at KITTI's rig and speed.
pub fn rig_config(offset_px: f64) -> SynthConfig {
    SynthConfig {
        frames: Some(FRAMES),
        route: Route::Straight,
        supersampling: 2,
        rig_error: RigError {
            disparity_offset_px: offset_px,
            ..RigError::default()
        },
        ..SynthConfig::default()
    }
}

/// One run: the learnt offset each frame used, and the APE (SE(3) aligned, m).
pub struct Run {
    /// The learnt offset each frame used (px).
    pub offsets: Vec<f64>,
    /// APE RMSE after SE(3) alignment (m).
    pub ape_m: f64,
}

/// Runs `detector` on the sequence at `root`; with `known_offset_px`, the offset is configured
/// (`stereo.disparity_offset_px`) and not learnt: the ideal the learnt offset is measured
/// against.
pub fn run(
    root: &Path,
    pair: CameraPair,
    detector: DetectorKind,
    known_offset_px: Option<f64>,
) -> Run {
    let mut config = OdometryConfig::with_detector(detector);
    if let Some(offset) = known_offset_px {
        config.stereo.disparity_offset_px = offset;
        config.stereo.estimate_disparity_offset = false;
    }
    let super::Tracked { out, gt, .. } = super::track(root, pair, &config, &detector.to_string());
    let alignment = align(&out.poses_cam0, &gt, AlignMode::Se3, None).unwrap();
    let ape = ape(&gt, &alignment.apply(&out.poses_cam0)).unwrap();
    Run {
        offsets: out.records.iter().map(|r| r.disparity_offset_px).collect(),
        ape_m: ape.translation_m.rmse,
    }
}

/// The colour rig: KITTI's colour pair (camera 2 beside camera 0, 0.5323 m baseline) through
/// the Bayer colour sensor, read as gray by the reader.
pub fn colour_rig_config(offset_px: f64) -> SynthConfig {
    SynthConfig {
        pair: CameraPair::Colour,
        ..rig_config(offset_px)
    }
}
