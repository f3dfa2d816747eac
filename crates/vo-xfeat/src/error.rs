use std::path::PathBuf;

/// What can go wrong loading XFeat's weights or running it on an image.
#[derive(Debug, thiserror::Error)]
pub enum XFeatError {
    /// No weights file at the path.
    #[error(
        "XFeat weights not found at {path} ({why}); run scripts/setup.sh to fetch them, or set \
         detector_params.xfeat.weights or ${env} to a copy of xfeat.pt",
        path = path.display(),
        env = crate::WEIGHTS_ENV
    )]
    WeightsMissing {
        /// The weights file looked for.
        path: PathBuf,
        /// Why it is not there: the operating system's error, or "not a file".
        why: String,
    },
    /// The weights file is not a PyTorch state dict.
    #[error("XFeat weights {path}: not a readable PyTorch state dict: {source}", path = path.display())]
    WeightsUnreadable {
        /// The weights file.
        path: PathBuf,
        /// The loader's error.
        #[source]
        source: Box<candle_core::Error>,
    },
    /// A tensor the model needs is absent.
    #[error("XFeat weights {path}: tensor {key:?} is missing", path = path.display())]
    WeightMissing {
        /// The weights file.
        path: PathBuf,
        /// The state-dict key of the missing tensor.
        key: String,
    },
    /// A tensor has another shape than the model's layer.
    #[error(
        "XFeat weights {path}: tensor {key:?} has shape {found:?}, the model needs {expected:?}",
        path = path.display()
    )]
    WeightShape {
        /// The weights file.
        path: PathBuf,
        /// The tensor's state-dict key.
        key: String,
        /// The shape the layer needs.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// A tensor cannot be read as floats.
    #[error("XFeat weights {path}: tensor {key:?} is not a float tensor: {source}", path = path.display())]
    WeightType {
        /// The weights file.
        path: PathBuf,
        /// The tensor's state-dict key.
        key: String,
        /// The conversion's error.
        #[source]
        source: Box<candle_core::Error>,
    },
    /// The image is smaller than the network's input alignment on a side.
    #[error("XFeat needs an image of at least {min}x{min} pixels, got {width}x{height}")]
    ImageTooSmall {
        /// Image width (pixels).
        width: u32,
        /// Image height (pixels).
        height: u32,
        /// Smallest side accepted (pixels).
        min: u32,
    },
    /// The image's pixel buffer does not match its size.
    #[error("image buffer holds {len} bytes, {width}x{height} needs {expected}")]
    ImageBuffer {
        /// Image width (pixels).
        width: u32,
        /// Image height (pixels).
        height: u32,
        /// Bytes in the buffer.
        len: usize,
        /// Bytes `width × height` needs.
        expected: usize,
    },
    /// A detection parameter is out of range.
    #[error("XFeat parameter {key} = {value}: {why}")]
    Parameter {
        /// The parameter's name.
        key: &'static str,
        /// Its value.
        value: String,
        /// The range it must lie in.
        why: &'static str,
    },
    /// The network failed while running.
    #[error("XFeat inference: {0}")]
    Inference(#[source] Box<candle_core::Error>),
    /// XFeat's thread pool could not start.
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
