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

/// A raw (unrectified) stereo rig instead of KITTI: an EuRoC/ASL sequence, or a Kalibr
/// calibration with two image folders. Either is rectified once per sequence.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RawRigArgs {
    /// EuRoC/ASL sequence: the `mav0/` folder or the folder holding it (raw images, rectified
    /// here; ground truth from state_groundtruth_estimate0 or vicon0).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["kitti", "camchain"])]
    pub euroc: Option<PathBuf>,
    /// Kalibr camchain.yaml (cam0, cam1 with T_cn_cnm1) of a raw rig; needs --left and --right.
    #[arg(long, value_name = "YAML", requires_all = ["left", "right"], conflicts_with = "kitti")]
    pub camchain: Option<PathBuf>,
    /// Left (cam0) image folder of a Kalibr rig (*.png, named by nanosecond timestamps or
    /// paired with --right by sorted name).
    #[arg(long, value_name = "DIR", requires = "camchain")]
    pub left: Option<PathBuf>,
    /// Right (cam1) image folder of a Kalibr rig.
    #[arg(long, value_name = "DIR", requires = "camchain")]
    pub right: Option<PathBuf>,
    /// Times of a Kalibr rig's pairs: one per line in seconds, in sorted-name order.
    #[arg(long, value_name = "FILE", requires = "camchain")]
    pub times: Option<PathBuf>,
    /// Ground truth of a Kalibr rig: camera-0 poses as TUM (t tx ty tz qx qy qz qw).
    #[arg(long, value_name = "TUM", requires = "camchain")]
    pub gt: Option<PathBuf>,
}

impl RawRigArgs {
    pub fn is_given(&self) -> bool {
        self.euroc.is_some() || self.camchain.is_some()
    }

    /// Opens the raw rig (when one is given), builds its rectification maps and interpolates
    /// its ground truth; `selection` picks the pairs by their index.
    pub fn open(
        &self,
        selection: FrameSelection,
    ) -> anyhow::Result<Option<vo_vision::rectified::RectifiedSequence>> {
        let raw = if let Some(dir) = &self.euroc {
            vo_dataset::euroc::open_euroc(dir, selection).map_err(bad_input)?
        } else if let (Some(camchain), Some(left), Some(right)) =
            (&self.camchain, &self.left, &self.right)
        {
            vo_dataset::kalibr::open_kalibr(
                &vo_dataset::kalibr::KalibrInput {
                    camchain: camchain.clone(),
                    left: left.clone(),
                    right: right.clone(),
                    times: self.times.clone(),
                    ground_truth: self.gt.clone(),
                },
                selection,
            )
            .map_err(bad_input)?
        } else {
            return Ok(None);
        };
        vo_vision::rectified::RectifiedSequence::new(raw)
            .map(Some)
            .map_err(bad_input)
    }
}

/// The stereo sequence a command reads: KITTI (rectified already) or a rectified raw rig.
pub enum StereoInput {
    Kitti(Box<KittiSequence>),
    Raw(Box<vo_vision::rectified::RectifiedSequence>),
}

impl StereoInput {
    /// `--euroc` / `--camchain` when given, else the KITTI sequence.
    pub fn open(kitti: &DatasetArgs, raw: &RawRigArgs) -> anyhow::Result<Self> {
        Ok(match raw.open(kitti.kitti.selection())? {
            Some(seq) => Self::Raw(Box::new(seq)),
            None => Self::Kitti(Box::new(kitti.open()?)),
        })
    }

    pub fn dataset(&self) -> &dyn vo_dataset::StereoDataset {
        match self {
            Self::Kitti(s) => s.as_ref(),
            Self::Raw(s) => s.as_ref(),
        }
    }
}
