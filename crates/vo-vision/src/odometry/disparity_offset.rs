//! The disparity offset learnt along the sequence (`stereo.offset_learning`): a running,
//! information-weighted estimate that corrects later frames' depths, and what it holds the
//! pose adjustment to meanwhile.

use serde::{Deserialize, Serialize};
use vo_config::OffsetLearningParams;

use crate::refine::DisparityOffsetPrior;

/// The disparity offset learnt along the sequence: the information-weighted mean of the
/// frames' estimates and a prior at the configured value, older frames fading out
/// (`stereo.offset_learning`). The frames' information is at the noise their residuals show,
/// so a few frames outweigh the prior; during the warm-up (`warmup_frames`) the pose is
/// adjusted jointly with δ under the running estimate (warm start), so the first motions
/// already use the offset their own pairs show rather than the prior's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(super) struct OffsetEstimate {
    enabled: bool,
    weighted_sum: f64,
    information: f64,
    /// Frames whose estimate has been taken in (a checkpoint from before counts as warm).
    #[serde(default = "warm_checkpoint_frames")]
    frames_learnt: usize,
}

/// A checkpoint written before the warm start existed continues without one, whatever the
/// configured warm-up.
fn warm_checkpoint_frames() -> usize {
    usize::MAX
}

impl OffsetEstimate {
    /// The estimate before any frame: the prior alone, at the configured offset.
    pub(super) fn new(params: &vo_config::StereoMatchParams) -> Self {
        Self {
            enabled: params.estimate_disparity_offset,
            weighted_sum: 0.0,
            information: prior_information(&params.offset_learning),
            frames_learnt: 0,
        }
    }

    /// Whether the offset is learnt (`stereo.estimate_disparity_offset`).
    pub(super) fn is_enabled(&self) -> bool {
        self.enabled
    }

    /// The offset to add to measured disparities, beyond the configured one (px).
    pub(super) fn value(&self) -> f64 {
        if self.enabled {
            self.weighted_sum / self.information
        } else {
            0.0
        }
    }

    /// The prior δ is held to while a pose is estimated: during the warm-up the running
    /// estimate with its own σ (δ adjusted with the motion), then a (practically) fixed value.
    pub(super) fn held(&self, learning: &OffsetLearningParams) -> Option<DisparityOffsetPrior> {
        self.enabled.then(|| DisparityOffsetPrior {
            mean_px: self.value(),
            sigma_px: if self.frames_learnt < learning.warmup_frames {
                self.information.sqrt().recip()
            } else {
                learning.held_sigma_px
            },
        })
    }

    /// The prior a frame's own estimate of δ is taken under: the running estimate at the
    /// frame's σ (`frame_sigma_px`).
    pub(super) fn prior(&self, learning: &OffsetLearningParams) -> Option<DisparityOffsetPrior> {
        self.enabled.then(|| DisparityOffsetPrior {
            mean_px: self.value(),
            sigma_px: learning.frame_sigma_px,
        })
    }

    /// Takes in one frame's estimate; a non-finite or uninformative one is ignored.
    pub(super) fn add(&mut self, observation: OffsetObservation, learning: &OffsetLearningParams) {
        let OffsetObservation {
            offset_px: offset,
            information,
        } = observation;
        if !(offset.is_finite() && information.is_finite() && information > 0.0) {
            return;
        }
        let prior_information = prior_information(learning);
        // Decay the data's share, never the prior's.
        let data = (self.information - prior_information) * learning.forgetting;
        self.weighted_sum = self.weighted_sum * learning.forgetting + offset * information;
        self.information = prior_information + data + information;
        self.frames_learnt = self.frames_learnt.saturating_add(1);
    }
}

/// The information (1/px²) of the prior on the learnt offset.
fn prior_information(learning: &OffsetLearningParams) -> f64 {
    1.0 / (learning.prior_sigma_px * learning.prior_sigma_px)
}

/// One frame's estimate of the disparity offset (px) and its information, for the running one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct OffsetObservation {
    pub(super) offset_px: f64,
    pub(super) information: f64,
}
