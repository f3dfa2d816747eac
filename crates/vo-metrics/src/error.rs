/// What can go wrong computing a metric. Messages name counts and indices; the caller adds the
/// file names it knows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// Poses paired by index, but the counts differ.
    #[error("the ground truth has {gt} poses but the estimate has {est}; without timestamps poses are paired by index, so the counts must be equal")]
    CountMismatch {
        /// Ground-truth poses.
        gt: usize,
        /// Estimated poses.
        est: usize,
    },
    /// A trajectory has no pose.
    #[error("{what} is empty")]
    Empty {
        /// Which trajectory.
        what: &'static str,
    },
    /// No timestamp pair lies within the tolerance.
    #[error("no timestamps of the estimate match the ground truth within {tolerance_s} s")]
    NoMatchingStamps {
        /// The pairing tolerance (s).
        tolerance_s: f64,
    },
    /// The two files' frame indices do not overlap.
    #[error("no frame is in both files: the ground truth has frames {gt_first}–{gt_last}, the estimate {est_first}–{est_last}")]
    NoCommonFrames {
        /// The ground truth's first frame index.
        gt_first: usize,
        /// The ground truth's last frame index.
        gt_last: usize,
        /// The estimate's first frame index.
        est_first: usize,
        /// The estimate's last frame index.
        est_last: usize,
    },
    /// A trajectory has another number of frame indices than poses.
    #[error("{what} has {indices} frame indices for {poses} poses")]
    FrameIndexCount {
        /// Which trajectory.
        what: &'static str,
        /// Frame indices it has.
        indices: usize,
        /// Poses it has.
        poses: usize,
    },
    /// A trajectory's frame indices are not strictly increasing.
    #[error("{what}: the frame index of pose {position} is not greater than the one before")]
    FrameIndicesNotIncreasing {
        /// Which trajectory.
        what: &'static str,
        /// Position of the first pose whose index is not greater than its predecessor's.
        position: usize,
    },
    /// A trajectory has another number of timestamps than poses.
    #[error("{what} has {stamps} timestamps for {poses} poses")]
    StampCount {
        /// Which trajectory.
        what: &'static str,
        /// Timestamps it has.
        stamps: usize,
        /// Poses it has.
        poses: usize,
    },
    /// A pose has a non-finite entry.
    #[error("{what}: pose {index} is not finite")]
    NonFinite {
        /// Which trajectory.
        what: &'static str,
        /// Position of the pose.
        index: usize,
    },
    /// Too few poses for the chosen alignment.
    #[error("{mode} alignment needs at least {needed} poses, got {found}")]
    TooFewForAlignment {
        /// The alignment's name.
        mode: &'static str,
        /// Poses it needs.
        needed: usize,
        /// Poses given.
        found: usize,
    },
    /// An option is out of range; the text names it and its value.
    #[error("invalid parameter: {0}")]
    Parameter(String),
}
