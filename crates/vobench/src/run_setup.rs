//! What `run` and `mono` share before the work starts: their config file, OpenCV's thread count
//! and the output folders.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::exit::bad_input;

/// Reads a JSON config that overrides the keys it names; no file gives the defaults.
pub fn load_config<T>(path: Option<&PathBuf>) -> anyhow::Result<T>
where
    T: serde::de::DeserializeOwned + vo_config::Validate + Default,
{
    match path {
        None => Ok(T::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading {}", p.display()))
                .map_err(bad_input)?;
            vo_config::from_json_str(&text, &p.display().to_string()).map_err(bad_input)
        }
    }
}

/// Sets OpenCV's thread count (before anything runs OpenCV), refusing a negative one.
pub fn set_opencv_threads(opencv_threads: i32) -> anyhow::Result<()> {
    if opencv_threads < 0 {
        return Err(bad_input(anyhow::anyhow!("--opencv-threads must be ≥ 0")));
    }
    vo_vision::set_threads(opencv_threads)?;
    Ok(())
}

/// Creates the output files' folders and checks that they are writable: called once the data
/// has opened (a mistyped dataset leaves no empty folder behind) and before the work (an
/// unwritable folder is reported before the run, not after it).
pub fn create_output_folders(outputs: &[Option<&Path>]) -> anyhow::Result<()> {
    for path in outputs.iter().flatten() {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        vo_dataset::check_writable(dir)?;
    }
    Ok(())
}

/// Gives the external detector among `detectors` the command `--detector-command` names (split
/// into words as a POSIX shell would, without running one); refuses the flag without exactly
/// one external detector.
pub fn attach_detector_command(
    detectors: &[vo_config::DetectorKind],
    command: Option<&str>,
) -> anyhow::Result<()> {
    let Some(command) = command else {
        return Ok(());
    };
    let external: Vec<_> = detectors.iter().filter_map(|d| d.external()).collect();
    let [id] = external[..] else {
        return Err(bad_input(anyhow::anyhow!(
            "--detector-command is for one external detector (--detector external:NAME); {} given",
            external.len()
        )));
    };
    let words = shell_words::split(command)
        .map_err(|e| bad_input(anyhow::anyhow!("--detector-command {command:?}: {e}")))?;
    if words.is_empty() {
        return Err(bad_input(anyhow::anyhow!("--detector-command is empty")));
    }
    let mut spec = (*id.spec()).clone();
    spec.command = words;
    vo_config::register(spec).map_err(|e| bad_input(anyhow::anyhow!("--detector-command: {e}")))?;
    Ok(())
}

/// `--backend`'s values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendArg {
    None,
    Window,
}

impl BackendArg {
    /// Whether `backend` is this back-end (a window with any parameters is `window`).
    pub fn is(self, backend: &vo_config::Backend) -> bool {
        use vo_config::Backend;
        matches!(
            (self, backend),
            (BackendArg::None, Backend::None) | (BackendArg::Window, Backend::Window(_))
        )
    }

    /// `configured` with this back-end: a window keeps the configured window's parameters.
    pub fn apply(self, configured: &vo_config::Backend) -> vo_config::Backend {
        use vo_config::Backend;
        match (self, configured) {
            (BackendArg::None, _) => Backend::None,
            (BackendArg::Window, Backend::Window(w)) => Backend::Window(w.clone()),
            (BackendArg::Window, Backend::None) => Backend::Window(Default::default()),
        }
    }
}
