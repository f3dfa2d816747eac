#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error(transparent)]
    Xfeat(#[from] vo_xfeat::XFeatError),
    #[error("{0}")]
    Unsupported(String),
    #[error("{0}")]
    Input(String),
    /// Saving progress failed (a checkpoint could not be written).
    #[error("{0}")]
    Output(String),
}
