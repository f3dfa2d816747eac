//! `vobench merge DIR`: a cluster run's job records into records.jsonl and the summaries.

use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The run folder the tasks wrote into (it holds config.json, plan.json and jobs/).
    pub dir: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    super::sweep::merge_and_report(&args.dir)
}
