//! The dataset options every command that reads a sequence shares.

use std::path::PathBuf;

use vo_dataset::testdata::{carried_kitti_root, CARRIED_KITTI_SEQUENCE};
use vo_dataset::{CameraPair, FrameSelection, KittiSequence};

use crate::exit::bad_input;

#[derive(clap::Args, Debug, Clone)]
pub struct DatasetArgs {
    /// KITTI odometry root (holding sequences/ and poses/, or dataset/). Default: the
    /// KITTI 06 excerpt the project carries.
    #[arg(long, value_name = "ROOT")]
    pub kitti: Option<PathBuf>,
    /// Sequence number, e.g. 06.
    #[arg(long, value_name = "NN", default_value = CARRIED_KITTI_SEQUENCE)]
    pub sequence: String,
    /// Stereo pair: gray (cameras 0/1) or colour (cameras 2/3).
    #[arg(long, default_value = "gray")]
    pub pair: CameraPair,
    /// First frame number.
    #[arg(long, default_value_t = 0)]
    pub first: usize,
    /// Last frame number (inclusive). Default: the sequence's last frame.
    #[arg(long)]
    pub last: Option<usize>,
    /// Use every STEP-th frame.
    #[arg(long, default_value_t = 1)]
    pub step: usize,
}

impl DatasetArgs {
    pub fn root(&self) -> PathBuf {
        self.kitti.clone().unwrap_or_else(carried_kitti_root)
    }

    pub fn open(&self) -> anyhow::Result<KittiSequence> {
        let selection = FrameSelection {
            first: self.first,
            last: self.last,
            step: self.step,
        };
        KittiSequence::open(&self.root(), &self.sequence, self.pair, selection).map_err(bad_input)
    }
}
