//! What to read of a sequence: which frames, and which of KITTI's camera pairs. Every reader
//! takes these, so they sit below all of them.

use serde::{Deserialize, Serialize};

/// Which of KITTI's two stereo pairs to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraPair {
    /// Cameras 0 (left) and 1 (right), grayscale.
    #[default]
    Gray,
    /// Cameras 2 (left) and 3 (right), colour (read as grayscale).
    Colour,
}

impl CameraPair {
    /// The (left, right) KITTI camera numbers of the pair.
    pub fn camera_indices(self) -> (usize, usize) {
        match self {
            Self::Gray => (0, 1),
            Self::Colour => (2, 3),
        }
    }
}

impl std::str::FromStr for CameraPair {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "gray" | "grey" | "01" => Ok(Self::Gray),
            "colour" | "color" | "23" => Ok(Self::Colour),
            _ => Err(format!("unknown camera pair {s:?} (gray or colour)")),
        }
    }
}

/// Which frames of a sequence to use: frame numbers `first ..= last`, every `step`-th.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameSelection {
    /// The first frame number used.
    pub first: usize,
    /// `None`: up to the last frame of the sequence.
    pub last: Option<usize>,
    /// Use every `step`-th frame (≥ 1).
    pub step: usize,
}

impl Default for FrameSelection {
    fn default() -> Self {
        Self {
            first: 0,
            last: None,
            step: 1,
        }
    }
}
