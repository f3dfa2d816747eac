use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_config::BenchConfig;
use vo_harness::isolated::MemoryProbe;
use vo_harness::run_folder::{check_run_folder, merge_run, PlanFile};
use vo_harness::shard::ShardSpec;
use vo_harness::sweep::{
    plan_config, run_sweep_with, HarnessError, MemoryBudget, SweepOptions, SweepOutcome,
};

use crate::exit::{bad_input, coded, EXIT_BAD_SHARD, EXIT_FOREIGN_RUN, EXIT_INCOMPLETE};

#[derive(clap::Args)]
pub struct Args {
    /// Benchmark configuration (JSON, e.g. bench-configs/default.json). Relative paths in it
    /// are resolved against the file's folder.
    pub config: PathBuf,
    #[command(flatten)]
    pub control: RunControl,
    #[command(flatten)]
    pub sharding: ShardControl,
    /// Also measure Table 7's jobs alone for their memory, as `reproduce` does (its cluster
    /// tasks pass this).
    #[arg(long, hide = true)]
    pub isolate_table7_memory: bool,
    /// Run folder (default: the config's `output`, or ../results/NAME beside the config).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// List the planned jobs (id, kind, dataset, frames, detector, descriptor, resolution,
    /// degradation, predicted cost) and run nothing.
    #[arg(long, conflicts_with_all = ["merge", "shard"])]
    pub plan: bool,
    /// With --plan: the plan as JSON (the run folder's plan.json format).
    #[arg(long, requires = "plan")]
    pub json: bool,
    /// With --plan: split it into N shards and print each shard's predicted load and the
    /// makespan against the ideal, sum / N.
    #[arg(long, value_name = "N", requires = "plan")]
    pub shards: Option<usize>,
    /// Merge a run folder filled by cluster tasks: check every planned job has a record, then
    /// write records.jsonl and the summaries (exit 6, listing them, if any are missing).
    #[arg(long, conflicts_with = "shard")]
    pub merge: bool,
}

/// Which part of a plan a task runs and how its shards are balanced: the flags `sweep` and
/// the cluster tasks share.
#[derive(clap::Args, Clone, Default)]
pub struct ShardControl {
    /// Run only shard K of N (0 ≤ K < N), one task of a cluster run. Default inside a Slurm
    /// array job: SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Records of an earlier run (records.jsonl) to fit the cost model that balances shards.
    #[arg(long, value_name = "RECORDS")]
    pub costs: Option<PathBuf>,
    /// VO jobs write a checkpoint every N frames under the run folder's checkpoints/ and
    /// continue from it when run again (default: 100 in a shard, 0 = never otherwise).
    #[arg(long, value_name = "N")]
    pub checkpoint_every: Option<usize>,
}

/// Frames between a cluster task's VO checkpoints: a kill loses at most this many frames of
/// work (a checkpoint holds every record so far, so writing it each frame costs quadratic
/// time on a 4 541-frame sequence).
pub const SHARD_CHECKPOINT_EVERY: usize = 100;

impl ShardControl {
    /// The shard: `--shard`, else Slurm's array variables, else none.
    pub fn shard(&self) -> anyhow::Result<Option<ShardSpec>> {
        match &self.shard {
            Some(text) => text
                .parse::<ShardSpec>()
                .map(Some)
                .map_err(|e| coded(EXIT_BAD_SHARD, anyhow::anyhow!("--shard: {e}"))),
            None => ShardSpec::from_slurm_env().map_err(|e| coded(EXIT_BAD_SHARD, e)),
        }
    }

    /// `options` with this task's shard, cost model and checkpoints.
    pub fn apply(&self, mut options: SweepOptions) -> anyhow::Result<SweepOptions> {
        options.shard = self.shard()?;
        options.costs = self.costs.clone();
        options.checkpoint_every = self.checkpoint_every.unwrap_or(if options.shard.is_some() {
            SHARD_CHECKPOINT_EVERY
        } else {
            0
        });
        Ok(options)
    }
}

