//! The plot helpers' error.

#[derive(Debug, thiserror::Error)]
/// Why a figure could not be drawn or written.
pub enum PlotError {
    /// Drawing or encoding failed.
    #[error("plot {title:?}: {message}")]
    Draw {
        /// The figure's title.
        title: String,
        /// What failed.
        message: String,
    },
    /// No series has a finite point.
    #[error("plot {title:?}: no finite point to draw")]
    NoData {
        /// The figure's title.
        title: String,
    },
    /// Writing a file failed.
    #[error(transparent)]
    Write(#[from] vo_dataset::DatasetError),
}
