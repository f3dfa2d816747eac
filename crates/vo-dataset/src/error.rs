use std::path::PathBuf;

/// Everything that can go wrong reading a dataset or a pose file. Each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: sequence folder not found (expected the KITTI layout ROOT/sequences/NN/image_0/000000.png)")]
    MissingSequence { path: PathBuf },
    #[error("{path}: not found (expected {expected})")]
    MissingLayout {
        path: PathBuf,
        expected: &'static str,
    },
    #[error("{path}: key {key}: {message}")]
    Key {
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error("{path}: no images in this folder")]
    NoFrames { path: PathBuf },
    #[error("{path}: image missing (frames before and after it exist)")]
    MissingImage { path: PathBuf },
    #[error("{path}: empty file (0 bytes), not an image")]
    EmptyImage { path: PathBuf },
    #[error("{left}: left image has no right image {right}")]
    MissingRightImage { left: PathBuf, right: PathBuf },
    #[error("{left} is {left_size:?} but {right} is {right_size:?}: left and right images must have the same size")]
    SizeMismatch {
        left: PathBuf,
        right: PathBuf,
        left_size: (u32, u32),
        right_size: (u32, u32),
    },
    #[error("{path}: frame is {found:?}, but the sequence's frames are {expected:?}")]
    FrameSizeChanged {
        path: PathBuf,
        found: (u32, u32),
        expected: (u32, u32),
    },
    #[error("{path}: unreadable image: {reason}")]
    Image { path: PathBuf, reason: String },
    #[error("{path}:{line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: {found} poses for {expected} frames")]
    TooFewPoses {
        path: PathBuf,
        found: usize,
        expected: usize,
    },
    #[error("frame selection: {0}")]
    Selection(String),
}

impl DatasetError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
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