/// How a sweep is run: the flags `sweep` and `reproduce` share.
#[derive(clap::Args)]
pub struct RunControl {
    /// Parallel jobs (worker threads, OpenCV at one thread each). Default: the number of cores.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Continue an interrupted run: skip the jobs whose records exist in the run folder.
    #[arg(long)]
    pub resume: bool,
    /// Time measurements one at a time, so concurrency does not inflate them.
    #[arg(long)]
    pub exclusive_timing: bool,
    /// Memory for extractions shared between VO jobs that read the same images with the same
    /// detector (the trials of a unit), in MB; 0 computes every extraction. Default: 512.
    #[arg(long, value_name = "MB")]
    pub extraction_cache_mb: Option<usize>,
    /// Memory the run may use (6G, 512M, 1.5GiB; `none` for no limit): a job starts only
    /// while the running jobs' predicted memory and its own fit beside the process and the
    /// extraction cache. Default: 75 % of the available memory (MemAvailable, or the cgroup's
    /// limit where lower, as in a Slurm task).
    #[arg(long, value_name = "SIZE")]
    pub memory_budget: Option<String>,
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
            extraction_cache_mb: self.extraction_cache_mb,
            memory_budget: memory_budget(self.memory_budget.as_deref())?,
            ..SweepOptions::default()
        })
    }
}

/// `--memory-budget`: the size given, `none`, or the machine's default.
pub fn memory_budget(flag: Option<&str>) -> anyhow::Result<Option<MemoryBudget>> {
    let budget = match flag {
        Some(t) if t.trim().eq_ignore_ascii_case("none") => return Ok(None),
        Some(t) => MemoryBudget::given(t),
        None => MemoryBudget::default_here(),
    };
    budget
        .map(Some)
        .map_err(|e| bad_input(anyhow::anyhow!("--memory-budget: {e}")))
}

/// The memory budget's line of a sweep's summary, when it had one.
pub fn print_memory(outcome: &SweepOutcome) {
    let Some(m) = &outcome.memory else {
        return;
    };
    println!(
        "memory     budget {:.2} GiB ({}): {:.2} GiB for jobs beside the process ({:.2} GiB) and the extraction cache ({:.2} GiB); largest predicted together {:.2} GiB{}",
        m.budget.total_mb / 1024.0,
        m.budget.source,
        m.jobs_mb / 1024.0,
        m.process_mb / 1024.0,
        m.extraction_cache_mb / 1024.0,
        m.largest_concurrent_mb / 1024.0,
        match m.ran_alone.len() {
            0 => String::new(),
            n => format!("; {n} job(s) above it ran alone"),
        }
    );
}

