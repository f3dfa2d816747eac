use std::path::PathBuf;

/// Everything that can go wrong reading a dataset or a pose file. Each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// Reading or writing a file failed. The message quotes the operating system's error, so
    /// it is not also given as the source: an error reporter that prints the chain (anyhow's
    /// `{:#}`, eyre) would print it twice.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        error: std::io::Error,
    },
    /// No KITTI sequence folder at the path.
    #[error("{path}: sequence folder not found (expected the KITTI layout ROOT/sequences/NN/image_0/000000.png)")]
    MissingSequence {
        /// The folder looked for.
        path: PathBuf,
    },
    /// A file or folder of a dataset's layout is absent.
    #[error("{path}: not found (expected {expected})")]
    MissingLayout {
        /// The path looked for.
        path: PathBuf,
        /// The layout expected there.
        expected: &'static str,
    },
    /// A key of a YAML file is missing or has a wrong value.
    #[error("{path}: key {key}: {message}")]
    Key {
        /// The file.
        path: PathBuf,
        /// The key's path.
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// An image folder holds no image.
    #[error("{path}: no images in this folder")]
    NoFrames {
        /// The folder.
        path: PathBuf,
    },
    /// A frame's image is absent between present ones.
    #[error("{path}: image missing (frames before and after it exist)")]
    MissingImage {
        /// The image expected.
        path: PathBuf,
    },
    /// An image file has 0 bytes.
    #[error("{path}: empty file (0 bytes), not an image")]
    EmptyImage {
        /// The image file.
        path: PathBuf,
    },
    /// A left image has no right counterpart.
    #[error("{left}: left image has no right image {right}")]
    MissingRightImage {
        /// The left image.
        left: PathBuf,
        /// The right image expected.
        right: PathBuf,
    },
    /// A stereo pair's images differ in size.
    #[error("{left} is {left_size:?} but {right} is {right_size:?}: left and right images must have the same size")]
    SizeMismatch {
        /// The left image.
        left: PathBuf,
        /// The right image.
        right: PathBuf,
        /// The left image's (width, height) in pixels.
        left_size: (u32, u32),
        /// The right image's (width, height) in pixels.
        right_size: (u32, u32),
    },
    /// A frame's size differs from the sequence's.
    #[error("{path}: frame is {found:?}, but the sequence's frames are {expected:?}")]
    FrameSizeChanged {
        /// The image.
        path: PathBuf,
        /// Its (width, height) in pixels.
        found: (u32, u32),
        /// The sequence's (width, height) in pixels.
        expected: (u32, u32),
    },
    /// An image cannot be decoded or is not a supported format.
    #[error("{path}: unreadable image: {reason}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's reason.
        reason: String,
    },
    /// A line of a text file cannot be parsed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The line number (from 1).
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A file parses but its contents are not usable.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A pose file has fewer poses than the sequence has frames.
    #[error("{path}: {found} poses for {expected} frames")]
    TooFewPoses {
        /// The pose file.
        path: PathBuf,
        /// Poses in it.
        found: usize,
        /// Frames of the sequence.
        expected: usize,
    },
    /// A frame selection (first, step, count) is invalid; the text says why.
    #[error("frame selection: {0}")]
    Selection(String),
}

impl DatasetError {
    pub(crate) fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            error,
        }
    }

    pub(crate) fn parse(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.into(),
            line,
            message: message.into(),
        }
    }
}
