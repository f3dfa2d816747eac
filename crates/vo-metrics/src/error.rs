/// What can go wrong computing a metric. Messages name counts and indices; the caller adds the
/// file names it knows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("the ground truth has {gt} poses but the estimate has {est}; without timestamps poses are paired by index, so the counts must be equal")]
    CountMismatch { gt: usize, est: usize },
    #[error("{what} is empty")]
    Empty { what: &'static str },
    #[error("no timestamps of the estimate match the ground truth within {tolerance_s} s")]
    NoMatchingStamps { tolerance_s: f64 },
    #[error("no frame is in both files: the ground truth has frames {gt_first}–{gt_last}, the estimate {est_first}–{est_last}")]
    NoCommonFrames {
        gt_first: usize,
        gt_last: usize,
        est_first: usize,
        est_last: usize,
    },
    #[error("{what} has {indices} frame indices for {poses} poses")]
    FrameIndexCount {
        what: &'static str,
        indices: usize,
        poses: usize,
    },
    #[error("{what}: the frame index of pose {position} is not greater than the one before")]
    FrameIndicesNotIncreasing { what: &'static str, position: usize },
    #[error("{what} has {stamps} timestamps for {poses} poses")]
    StampCount {
        what: &'static str,
        stamps: usize,
        poses: usize,
    },
    #[error("{what}: pose {index} is not finite")]
    NonFinite { what: &'static str, index: usize },
    #[error("{mode} alignment needs at least {needed} poses, got {found}")]
    TooFewForAlignment {
        mode: &'static str,
        needed: usize,
        found: usize,
    },
    #[error("invalid parameter: {0}")]
    Parameter(String),
}