/// The extraction cache's line of a sweep's summary, when it kept one.
pub fn print_extraction_cache(outcome: &SweepOutcome) {
    if let Some(c) = &outcome.extraction_cache {
        println!(
            "extraction {} frames shared between jobs, {} computed; {:.1} MB held at the end",
            c.hits,
            c.misses,
            c.bytes as f64 / (1 << 20) as f64
        );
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
    run_sweep_with(config, config_dir, options, probe).map_err(harness_error)
}

/// A harness error with its exit code.
pub fn harness_error(e: HarnessError) -> anyhow::Error {
    match e {
        e @ HarnessError::ForeignRun { .. } => coded(EXIT_FOREIGN_RUN, e),
        e @ HarnessError::Incomplete { .. } => coded(EXIT_INCOMPLETE, e),
        e if e.is_bad_input() => bad_input(e),
        e => e.into(),
    }
}

/// The run folder of `args`.
fn out_dir(args: &Args, config: &BenchConfig, config_dir: &Path) -> PathBuf {
    args.out
        .clone()
        .unwrap_or_else(|| vo_harness::sweep::default_out_dir(config, config_dir))
}

/// Prints a plan: a line per job, then the balance over `shards` when given.
pub fn print_plan(plan: &PlanFile, shards: Option<usize>) {
    println!(
        "plan       {}: {} jobs, {:.0} s predicted in all, largest job {:.0} MB (costs: {})",
        plan.run,
        plan.jobs.len(),
        plan.jobs.iter().map(|j| j.cost_s).sum::<f64>(),
        plan.jobs.iter().map(|j| j.memory_mb).fold(0.0, f64::max),
        plan.costs
    );
    println!(
        "{:<16} {:<5} {:<10} {:>6} {:<6} {:<6} {:<10} {:<14} {:>9} {:>7} {:>5} setting",
        "id",
        "kind",
        "dataset",
        "frames",
        "det",
        "desc",
        "resolution",
        "degradation",
        "cost_s",
        "mem_mb",
        "shard"
    );
    for j in &plan.jobs {
        println!(
            "{:<16} {:<5} {:<10} {:>6} {:<6} {:<6} {:<10} {:<14} {:>9.3} {:>7.0} {:>5} {}",
            j.id,
            j.kind,
            j.dataset,
            j.frames,
            j.detector.to_string(),
            j.descriptor.to_string(),
            j.resolution,
            j.degradation,
            j.cost_s,
            j.memory_mb,
            j.shard.map(|s| s.to_string()).unwrap_or_else(|| "-".into()),
            j.setting.as_deref().unwrap_or("-")
        );
    }
    if let Some(n) = shards {
        let b = plan.balance(n);
        let memory = plan.shard_memory_mb();
        for (k, load) in b.loads_s.iter().enumerate() {
            let jobs = plan.jobs.iter().filter(|j| j.shard == Some(k)).count();
            println!(
                "shard {k:>4}  {jobs:>6} jobs  {load:>10.1} s predicted, largest job {:>6.0} MB",
                memory.get(k).copied().unwrap_or(0.0)
            );
        }
        println!(
            "balance    {n} shards: makespan {:.1} s, ideal (sum / N) {:.1} s: {:.3}×; largest job {:.1} s, so no split beats {:.1} s: {:.3}× that",
            b.makespan_s,
            b.ideal_s,
            b.ratio_to_ideal(),
            b.largest_job_s,
            b.bound_s,
            b.ratio_to_bound()
        );
        if plan.split_by_memory() {
            println!(
                "memory     the large-memory jobs share few shards (their tasks ask for more, the others for less), at {:.3}× the time-balanced split's makespan at most",
                vo_harness::shard::MEMORY_SPLIT_MAKESPAN_TOLERANCE
            );
        }
    }
}

/// `vobench merge DIR` and `sweep --merge`.
pub fn merge_and_report(dir: &Path) -> anyhow::Result<()> {
    let outcome = merge_run(dir).map_err(harness_error)?;
    println!(
        "merged     {} records into {}",
        outcome.records,
        dir.join("records.jsonl").display()
    );
    println!("summary    {}", dir.join("summary.json").display());
    println!("csv        {}", dir.join("summary.csv").display());
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (config, config_dir) = load_bench_config(&args.config)?;
    if args.plan {
        if args.shards == Some(0) {
            return Err(coded(
                EXIT_BAD_SHARD,
                anyhow::anyhow!("--shards must be at least 1"),
            ));
        }
        let plan = plan_config(
            &config,
            &config_dir,
            args.sharding.costs.as_deref(),
            args.shards,
            false,
        )
        .map_err(harness_error)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&plan)?);
        } else {
            print_plan(&plan, args.shards);
        }
        return Ok(());
    }
    if args.merge {
        let dir = out_dir(&args, &config, &config_dir);
        check_run_folder(&dir, &config).map_err(harness_error)?;
        return merge_and_report(&dir);
    }
    let options = args
        .sharding
        .apply(args.control.options(args.out.clone())?)?;
    let jobs = options.jobs;
    let probe = if args.isolate_table7_memory {
        Some(super::measure_memory::probe(
            crate::paper::tables::is_table7_job,
        )?)
    } else {
        None
    };
    let outcome = run_sweep_reporting_with(&config, &config_dir, &options, probe.as_ref())?;
    let share = match options.shard {
        Some(s) => format!(" shard {s}: {} of the", outcome.assigned),
        None => String::new(),
    };
    println!(
        "sweep      {}:{share} {} jobs ({} resumed, {} run, {} failed) in {:.1} s with {jobs} worker(s), {} timing",
        config.name,
        outcome.planned,
        outcome.skipped,
        outcome.ran,
        outcome.failed.len(),
        outcome.wall_s,
        if args.control.exclusive_timing { "exclusive" } else { "concurrent" }
    );
    print_extraction_cache(&outcome);
    print_memory(&outcome);
    if options.shard.is_some() {
        println!(
            "records    {} (merge them with `vobench merge {}` once every shard is done)",
            outcome.out_dir.join("jobs").display(),
            outcome.out_dir.display()
        );
        if let Some((id, e)) = outcome.failed.first() {
            anyhow::bail!(
                "{} job(s) failed (first: {id}: {e}); their failures are recorded beside the records, and a rerun retries them",
                outcome.failed.len()
            );
        }
        return Ok(());
    }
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
