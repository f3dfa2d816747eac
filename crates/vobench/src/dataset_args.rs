//! The dataset options the commands that read a KITTI sequence share: [`KittiArgs`] for
//! every one of them, [`DatasetArgs`] (with the stereo pair) for the stereo ones.

use std::path::PathBuf;

use vo_dataset::testdata::CARRIED_KITTI_SEQUENCE;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence};

use crate::exit::bad_input;

/// Which KITTI sequence and frames: shared by stereo and monocular commands.
#[derive(clap::Args, Debug, Clone)]
pub struct KittiArgs {
    /// KITTI odometry root (holding sequences/ and poses/, or dataset/). Default: the
    /// KITTI 06 excerpt the project carries, in the checkout around the current directory or
    /// the executable.
    #[arg(long, value_name = "ROOT")]
    pub kitti: Option<PathBuf>,
    /// Sequence number, e.g. 06.
    #[arg(long, value_name = "NN", default_value = CARRIED_KITTI_SEQUENCE)]
    pub sequence: String,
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

impl KittiArgs {
    /// `--kitti`, or the carried excerpt (an error outside a checkout).
    pub fn root(&self) -> anyhow::Result<PathBuf> {
        match &self.kitti {
            Some(root) => Ok(root.clone()),
            None => crate::workspace::carried_kitti_root(),
        }
    }

    pub fn selection(&self) -> FrameSelection {
        FrameSelection {
            first: self.first,
            last: self.last,
            step: self.step,
        }
    }
}

/// A stereo sequence: [`KittiArgs`] and the camera pair.
#[derive(clap::Args, Debug, Clone)]
pub struct DatasetArgs {
    #[command(flatten)]
    pub kitti: KittiArgs,
    /// Stereo pair: gray (cameras 0/1) or colour (cameras 2/3).
    #[arg(long, default_value = "gray")]
    pub pair: CameraPair,
}

impl DatasetArgs {
    pub fn root(&self) -> anyhow::Result<PathBuf> {
        self.kitti.root()
    }

    pub fn open(&self) -> anyhow::Result<KittiSequence> {
        KittiSequence::open(
            &self.root()?,
            &self.kitti.sequence,
            self.pair,
            self.kitti.selection(),
        )
        .map_err(bad_input)
    }
}
