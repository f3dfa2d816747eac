//! The hidden `internal-measure-memory` subcommand: one per-image job's memory measured alone
//! in this (fresh) process, for the sweep that started it (`vo_harness::isolated`). It reads a
//! `MemoryRequest` (JSON) on stdin and writes the `MemoryReport` (JSON) on stdout.

use std::io::Read;

use anyhow::Context;
use vo_harness::isolated::{measure_here, IsolatedError, MemoryProbe, MemoryRequest};
use vo_harness::job::ImageJob;

use crate::exit::bad_input;

/// The subcommand's name (hidden from `--help`: not for users).
pub const NAME: &str = "internal-measure-memory";

#[derive(clap::Args)]
pub struct Args {}

/// A probe that runs this binary's subcommand for the jobs `select` picks.
pub fn probe(select: fn(&ImageJob) -> bool) -> anyhow::Result<MemoryProbe> {
    Ok(MemoryProbe {
        program: std::env::current_exe().context("finding the vobench executable")?,
        args: vec![NAME.to_string()],
        select,
    })
}

pub fn run(_args: Args) -> anyhow::Result<()> {
    let request: MemoryRequest = {
        let mut text = Vec::new();
        std::io::stdin()
            .read_to_end(&mut text)
            .context("reading the request on stdin")?;
        serde_json::from_slice(&text)
            .context("stdin: not a memory request")
            .map_err(bad_input)?
    };
    let report = measure_here(&request).map_err(|e| match e {
        IsolatedError::Input(_) => bad_input(e),
        e => anyhow::Error::new(e),
    })?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
