//! The harness's errors. Each variant carries the values that explain it and keeps its source;
//! [`HarnessError::is_bad_input`] tells the user's mistakes (exit code 3 in the CLI) from
//! failures of the machine or the program.

use std::path::PathBuf;

use vo_vision::VisionError;

use crate::isolated::IsolatedError;
use crate::run_folder::MissingJob;
use crate::shard::CostsError;

#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    // The configuration or the data is wrong.
    #[error("datasets[{index}]: {source}")]
    DatasetOpen {
        index: usize,
        #[source]
        source: vo_dataset::DatasetError,
    },
    #[error("datasets[{index}]: {source}")]
    DatasetRectify {
        index: usize,
        #[source]
        source: VisionError,
    },
    #[error("datasets[{index}]: {message}")]
    SyntheticRender { index: usize, message: String },
    #[error("datasets[{index}]: scene {scene:?} frame {frame} is not in {sequence}")]
    SceneFrame {
        index: usize,
        scene: String,
        frame: usize,
        sequence: String,
    },
    #[error(
        "the config plans {count} jobs (frames × detector/descriptor pairs × resolutions × \
         degradations × repeats, plus VO runs), more than the {max} accepted"
    )]
    TooManyJobs { count: u64, max: u64 },
    #[error(transparent)]
    Costs(#[from] CostsError),
    #[error("{} already holds a run: pass --resume to continue it, or remove it", dir.display())]
    RunExists { dir: PathBuf },
    #[error(transparent)]
    FrameLoad(vo_dataset::DatasetError),
    #[error("datasets[{index}]: memory measured alone reads KITTI datasets only, not EuRoC")]
    IsolatedEuroc { index: usize },
    #[error(
        "{}: {source} (not a sweep run folder, or one written before plans were kept: \
         run the sweep again with --resume)",
        path.display()
    )]
    RunFileRead {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    RunConfig(#[from] vo_config::ConfigError),
    #[error("{}: {source}", path.display())]
    PlanJson {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{}: plan format {found} (this vobench reads {expected})", path.display())]
    PlanFormat {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    /// The run folder holds another configuration's run.
    #[error("{}: {detail}; use another --out folder, or remove this one", dir.display())]
    ForeignRun { dir: PathBuf, detail: String },
    /// Planned jobs of a run folder have no record (the merge).
    #[error("{}: {} of {planned} planned jobs have no record:\n{}", dir.display(), missing.len(), list_missing(missing))]
    Incomplete {
        dir: PathBuf,
        planned: usize,
        missing: Vec<MissingJob>,
    },

    // The machine or the program failed.
    #[error("{action} {}: {source}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A result or a run file could not be written.
    #[error(transparent)]
    Write(vo_dataset::DatasetError),
    #[error("encoding JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Vision(#[from] VisionError),
    #[error("the sweep's thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
    #[error(
        "writing results failed, so the sweep stopped: {message} (the jobs saved before it are \
         kept; --resume continues)"
    )]
    WriteStopped { message: String },
    #[error("memory measured alone: {0}")]
    Isolated(#[source] IsolatedError),
    #[error(
        "memory measured alone: the child detected {child:?} keypoints (left, right), \
         the sweep {sweep:?}: not the same job"
    )]
    IsolatedMismatch {
        child: (usize, usize),
        sweep: (usize, usize),
    },
    /// The datasets opened do not match the config (a bug, not the data).
    #[error("{shapes} dataset shapes for the config's {datasets} datasets")]
    ShapeCount { shapes: usize, datasets: usize },
    /// A job names a dataset the config does not have (a bug, not the data).
    #[error("dataset index {index} out of range")]
    DatasetIndex { index: usize },
}

impl HarnessError {
    /// Whether the user's configuration or data is wrong, rather than the machine or the program.
    pub fn is_bad_input(&self) -> bool {
        match self {
            HarnessError::DatasetOpen { .. }
            | HarnessError::DatasetRectify { .. }
            | HarnessError::SyntheticRender { .. }
            | HarnessError::SceneFrame { .. }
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
            | HarnessError::ThreadPool(_)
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
