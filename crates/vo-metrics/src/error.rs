/// What can go wrong computing a metric. Messages name counts and indices; the caller adds the
/// file names it knows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("the ground truth has {gt} poses but the estimate has {est}; without timestamps poses are paired by index, so the counts must be equal")]
    /// Poses paired by index, but the counts differ.
    CountMismatch {
        /// Ground-truth poses.
        gt: usize,
        /// Estimated poses.
        est: usize,
    },
    #[error("{what} is empty")]
    /// A trajectory has no pose.
    Empty {
        /// Which trajectory.
        what: &'static str,
    },
    #[error("no timestamps of the estimate match the ground truth within {tolerance_s} s")]
    /// No timestamp pair lies within the tolerance.
    NoMatchingStamps {
        /// The pairing tolerance (s).
        tolerance_s: f64,
    },
    #[error("no frame is in both files: the ground truth has frames {gt_first}–{gt_last}, the estimate {est_first}–{est_last}")]
    /// The two files' frame indices do not overlap.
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
    #[error("{what} has {indices} frame indices for {poses} poses")]
    /// A trajectory has another number of frame indices than poses.
    FrameIndexCount {
        /// Which trajectory.
        what: &'static str,
        /// Frame indices it has.
        indices: usize,
        /// Poses it has.
        poses: usize,
    },
    #[error("{what}: the frame index of pose {position} is not greater than the one before")]
    /// A trajectory's frame indices are not strictly increasing.
    FrameIndicesNotIncreasing {
        /// Which trajectory.
        what: &'static str,
        /// Position of the first pose whose index is not greater than its predecessor's.
        position: usize,
    },
    #[error("{what} has {stamps} timestamps for {poses} poses")]
    /// A trajectory has another number of timestamps than poses.
    StampCount {
        /// Which trajectory.
        what: &'static str,
        /// Timestamps it has.
        stamps: usize,
        /// Poses it has.
        poses: usize,
    },
    #[error("{what}: pose {index} is not finite")]
    /// A pose has a non-finite entry.
    NonFinite {
        /// Which trajectory.
        what: &'static str,
        /// Position of the pose.
        index: usize,
    },
    #[error("{mode} alignment needs at least {needed} poses, got {found}")]
    /// Too few poses for the chosen alignment.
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
