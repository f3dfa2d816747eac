//! Exit codes, documented in README:
//! 0 success; 1 a timing regression (`check-timings`); 2 usage error (clap); 3 bad input data;
//! 4 internal failure; 5 timings too noisy to judge (`check-timings`).

use std::process::ExitCode;

/// `check-timings` found a regression.
pub const EXIT_REGRESSION: u8 = 1;
/// The input (a dataset, a pose file, a config) is wrong; the message says where.
pub const EXIT_BAD_INPUT: u8 = 3;
/// Anything else: an internal failure or an environment problem (for example, a failed write).
pub const EXIT_FAILURE: u8 = 4;
/// `check-timings` could not judge: the measurement was too noisy.
pub const EXIT_TOO_NOISY: u8 = 5;

/// An error caused by the user's data rather than by the program.
#[derive(Debug)]
pub struct BadInput(pub anyhow::Error);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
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
            eprintln!("error: {e:#}");
            if e.downcast_ref::<BadInput>().is_some() {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(EXIT_FAILURE)
            }
        }
    }
}
