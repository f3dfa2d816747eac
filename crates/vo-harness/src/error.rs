//! The harness's errors. Each variant carries the values that explain it and keeps its source;
//! [`HarnessError::is_bad_input`] tells the user's mistakes (exit code 3 in the CLI) from
//! failures of the machine or the program.

use std::path::PathBuf;

use vo_vision::VisionError;

use crate::isolated::IsolatedError;
use crate::job::MissingJob;
use crate::shard::CostsError;

/// Why a sweep, a merge or a measurement failed.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    // The configuration or the data is wrong.
    /// A configured dataset cannot be opened.
    #[error("datasets[{index}]: {source}")]
    DatasetOpen {
        /// Position of the dataset in the config's `datasets`.
        index: usize,
        /// The reader's error.
        #[source]
        source: vo_dataset::DatasetError,
    },
    /// A raw dataset cannot be rectified.
    #[error("datasets[{index}]: {source}")]
    DatasetRectify {
        /// Position of the dataset in the config's `datasets`.
        index: usize,
        /// The rectification's error.
        #[source]
        source: VisionError,
    },
    /// A synthetic dataset cannot be rendered.
    #[error("datasets[{index}]: {message}")]
    SyntheticRender {
        /// Position of the dataset in the config's `datasets`.
        index: usize,
        /// The renderer's message.
        message: String,
    },
    /// A scene names a frame the sequence does not have.
    #[error("datasets[{index}]: scene {scene:?} frame {frame} is not in {sequence}")]
    SceneFrame {
        /// Position of the dataset in the config's `datasets`.
        index: usize,
        /// The scene's label.
        scene: String,
        /// The frame number.
        frame: usize,
        /// The sequence's name.
        sequence: String,
    },
    /// `vo.windows` (or an experiment's `windows`) asks for windows longer than a dataset's
    /// range.
    #[error(
        "{key}: {length} frames is longer than datasets[{index}] ({dataset}), whose range has \
         {frames}"
    )]
    WindowTooLong {
        /// The config key that asks for the windows.
        key: String,
        /// Position of the dataset in the config's `datasets`.
        index: usize,
        /// The dataset's name.
        dataset: String,
        /// The configured window length.
        length: usize,
        /// Frames in the dataset's range.
        frames: usize,
    },
    /// A detector's parameter grid is not one its detector can run.
    #[error("detectors: {detector}'s grid.{key}: {message}")]
    Grid {
        /// The detector.
        detector: vo_config::DetectorKind,
        /// The grid's key (and value index).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The config plans more jobs than accepted.
    #[error(
        "the config plans {count} jobs (frames × detector/descriptor pairs × resolutions × \
         degradations × repeats, plus VO runs), more than the {max} accepted"
    )]
    TooManyJobs {
        /// Jobs planned.
        count: u64,
        /// Most jobs accepted.
        max: u64,
    },
    /// A shard cost file is unusable.
    #[error(transparent)]
    Costs(#[from] CostsError),
    /// The output folder already holds a run, and `--resume` was not given.
    #[error("{} already holds a run: pass --resume to continue it, or remove it", dir.display())]
    RunExists {
        /// The output folder.
        dir: PathBuf,
    },
    /// A frame cannot be loaded.
    #[error(transparent)]
    FrameLoad(vo_dataset::DatasetError),
    /// Memory measured alone was asked of a EuRoC dataset.
    #[error("datasets[{index}]: memory measured alone reads KITTI datasets only, not EuRoC")]
    IsolatedEuroc {
        /// Position of the dataset in the config's `datasets`.
        index: usize,
    },
    /// A run folder's file cannot be read.
    #[error(
        "{}: {source} (not a sweep run folder, or one written before plans were kept: \
         run the sweep again with --resume)",
        path.display()
    )]
    RunFileRead {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A run folder's configuration is invalid.
    #[error(transparent)]
    RunConfig(#[from] vo_config::ConfigError),
    /// A run folder's plan is not valid JSON of a plan.
    #[error("{}: {source}", path.display())]
    PlanJson {
        /// The plan file.
        path: PathBuf,
        /// The parser's error.
        #[source]
        source: serde_json::Error,
    },
    /// A run folder's plan has another format number.
    #[error("{}: plan format {found} (this vobench reads {expected})", path.display())]
    PlanFormat {
        /// The plan file.
        path: PathBuf,
        /// Its format number.
        found: u32,
        /// The format this program reads.
        expected: u32,
    },
    /// The run folder holds another configuration's run.
    #[error("{}: {detail}; use another --out folder, or remove this one", dir.display())]
    ForeignRun {
        /// The run folder.
        dir: PathBuf,
        /// What differs.
        detail: String,
    },
    /// Planned jobs of a run folder have no record (the merge).
    #[error("{}: {} of {planned} planned jobs have no record:\n{}", dir.display(), missing.len(), list_missing(missing))]
    Incomplete {
        /// The run folder.
        dir: PathBuf,
        /// Jobs planned.
        planned: usize,
        /// The planned jobs without a record.
        missing: Vec<MissingJob>,
    },

    // The machine or the program failed.
    /// A file operation failed.
    #[error("{action} {}: {source}", path.display())]
    Io {
        /// What was being done, e.g. "creating".
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A result or a run file could not be written.
    #[error(transparent)]
    Write(vo_dataset::DatasetError),
    /// A value cannot be encoded as JSON.
    #[error("encoding JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// The vision pipeline failed.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// None of the sweep's worker threads could start.
    #[error("the sweep's worker threads could not start: {0}")]
    Workers(#[source] std::io::Error),
    /// Writing results failed, so the sweep stopped.
    #[error(
        "writing results failed, so the sweep stopped: {message} (the jobs saved before it are \
         kept; --resume continues)"
    )]
    WriteStopped {
        /// The write error.
        message: String,
    },
    /// The child process measuring memory alone failed.
    #[error("memory measured alone: {0}")]
    Isolated(#[source] IsolatedError),
    /// The child measuring memory alone ran another job than the sweep's.
    #[error(
        "memory measured alone: the child detected {child:?} keypoints (left, right), \
         the sweep {sweep:?}: not the same job"
    )]
    IsolatedMismatch {
        /// The child's (left, right) keypoint counts.
        child: (usize, usize),
        /// The sweep's (left, right) keypoint counts.
        sweep: (usize, usize),
    },
    /// The datasets opened do not match the config (a bug, not the data).
    #[error("{shapes} dataset shapes for the config's {datasets} datasets")]
    ShapeCount {
        /// Dataset shapes opened.
        shapes: usize,
        /// Datasets configured.
        datasets: usize,
    },
    /// A job names a dataset the config does not have (a bug, not the data).
    #[error("dataset index {index} out of range")]
    DatasetIndex {
        /// The index named.
        index: usize,
    },
}

