//! Exit codes, documented in README:
//! 0 success; 1 a timing regression (`check-timings`); 2 usage error (clap); 3 bad input data;
//! 4 internal failure; 5 timings too noisy to judge (`check-timings`); 6 a run folder with
//! planned jobs that have no record (merge, `slurm status`); 7 a bad shard spec; 8 a run
//! folder holding another config's run; 9 no Slurm here (`sbatch` or its configuration
//! missing); 10 a plan with no jobs to submit.

use std::process::ExitCode;

/// `check-timings` found a regression.
pub const EXIT_REGRESSION: u8 = 1;
/// The input (a dataset, a pose file, a config) is wrong; the message says where.
pub const EXIT_BAD_INPUT: u8 = 3;
/// Anything else: an internal failure or an environment problem (for example, a failed write).
pub const EXIT_FAILURE: u8 = 4;
/// `check-timings` could not judge: the measurement was too noisy.
pub const EXIT_TOO_NOISY: u8 = 5;

/// The merge (or `slurm status`) found planned jobs without a record.
pub const EXIT_INCOMPLETE: u8 = 6;
/// `--shard K/N` (or Slurm's array variables) is not a shard.
pub const EXIT_BAD_SHARD: u8 = 7;
/// The run folder holds another configuration's run.
pub const EXIT_FOREIGN_RUN: u8 = 8;
/// `sbatch` is not on PATH, or Slurm has no configuration (`SLURM_CONF` unset and no
/// /etc/slurm/slurm.conf).
pub const EXIT_NO_SLURM: u8 = 9;
/// The plan has no jobs: nothing to submit.
pub const EXIT_EMPTY_PLAN: u8 = 10;

/// XFeat's weights missing or unreadable, or its parameters out of range: the user's setup.
fn is_xfeat_input_error(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        let x = match c.downcast_ref::<vo_vision::VisionError>() {
            Some(vo_vision::VisionError::Xfeat(x)) => Some(x),
            _ => c.downcast_ref::<vo_xfeat::XFeatError>(),
        };
        x.is_some_and(|x| x.is_input_error())
    })
}

/// An error and its causes, joined by ": ", each cause once. The errors here mostly quote their
/// source already (`{path}: {source}`, as thiserror's examples do), which anyhow's `{:#}` would
/// print a second time.
pub fn describe(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let message = cause.to_string();
        if text.contains(&message) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&message);
    }
    text
}

/// An error with an exit code of its own.
#[derive(Debug)]
pub struct Coded(pub u8, pub anyhow::Error);

impl std::fmt::Display for Coded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&describe(&self.1))
    }
}

impl std::error::Error for Coded {}

/// `e` reported with exit code `code`.
pub fn coded(code: u8, e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(Coded(code, e.into()))
}

/// An error caused by the user's data rather than by the program.
#[derive(Debug)]
pub struct BadInput(pub anyhow::Error);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&describe(&self.0))
    }
}

impl std::error::Error for BadInput {}

/// A command that finished its work and reports its verdict through the exit code (it has
/// printed what it found already).
#[derive(Debug)]
pub struct Finished(pub u8);

impl std::fmt::Display for Finished {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "exit code {}", self.0)
    }
}

impl std::error::Error for Finished {}

/// Marks an error as the user's input being wrong.
pub fn bad_input(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(BadInput(e.into()))
}

pub fn report(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if let Some(Finished(code)) = e.downcast_ref::<Finished>() {
                return ExitCode::from(*code);
            }
            eprintln!("error: {}", describe(&e));
            if let Some(Coded(code, _)) = e.downcast_ref::<Coded>() {
                return ExitCode::from(*code);
            }
            if e.downcast_ref::<BadInput>().is_some() || is_xfeat_input_error(&e) {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(EXIT_FAILURE)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error whose message quotes its source, as most of the project's do.
    fn in_file() -> anyhow::Error {
        anyhow::Error::new(vo_vision::VisionError::InFile {
            path: "calib.txt".into(),
            source: Box::new(vo_vision::VisionError::DegradationIndex { index: 3 }),
        })
    }

    #[test]
    fn a_cause_its_error_already_quotes_is_printed_once() {
        assert_eq!(
            describe(&in_file()),
            "calib.txt: degradation index 3 out of range"
        );
        assert_eq!(
            format!("{:#}", in_file()),
            "calib.txt: degradation index 3 out of range: degradation index 3 out of range",
            "anyhow's own form repeats it (the reason for describe)"
        );
        assert_eq!(
            bad_input(in_file()).to_string(),
            "calib.txt: degradation index 3 out of range"
        );
    }

    /// A file's operating-system error is in its message and not also its source, so any
    /// reporter of the chain prints it once.
    #[test]
    fn an_io_error_of_a_dataset_names_the_os_error_once() {
        let missing =
            vo_dataset::Trajectory::read(std::path::Path::new("/nonexistent/gt.txt"), None)
                .unwrap_err();
        let os = std::fs::read("/nonexistent/gt.txt")
            .unwrap_err()
            .to_string();
        let anyhow_form = format!("{:#}", anyhow::Error::new(missing));
        assert_eq!(anyhow_form.matches(&os).count(), 1, "{anyhow_form}");
        assert!(
            anyhow_form.starts_with("/nonexistent/gt.txt: "),
            "{anyhow_form}"
        );
    }

    #[test]
    fn a_context_and_a_cause_it_does_not_quote_are_both_kept() {
        let e = in_file().context("opening the rig");
        assert_eq!(
            describe(&e),
            "opening the rig: calib.txt: degradation index 3 out of range"
        );
        let coded_error = coded(EXIT_FAILURE, anyhow::anyhow!("outer"));
        assert_eq!(coded_error.to_string(), "outer");
    }
}
