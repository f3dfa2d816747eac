use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_config::BenchConfig;
use vo_harness::isolated::MemoryProbe;
use vo_harness::sweep::{run_sweep_with, HarnessError, SweepOptions, SweepOutcome};

use crate::exit::bad_input;

#[derive(clap::Args)]
pub struct Args {
    /// Benchmark configuration (JSON, e.g. bench-configs/default.json). Relative paths in it
    /// are resolved against the file's folder.
    pub config: PathBuf,
    #[command(flatten)]
    pub control: RunControl,
    /// Run folder (default: the config's `output`, or ../results/NAME beside the config).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// How a sweep is run: the flags `sweep` and `reproduce` share.
#[derive(clap::Args)]
pub struct RunControl {
    /// Parallel jobs (rayon workers, OpenCV at one thread each). Default: the number of cores.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Continue an interrupted run: skip the jobs whose records exist in the run folder.
    #[arg(long)]
    pub resume: bool,
    /// Time measurements one at a time, so concurrency does not inflate them.
    #[arg(long)]
    pub exclusive_timing: bool,
}

impl RunControl {
    /// The sweep's options (with a progress bar), writing into `out_dir` when given.
    pub fn options(&self, out_dir: Option<PathBuf>) -> anyhow::Result<SweepOptions> {
        Ok(SweepOptions {
            jobs: worker_count(self.jobs)?,
            resume: self.resume,
            exclusive_timing: self.exclusive_timing,
            out_dir,
            progress: true,
        })
    }
}

/// Reads and validates a bench config file; returns it with the folder its relative paths
/// are resolved against.
pub fn load_bench_config(path: &Path) -> anyhow::Result<(BenchConfig, PathBuf)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(bad_input)?;
    let config: BenchConfig =
        vo_config::from_json_str(&text, &path.display().to_string()).map_err(bad_input)?;
    Ok((config, config_folder(path)))
}

/// The folder of a config file ("." for a bare file name).
pub fn config_folder(path: &Path) -> PathBuf {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// `--jobs`: at least 1; default the number of cores.
pub fn worker_count(jobs: Option<usize>) -> anyhow::Result<usize> {
    match jobs {
        Some(0) => Err(bad_input(anyhow::anyhow!("--jobs must be at least 1"))),
        Some(n) => Ok(n),
        None => Ok(std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)),
    }
}

/// Runs a sweep, a bad config or dataset reported as bad input (exit 3).
pub fn run_sweep_reporting(
    config: &BenchConfig,
    config_dir: &Path,
    options: &SweepOptions,
) -> anyhow::Result<SweepOutcome> {
    run_sweep_reporting_with(config, config_dir, options, None)
}

/// [`run_sweep_reporting`], with the jobs `probe` selects also measured alone for memory.
pub fn run_sweep_reporting_with(
    config: &BenchConfig,
    config_dir: &Path,
    options: &SweepOptions,
    probe: Option<&MemoryProbe>,
) -> anyhow::Result<SweepOutcome> {
    run_sweep_with(config, config_dir, options, probe).map_err(|e| match e {
        HarnessError::Input(m) => bad_input(anyhow::anyhow!(m)),
        HarnessError::Failure(m) => anyhow::anyhow!(m),
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (config, config_dir) = load_bench_config(&args.config)?;
    let options = args.control.options(args.out.clone())?;
    let jobs = options.jobs;
    let outcome = run_sweep_reporting(&config, &config_dir, &options)?;
    println!(
        "sweep      {}: {} jobs ({} resumed, {} run, {} failed) in {:.1} s with {jobs} worker(s), {} timing",
        config.name,
        outcome.planned,
        outcome.skipped,
        outcome.ran,
        outcome.failed.len(),
        outcome.wall_s,
        if args.control.exclusive_timing { "exclusive" } else { "concurrent" }
    );
    println!(
        "records    {}",
        outcome.out_dir.join("records.jsonl").display()
    );
    println!(
        "summary    {}",
        outcome.out_dir.join("summary.json").display()
    );
    println!(
        "csv        {}",
        outcome.out_dir.join("summary.csv").display()
    );
    if let Some((id, e)) = outcome.failed.first() {
        anyhow::bail!(
            "{} job(s) failed (first: {id}: {e}); --resume retries them",
            outcome.failed.len()
        );
    }
    Ok(())
}