impl HarnessError {
    /// Whether the user's configuration or data is wrong, rather than the machine or the program.
    pub fn is_bad_input(&self) -> bool {
        match self {
            HarnessError::DatasetOpen { .. }
            | HarnessError::DatasetRectify { .. }
            | HarnessError::SyntheticRender { .. }
            | HarnessError::SceneFrame { .. }
            | HarnessError::WindowTooLong { .. }
            | HarnessError::Grid { .. }
            | HarnessError::TooManyJobs { .. }
            | HarnessError::Costs(_)
            | HarnessError::RunExists { .. }
            | HarnessError::FrameLoad(_)
            | HarnessError::IsolatedEuroc { .. }
            | HarnessError::RunFileRead { .. }
            | HarnessError::RunConfig(_)
            | HarnessError::PlanJson { .. }
            | HarnessError::PlanFormat { .. } => true,
            HarnessError::Isolated(e) => matches!(e, IsolatedError::Input(_)),
            HarnessError::ForeignRun { .. }
            | HarnessError::Incomplete { .. }
            | HarnessError::Io { .. }
            | HarnessError::Write(_)
            | HarnessError::Json(_)
            | HarnessError::Vision(_)
            | HarnessError::Workers(_)
            | HarnessError::WriteStopped { .. }
            | HarnessError::IsolatedMismatch { .. }
            | HarnessError::ShapeCount { .. }
            | HarnessError::DatasetIndex { .. } => false,
        }
    }
}

/// The first jobs of a list, a line each (a cluster run may miss thousands).
fn list_missing(missing: &[MissingJob]) -> String {
    const SHOWN: usize = 50;
    let mut lines: Vec<String> = missing
        .iter()
        .take(SHOWN)
        .map(|m| format!("  {m}"))
        .collect();
    if missing.len() > SHOWN {
        lines.push(format!(
            "  … and {} more (vobench slurm status lists them by shard)",
            missing.len() - SHOWN
        ));
    }
    lines.join("\n")
}
