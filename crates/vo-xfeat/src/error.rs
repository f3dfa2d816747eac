use std::path::PathBuf;

/// What can go wrong loading XFeat's weights or running it on an image.
#[derive(Debug, thiserror::Error)]
pub enum XFeatError {
    #[error(
        "XFeat weights not found at {path} ({why}); run scripts/setup.sh to fetch them, or set \
         detector_params.xfeat.weights or ${env} to a copy of xfeat.pt",
        path = path.display(),
        env = crate::WEIGHTS_ENV
    )]
    WeightsMissing { path: PathBuf, why: String },
    #[error("XFeat weights {path}: not a readable PyTorch state dict: {source}", path = path.display())]
    WeightsUnreadable {
        path: PathBuf,
        #[source]
        source: Box<candle_core::Error>,
    },
    #[error("XFeat weights {path}: tensor {key:?} is missing", path = path.display())]
    WeightMissing { path: PathBuf, key: String },
    #[error(
        "XFeat weights {path}: tensor {key:?} has shape {found:?}, the model needs {expected:?}",
        path = path.display()
    )]
    WeightShape {
        path: PathBuf,
        key: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("XFeat weights {path}: tensor {key:?} is not a float tensor: {source}", path = path.display())]
    WeightType {
        path: PathBuf,
        key: String,
        #[source]
        source: Box<candle_core::Error>,
    },
    #[error("XFeat needs an image of at least {min}x{min} pixels, got {width}x{height}")]
    ImageTooSmall { width: u32, height: u32, min: u32 },
    #[error("image buffer holds {len} bytes, {width}x{height} needs {expected}")]
    ImageBuffer {
        width: u32,
        height: u32,
        len: usize,
        expected: usize,
    },
    #[error("XFeat parameter {key} = {value}: {why}")]
    Parameter {
        key: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("XFeat inference: {0}")]
    Inference(#[source] Box<candle_core::Error>),
    #[error("XFeat thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
}

impl XFeatError {
    /// Whether the user's setup or data caused it (weights, parameters, image), rather than
    /// the program.
    pub fn is_input_error(&self) -> bool {
        !matches!(self, Self::Inference(_) | Self::ThreadPool(_))
    }
}

impl From<candle_core::Error> for XFeatError {
    fn from(e: candle_core::Error) -> Self {
        Self::Inference(Box::new(e))
    }
}
