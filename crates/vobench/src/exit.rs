//! Exit codes: 0 success, 2 usage error (clap), 3 bad input data, 1 internal failure.

use std::process::ExitCode;

/// The input (a dataset, a pose file, a config) is wrong; the message says where.
pub const EXIT_BAD_INPUT: u8 = 3;
/// Anything else: an internal failure or an environment problem (for example, a failed write).
pub const EXIT_FAILURE: u8 = 1;

/// An error caused by the user's data rather than by the program.
#[derive(Debug)]
pub struct BadInput(pub anyhow::Error);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
    }
}

impl std::error::Error for BadInput {}

/// Marks an error as the user's input being wrong.
pub fn bad_input(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(BadInput(e.into()))
}

pub fn report(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<BadInput>().is_some() {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(EXIT_FAILURE)
            }
        }
    }
}
