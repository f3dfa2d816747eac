//! `vobench slurm submit|status`: a sweep as a Slurm array job on a cluster with a shared file
//! system. Slurm does the scheduling: each array task runs `vobench sweep --shard` (its shard
//! from `SLURM_ARRAY_TASK_ID`), and a merge job that depends on the array writes the records
//! and summaries, or lists the jobs without a record.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use vo_config::BenchConfig;
use vo_harness::run_folder::{check_run_folder, run_progress, write_run_files, PlanFile};
use vo_harness::sweep::plan_config;

use crate::exit::{bad_input, coded, EXIT_EMPTY_PLAN, EXIT_INCOMPLETE, EXIT_NO_SLURM};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: SlurmCommand,
}

#[derive(clap::Subcommand)]
pub enum SlurmCommand {
    /// Write an sbatch array script for a sweep config into DIR/slurm/ and submit it, with a
    /// merge job that runs after every task has ended.
    Submit(SubmitArgs),
    /// Jobs done, failed and missing per shard, from the records, and the Slurm jobs' states
    /// from squeue/sacct where they answer. Exit 6 while jobs are missing.
    Status(StatusArgs),
}

#[derive(clap::Args)]
pub struct SubmitArgs {
    /// Benchmark configuration (JSON), on the shared file system.
    pub config: PathBuf,
    /// Run folder, on the shared file system: every task writes its records here.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub flags: SubmitFlags,
}

/// The sbatch settings `slurm submit` and `reproduce --slurm` share.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct SubmitFlags {
    /// Array tasks (shards). Default: the number of jobs, at most 32.
    #[arg(long, value_name = "N")]
    pub tasks: Option<usize>,
    /// Tasks running at once (sbatch --array=0-(N-1)%M). Default: no limit.
    #[arg(long, value_name = "M")]
    pub max_running: Option<usize>,
    /// Slurm partition (sbatch --partition).
    #[arg(long, value_name = "P")]
    pub partition: Option<String>,
    /// Time limit of each task (sbatch --time), e.g. 02:00:00.
    #[arg(long, value_name = "HH:MM:SS")]
    pub time: Option<String>,
    /// Memory per CPU in MB (sbatch --mem-per-cpu).
    #[arg(long, value_name = "MB")]
    pub mem_per_cpu: Option<u64>,
    /// CPUs per task; each task runs as many sweep workers.
    #[arg(long, value_name = "C", default_value_t = 1)]
    pub cpus_per_task: usize,
    /// Records of an earlier run (records.jsonl) to balance the shards by (copied into the run
    /// folder, so every task reads the same figures).
    #[arg(long, value_name = "RECORDS")]
    pub costs: Option<PathBuf>,
    /// Print the scripts and the sbatch calls without submitting.
    #[arg(long)]
    pub dry_run: bool,
}

#[derive(clap::Args)]
pub struct StatusArgs {
    /// The run folder.
    pub dir: PathBuf,
}

/// Where a submission's files go, under the run folder.
pub const SLURM_DIR: &str = "slurm";
/// The default number of array tasks: enough to spread a sweep, few enough for a queue.
pub const DEFAULT_MAX_TASKS: usize = 32;

/// What was submitted (`DIR/slurm/submission.json`), for `slurm status`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SubmissionRecord {
    pub array_job: String,
    /// The arrays after the first, when shards ask for different memory (one array each).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more_array_jobs: Vec<String>,
    /// Each shard's memory request (MB), when vobench set it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shard_memory_mb: Vec<u64>,
    pub merge_job: String,
    pub tasks: usize,
    pub max_running: Option<usize>,
    pub submitted_unix_s: u64,
}

/// A sweep to submit: the command each array task runs (its shard from Slurm's variables) and
/// the command of the job that runs after all of them.
pub struct Submission<'a> {
    pub name: &'a str,
    /// The run folder the tasks fill (absolute).
    pub run_dir: &'a Path,
    /// Where the scripts, logs and submission record go (absolute).
    pub slurm_dir: &'a Path,
    pub config: &'a BenchConfig,
    pub plan: &'a PlanFile,
    pub task_command: Vec<String>,
    pub final_command: Vec<String>,
    pub flags: &'a SubmitFlags,
}

/// Where Slurm's commands find their configuration without `SLURM_CONF`: the packaged default
/// (Debian's older path too), and the copy a configless cluster's daemons cache.
const SLURM_CONF_DEFAULTS: [&str; 4] = [
    "/etc/slurm/slurm.conf",
    "/etc/slurm-llnl/slurm.conf",
    "/run/slurm/conf/slurm.conf",
    "/var/spool/slurmd/conf-cache/slurm.conf",
];

/// Checks that Slurm can be called: `sbatch` on PATH, and a configuration (`SLURM_CONF`, or
/// the default file a cluster's nodes carry).
pub fn check_slurm() -> anyhow::Result<()> {
    if find_on_path("sbatch").is_none() {
        return Err(coded(
            EXIT_NO_SLURM,
            anyhow::anyhow!(
                "sbatch not found on PATH: run this on a Slurm login node (or install \
                 slurm-client); --dry-run prints the scripts without it"
            ),
        ));
    }
    let configured = std::env::var_os("SLURM_CONF").is_some_and(|v| !v.is_empty())
        || SLURM_CONF_DEFAULTS.iter().any(|p| Path::new(p).is_file());
    if !configured {
        return Err(coded(
            EXIT_NO_SLURM,
            anyhow::anyhow!(
                "SLURM_CONF is unset and there is no /etc/slurm/slurm.conf: Slurm's commands \
                 would not find the cluster (set SLURM_CONF to its slurm.conf)"
            ),
        ));
    }
    Ok(())
}

fn find_on_path(program: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH")?)
        .map(|dir| dir.join(program))
        .find(|p| p.is_file())
}

/// `--time`: minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS (sbatch's forms).
fn check_time(time: &str) -> anyhow::Result<()> {
    let (days, rest) = match time.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, time),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    let numeric = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_digit());
    let ok = days.is_none_or(numeric) && parts.len() <= 3 && parts.iter().all(|p| numeric(p));
    if ok {
        Ok(())
    } else {
        Err(bad_input(anyhow::anyhow!(
            "--time {time:?}: expected HH:MM:SS (or sbatch's MM, MM:SS, D-HH:MM:SS)"
        )))
    }
}

/// A word for a bash script: single-quoted unless plainly safe.
fn shell_word(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+%@".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn command_line(argv: &[String]) -> String {
    argv.iter()
        .map(|a| shell_word(a))
        .collect::<Vec<_>>()
        .join(" ")
}

fn sbatch_header(flags: &SubmitFlags, lines: &mut Vec<String>) {
    if let Some(p) = &flags.partition {
        lines.push(format!("#SBATCH --partition={}", shell_word(p)));
    }
    if let Some(t) = &flags.time {
        lines.push(format!("#SBATCH --time={t}"));
    }
    if let Some(m) = flags.mem_per_cpu {
        lines.push(format!("#SBATCH --mem-per-cpu={m}"));
    }
}

/// What a task needs beside its largest job (MB): the program, OpenCV and XFeat's weights,
/// the datasets' index, the extraction cache's default 512 MB.
pub const TASK_BASE_MB: f64 = 1024.0;
/// A task's request over its largest predicted job: predictions are envelopes of measured
/// jobs, and another image can need more.
pub const TASK_MARGIN_SHARE: f64 = 0.25;
/// Memory requests are rounded up to a multiple of this (MB), so that shards of similar need
/// share one array.
pub const TASK_MEMORY_STEP_MB: u64 = 512;

/// The memory a task asks for (MB) when its largest predicted job needs `largest_mb`: that job
/// with the margin, and the task's base, within the share of its memory (cgroup) limit the
/// task's sweep budgets for by default.
pub fn task_memory_request_mb(largest_mb: f64) -> u64 {
    let mb = (largest_mb.max(0.0) * (1.0 + TASK_MARGIN_SHARE) + TASK_BASE_MB)
        / vo_harness::budget::DEFAULT_BUDGET_SHARE;
    (mb / TASK_MEMORY_STEP_MB as f64).ceil() as u64 * TASK_MEMORY_STEP_MB
}

/// Shard indices as sbatch's `--array` list: `0-2,5,7-9`.
fn index_list(indices: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        let mut end = start;
        while k + 1 < indices.len() && indices[k + 1] == end + 1 {
            k += 1;
            end = indices[k];
        }
        parts.push(if end > start {
            format!("{start}-{end}")
        } else {
            start.to_string()
        });
        k += 1;
    }
    parts.join(",")
}

/// One array of a submission: the shards that ask for the same memory.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskArray {
    /// Its shards.
    pub shards: Vec<usize>,
    /// What each of its tasks asks for (MB, sbatch --mem), when vobench sets it.
    pub memory_mb: Option<u64>,
}

/// The arrays a plan is submitted as: with `--mem-per-cpu` one array of every shard (after
/// checking each shard's largest job fits it); else one array per memory request, each shard
/// asking for its largest predicted job plus the margin.
pub fn task_arrays(plan: &PlanFile, flags: &SubmitFlags) -> anyhow::Result<Vec<TaskArray>> {
    let tasks = plan.shards.unwrap_or(1);
    let largest = plan.shard_memory_mb();
    let largest_of = |k: usize| largest.get(k).copied().unwrap_or(0.0);
    if let Some(per_cpu) = flags.mem_per_cpu {
        let limit = per_cpu as f64 * flags.cpus_per_task as f64;
        let short: Vec<String> = (0..tasks)
            .filter(|&k| largest_of(k) + TASK_BASE_MB > limit)
            .map(|k| {
                let job = plan
                    .jobs
                    .iter()
                    .filter(|j| j.shard == Some(k))
                    .max_by(|a, b| a.memory_mb.total_cmp(&b.memory_mb));
                format!(
                    "shard {k} (its largest job {}: {} {} at {}, {:.0} MB predicted)",
                    job.map_or("-", |j| j.id.as_str()),
                    job.map_or(String::new(), |j| j.detector.to_string()),
                    job.map_or("", |j| j.kind.as_str()),
                    job.map_or("", |j| j.resolution.as_str()),
                    largest_of(k)
                )
            })
            .collect();
        if !short.is_empty() {
            return Err(bad_input(anyhow::anyhow!(
                "--mem-per-cpu {per_cpu} gives each task {limit:.0} MB, less than {} need \
                 beside the {TASK_BASE_MB:.0} MB a task holds: {}. Give more, or leave \
                 --mem-per-cpu out and each task asks for what its shard needs",
                if short.len() == 1 {
                    "this shard's largest job would"
                } else {
                    "these shards' largest jobs would"
                },
                short.join("; ")
            )));
        }
        return Ok(vec![TaskArray {
            shards: (0..tasks).collect(),
            memory_mb: None,
        }]);
    }
    let mut by_request: std::collections::BTreeMap<u64, Vec<usize>> = Default::default();
    for k in 0..tasks {
        by_request
            .entry(task_memory_request_mb(largest_of(k)))
            .or_default()
            .push(k);
    }
    // The largest requests first: those tasks wait longest for a node.
    Ok(by_request
        .into_iter()
        .rev()
        .map(|(mb, shards)| TaskArray {
            shards,
            memory_mb: Some(mb),
        })
        .collect())
}

/// The array scripts (one per [`TaskArray`]) and the merge script.
fn scripts(s: &Submission, tasks: usize, arrays: &[TaskArray]) -> (Vec<String>, String) {
    let logs = s.slurm_dir.join("logs");
    let throttle = s
        .flags
        .max_running
        .map(|m| format!("%{m}"))
        .unwrap_or_default();
    let array_script = |a: &TaskArray| {
        let mut lines = vec![
            "#!/bin/bash".to_string(),
            format!(
                "#SBATCH --job-name={}",
                shell_word(&format!("vobench-{}", s.name))
            ),
            format!("#SBATCH --array={}{throttle}", index_list(&a.shards)),
            format!("#SBATCH --cpus-per-task={}", s.flags.cpus_per_task),
            format!(
                "#SBATCH --output={}",
                shell_word(&logs.join("task-%A_%a.out").display().to_string())
            ),
            // A requeued task (preemption, scontrol requeue) appends to its log and continues:
            // jobs with a record are skipped, a VO job resumes from its checkpoint.
            "#SBATCH --open-mode=append".to_string(),
            "#SBATCH --requeue".to_string(),
        ];
        sbatch_header(s.flags, &mut lines);
        if let Some(mb) = a.memory_mb {
            lines.push(format!("#SBATCH --mem={mb}"));
        }
        // The task index is the shard's (arrays of other memory hold the other shards). The
        // task's sweep budgets by default for a share of its cgroup's limit, which is what it
        // asked for (or what a rerun with more gives it).
        let exec = format!(
            "exec {} --shard \"$SLURM_ARRAY_TASK_ID/{tasks}\"",
            command_line(&s.task_command)
        );
        lines.extend([
            String::new(),
            format!(
                "# Written by vobench slurm submit: shard $SLURM_ARRAY_TASK_ID of {tasks} of {}{}.",
                s.run_dir.display(),
                a.memory_mb
                    .map(|mb| format!(", asking {mb} MB for its largest predicted job and the margin"))
                    .unwrap_or_default()
            ),
            "set -eu".to_string(),
            "echo \"vobench task $SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_TASK_COUNT on $(hostname), restart ${SLURM_RESTART_COUNT:-0}, $(date -Is)\"".to_string(),
            exec,
        ]);
        lines.join("\n") + "\n"
    };
    let mut merge = vec![
        "#!/bin/bash".to_string(),
        format!(
            "#SBATCH --job-name={}",
            shell_word(&format!("vobench-{}-merge", s.name))
        ),
        "#SBATCH --cpus-per-task=1".to_string(),
        format!(
            "#SBATCH --output={}",
            shell_word(&logs.join("merge-%j.out").display().to_string())
        ),
    ];
    sbatch_header(s.flags, &mut merge);
    merge.extend([
        String::new(),
        "# Runs after every array task has ended (afterany): lists the jobs without a record, \
         or writes records.jsonl and the summaries."
            .to_string(),
        "set -eu".to_string(),
        format!("exec {}", command_line(&s.final_command)),
    ]);
    (
        arrays.iter().map(array_script).collect(),
        merge.join("\n") + "\n",
    )
}

/// The job id `sbatch --parsable` printed (`id` or `id;cluster`).
fn parse_job_id(stdout: &str) -> Option<String> {
    let id = stdout.trim().split(';').next()?.trim();
    (!id.is_empty() && id.chars().all(|c| c.is_ascii_digit())).then(|| id.to_string())
}

fn sbatch(args: &[String], script: &Path) -> anyhow::Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .context("running sbatch")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        anyhow::bail!(
            "sbatch {} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    parse_job_id(&stdout)
        .ok_or_else(|| anyhow::anyhow!("sbatch printed no job id: {:?}", stdout.trim()))
}

/// The number of tasks a plan is split into.
pub fn task_count(flags: &SubmitFlags, plan: &PlanFile) -> anyhow::Result<usize> {
    match flags.tasks {
        Some(0) => Err(bad_input(anyhow::anyhow!("--tasks must be at least 1"))),
        Some(n) => Ok(n.min(plan.jobs.len()).max(1)),
        None => Ok(plan.jobs.len().clamp(1, DEFAULT_MAX_TASKS)),
    }
}

/// Checks the flags before anything is planned or submitted.
pub fn check_flags(flags: &SubmitFlags) -> anyhow::Result<()> {
    if flags.cpus_per_task == 0 {
        return Err(bad_input(anyhow::anyhow!(
            "--cpus-per-task must be at least 1"
        )));
    }
    if flags.max_running == Some(0) {
        return Err(bad_input(anyhow::anyhow!(
            "--max-running must be at least 1"
        )));
    }
    if let Some(t) = &flags.time {
        check_time(t)?;
    }
    if !flags.dry_run {
        check_slurm()?;
    }
    Ok(())
}

/// Writes the run folder's files and the scripts, then submits the array and the job after it
/// (or prints them, with --dry-run).
pub fn submit(s: &Submission) -> anyhow::Result<()> {
    if s.plan.jobs.is_empty() {
        return Err(coded(
            EXIT_EMPTY_PLAN,
            anyhow::anyhow!("the plan of {:?} has no jobs: nothing to submit", s.name),
        ));
    }
    let tasks = s.plan.shards.unwrap_or(1);
    let arrays = task_arrays(s.plan, s.flags)?;
    let (array_scripts, merge) = scripts(s, tasks, &arrays);
    let array_paths: Vec<PathBuf> = (0..arrays.len())
        .map(|k| match k {
            0 => s.slurm_dir.join("array.sbatch"),
            k => s.slurm_dir.join(format!("array-{}.sbatch", k + 1)),
        })
        .collect();
    let merge_path = s.slurm_dir.join("merge.sbatch");
    let balance = s.plan.balance(tasks);
    let memory = s.plan.shard_memory_mb();
    // Printed once everything is submitted: a reader that closes the pipe early (`| head`)
    // must not stop the submission between the array and its merge job.
    let mut plan_lines = vec![format!(
        "plan       {}: {} jobs in {tasks} tasks, {:.0} s predicted in all; largest task {:.1} s ({:.2}× sum / N; costs: {})",
        s.name,
        s.plan.jobs.len(),
        balance.total_s,
        balance.makespan_s,
        balance.ratio_to_ideal(),
        s.plan.costs
    )];
    for a in &arrays {
        let largest = a
            .shards
            .iter()
            .map(|&k| memory.get(k).copied().unwrap_or(0.0))
            .fold(0.0, f64::max);
        plan_lines.push(match a.memory_mb {
            Some(mb) => format!(
                "memory     shards {}: largest predicted job {largest:.0} MB, each task asks {mb} MB ((× {} + {TASK_BASE_MB:.0} MB) / {}, rounded up to {TASK_MEMORY_STEP_MB} MB)",
                index_list(&a.shards),
                1.0 + TASK_MARGIN_SHARE,
                vo_harness::budget::DEFAULT_BUDGET_SHARE
            ),
            None => format!(
                "memory     shards {}: largest predicted job {largest:.0} MB, within --mem-per-cpu",
                index_list(&a.shards)
            ),
        });
    }
    if s.flags.dry_run {
        // Per task: what a dry run is for.
        for k in 0..tasks {
            let jobs = s.plan.jobs.iter().filter(|j| j.shard == Some(k)).count();
            let asks = arrays
                .iter()
                .find(|a| a.shards.contains(&k))
                .and_then(|a| a.memory_mb)
                .map_or_else(
                    || "within --mem-per-cpu".to_string(),
                    |mb| format!("asks {mb} MB"),
                );
            plan_lines.push(format!(
                "task {k:>4}  {jobs:>6} jobs  {:>10.1} s predicted, largest job {:>6.0} MB, {asks}",
                balance.loads_s.get(k).copied().unwrap_or(0.0),
                memory.get(k).copied().unwrap_or(0.0)
            ));
        }
    }
    let plan_text = plan_lines.join("\n");
    let dependency = |ids: &[String]| format!("--dependency=afterany:{}", ids.join(":"));
    if s.flags.dry_run {
        println!("{plan_text}");
        for (path, script) in array_paths.iter().zip(&array_scripts) {
            println!("--- {} ---\n{script}", path.display());
        }
        println!("--- {} ---\n{merge}", merge_path.display());
        for path in &array_paths {
            println!("would run: sbatch --parsable {}", path.display());
        }
        println!(
            "would run: sbatch --parsable {} {}",
            dependency(&vec!["<array job>".to_string(); arrays.len()]),
            merge_path.display()
        );
        return Ok(());
    }
    for dir in [s.run_dir.to_path_buf(), s.slurm_dir.join("logs")] {
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    write_run_files(s.run_dir, s.config, s.plan).map_err(super::sweep::harness_error)?;
    for (path, script) in array_paths.iter().zip(&array_scripts) {
        vo_dataset::write_atomic(path, script.as_bytes())?;
    }
    vo_dataset::write_atomic(&merge_path, merge.as_bytes())?;
    let mut array_jobs: Vec<String> = Vec::new();
    for path in &array_paths {
        let id = sbatch(&[], path).map_err(|e| match array_jobs.is_empty() {
            true => e,
            false => e.context(format!(
                "arrays {} are submitted; cancel them with scancel {}",
                array_jobs.join(", "),
                array_jobs.join(" ")
            )),
        })?;
        array_jobs.push(id);
    }
    let merge_job = sbatch(&[dependency(&array_jobs)], &merge_path).with_context(|| {
        format!(
            "the array jobs {} are submitted; cancel them with scancel {}, or merge by hand",
            array_jobs.join(", "),
            array_jobs.join(" ")
        )
    })?;
    let record = SubmissionRecord {
        array_job: array_jobs[0].clone(),
        more_array_jobs: array_jobs[1..].to_vec(),
        shard_memory_mb: (0..tasks)
            .map(|k| {
                arrays
                    .iter()
                    .find(|a| a.shards.contains(&k))
                    .and_then(|a| a.memory_mb)
                    .unwrap_or(0)
            })
            .collect(),
        merge_job: merge_job.clone(),
        tasks,
        max_running: s.flags.max_running,
        submitted_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
    };
    vo_dataset::write_atomic(
        &s.slurm_dir.join("submission.json"),
        &serde_json::to_vec_pretty(&record)?,
    )?;
    println!("{plan_text}");
    for ((id, path), a) in array_jobs.iter().zip(&array_paths).zip(&arrays) {
        println!(
            "array job  {id} ({} tasks, shards {}: {})",
            a.shards.len(),
            index_list(&a.shards),
            path.display()
        );
    }
    println!(
        "merge job  {merge_job} (after every task: {})",
        merge_path.display()
    );
    println!("logs       {}", s.slurm_dir.join("logs").display());
    println!("status     vobench slurm status {}", s.run_dir.display());
    Ok(())
}

/// The absolute form of a path (the tasks run elsewhere, from another folder).
pub fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("resolving {}", p.display()))
}

/// This executable, which the tasks run (on a shared file system, as the run folder).
pub fn this_program() -> anyhow::Result<String> {
    Ok(std::env::current_exe()
        .context("finding the vobench executable")?
        .display()
        .to_string())
}

/// The cost model's records copied into the submission's folder, so that every task (and a
/// requeued one, after the original file changed) balances with the same figures.
pub fn frozen_costs(flags: &SubmitFlags, slurm_dir: &Path) -> anyhow::Result<Option<PathBuf>> {
    match &flags.costs {
        Some(c) if !flags.dry_run => {
            std::fs::create_dir_all(slurm_dir)
                .with_context(|| format!("creating {}", slurm_dir.display()))?;
            let copy = slurm_dir.join("costs.jsonl");
            let bytes = std::fs::read(c)
                .with_context(|| format!("reading {}", c.display()))
                .map_err(bad_input)?;
            vo_dataset::write_atomic(&copy, &bytes)?;
            Ok(Some(copy))
        }
        other => Ok(other.clone()),
    }
}

/// What each array task runs: its shard of the sweep (the shard from Slurm's variables).
pub fn sweep_task_command(
    config: &Path,
    run_dir: &Path,
    flags: &SubmitFlags,
    costs: Option<&Path>,
) -> anyhow::Result<Vec<String>> {
    let mut command = vec![
        this_program()?,
        "sweep".into(),
        config.display().to_string(),
        "--out".into(),
        run_dir.display().to_string(),
        "--jobs".into(),
        flags.cpus_per_task.to_string(),
    ];
    if let Some(c) = costs {
        command.extend(["--costs".into(), absolute(c)?.display().to_string()]);
    }
    Ok(command)
}

fn run_submit(args: SubmitArgs) -> anyhow::Result<()> {
    check_flags(&args.flags)?;
    let config_path = absolute(&args.config)?;
    let (config, config_dir) = super::sweep::load_bench_config(&config_path)?;
    let run_dir = absolute(&args.out)?;
    check_run_folder(&run_dir, &config).map_err(super::sweep::harness_error)?;
    let slurm_dir = run_dir.join(SLURM_DIR);
    let plan = plan_config(
        &config,
        &config_dir,
        args.flags.costs.as_deref(),
        None,
        true,
    )
    .map_err(super::sweep::harness_error)?;
    if plan.jobs.is_empty() {
        return Err(coded(
            EXIT_EMPTY_PLAN,
            anyhow::anyhow!(
                "the plan of {:?} has no jobs: nothing to submit",
                config.name
            ),
        ));
    }
    let tasks = task_count(&args.flags, &plan)?;
    let plan = plan.split(tasks);
    let costs = frozen_costs(&args.flags, &slurm_dir)?;
    let task_command = sweep_task_command(&config_path, &run_dir, &args.flags, costs.as_deref())?;
    let final_command = vec![
        this_program()?,
        "merge".into(),
        run_dir.display().to_string(),
    ];
    submit(&Submission {
        name: &config.name,
        run_dir: &run_dir,
        slurm_dir: &slurm_dir,
        config: &config,
        plan: &plan,
        task_command,
        final_command,
        flags: &args.flags,
    })
}

/// A Slurm command's output, or why there is none (not installed, no accounting, …).
fn query(program: &str, args: &[&str]) -> Result<String, String> {
    if find_on_path(program).is_none() {
        return Err(format!("{program} not found"));
    }
    let out = Command::new(program)
        .args(args)
        .output()
        .map_err(|e| format!("{program}: {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).trim().to_string())
    }
}

fn run_status(args: StatusArgs) -> anyhow::Result<()> {
    let progress = run_progress(&args.dir).map_err(super::sweep::harness_error)?;
    let plan = &progress.plan;
    let shards = plan.shards.unwrap_or(1);
    println!(
        "run        {} in {}: {} planned, {} done, {} without a record ({} failed)",
        plan.run,
        args.dir.display(),
        plan.jobs.len(),
        progress.done.len(),
        progress.missing.len(),
        progress
            .missing
            .iter()
            .filter(|m| m.failure.is_some())
            .count()
    );
    println!(
        "{:>5} {:>8} {:>8} {:>8} {:>8}",
        "shard", "planned", "done", "failed", "missing"
    );
    for k in 0..shards {
        let of_shard = |s: Option<usize>| s.unwrap_or(0) == k;
        let planned = plan.jobs.iter().filter(|j| of_shard(j.shard)).count();
        let failed = progress
            .missing
            .iter()
            .filter(|m| of_shard(m.shard) && m.failure.is_some())
            .count();
        let missing = progress
            .missing
            .iter()
            .filter(|m| of_shard(m.shard))
            .count();
        println!(
            "{k:>5} {planned:>8} {:>8} {failed:>8} {:>8}",
            planned - missing,
            missing - failed
        );
    }
    for m in progress
        .missing
        .iter()
        .filter(|m| m.failure.is_some())
        .take(20)
    {
        println!("failed     {m}");
    }
    let submission: Option<SubmissionRecord> =
        std::fs::read_to_string(args.dir.join(SLURM_DIR).join("submission.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
    if let Some(s) = &submission {
        let arrays: Vec<&str> = std::iter::once(s.array_job.as_str())
            .chain(s.more_array_jobs.iter().map(String::as_str))
            .collect();
        let ids = format!("{},{}", arrays.join(","), s.merge_job);
        match query("squeue", &["-h", "-j", &ids, "-o", "%i %T %M %R"]) {
            Ok(text) if text.trim().is_empty() => {
                println!("squeue     jobs {ids}: none queued or running")
            }
            Ok(text) => {
                for line in text.lines() {
                    println!("squeue     {line}");
                }
            }
            Err(why) => println!("squeue     unavailable: {why}"),
        }
        match query(
            "sacct",
            &["-n", "-P", "-X", "-j", &ids, "-o", "JobID,State,ExitCode"],
        ) {
            Ok(text) => {
                for line in text.lines().filter(|l| !l.trim().is_empty()) {
                    println!("sacct      {line}");
                }
                for (task, shard) in out_of_memory_tasks(&text, &arrays) {
                    print_out_of_memory(&task, shard, s, &progress, &args.dir);
                }
            }
            Err(why) => println!(
                "sacct      unavailable: {}",
                why.lines().next().unwrap_or("")
            ),
        }
    }
    if progress.missing.is_empty() {
        Ok(())
    } else {
        Err(coded(
            EXIT_INCOMPLETE,
            anyhow::anyhow!(
                "{} of {} planned jobs have no record yet",
                progress.missing.len(),
                plan.jobs.len()
            ),
        ))
    }
}

/// The array tasks sacct says Slurm killed for memory (state `OUT_OF_MEMORY`), with their
/// shard (a task's array index is its shard): `JobID|State|ExitCode` lines, as `sacct -n -P
/// -X -o JobID,State,ExitCode` prints them, of the jobs `arrays`.
pub fn out_of_memory_tasks(sacct: &str, arrays: &[&str]) -> Vec<(String, usize)> {
    sacct
        .lines()
        .filter_map(|line| {
            let mut fields = line.trim().split('|');
            let (task, state) = (fields.next()?, fields.next()?);
            if !state.trim().starts_with("OUT_OF_ME") {
                return None;
            }
            let (array, index) = task.split_once('_')?;
            let shard = index.parse().ok()?;
            arrays.contains(&array).then(|| (task.to_string(), shard))
        })
        .collect()
}

/// A task killed for memory: what it asked for, its jobs without a record, and how to run
/// them again with more memory.
fn print_out_of_memory(
    task: &str,
    shard: usize,
    s: &SubmissionRecord,
    progress: &vo_harness::run_folder::RunProgress,
    dir: &Path,
) {
    let asked = s.shard_memory_mb.get(shard).copied().filter(|&mb| mb > 0);
    let jobs: Vec<&str> = progress
        .missing
        .iter()
        .filter(|m| m.shard == Some(shard))
        .map(|m| m.id.as_str())
        .collect();
    println!(
        "out of memory  task {task} (shard {shard}{}) was killed by Slurm for memory; {} of its jobs have no record: {}",
        asked.map(|mb| format!(", which asked {mb} MB")).unwrap_or_default(),
        jobs.len(),
        if jobs.is_empty() { "-".to_string() } else { jobs.join(" ") }
    );
    let script = dir.join(SLURM_DIR).join("array.sbatch");
    println!(
        "rerun          sbatch --array={shard} --mem={} {} (jobs with a record are skipped), then vobench merge {}",
        asked.map_or(8192, |mb| mb * 2),
        script.display(),
        dir.display()
    );
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        SlurmCommand::Submit(a) => run_submit(a),
        SlurmCommand::Status(a) => run_status(a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_memory_tasks_are_found_in_sacct_with_their_shard() {
        let sacct = "41_0|COMPLETED|0:0\n41_3|OUT_OF_MEMORY|0:125\n42_5|OUT_OF_ME+|0:125\n\
                     43|OUT_OF_MEMORY|0:125\n99_1|OUT_OF_MEMORY|0:125\n41_2|FAILED|1:0\n";
        assert_eq!(
            out_of_memory_tasks(sacct, &["41", "42"]),
            [("41_3".to_string(), 3), ("42_5".to_string(), 5)]
        );
        assert!(out_of_memory_tasks("", &["41"]).is_empty());
    }

    #[test]
    fn shards_are_listed_as_sbatch_array_ranges() {
        assert_eq!(index_list(&[0, 1, 2]), "0-2");
        assert_eq!(index_list(&[0, 1, 2, 5, 7, 8, 9]), "0-2,5,7-9");
        assert_eq!(index_list(&[4]), "4");
        assert_eq!(index_list(&[]), "");
    }

    #[test]
    fn a_task_asks_for_its_largest_job_with_the_margin_in_whole_steps() {
        // 1 024 / 0.75 = 1 365 → 1 536.
        assert_eq!(task_memory_request_mb(0.0), 1536);
        // (4 500 MB × 1.25 + 1 024) / 0.75 = 8 865 → 9 216.
        assert_eq!(task_memory_request_mb(4500.0), 9216);
        let r = task_memory_request_mb(1234.5);
        assert_eq!(r % TASK_MEMORY_STEP_MB, 0);
        // The task's default budget, less its base, holds the job with its margin.
        assert!(r as f64 * 0.75 - TASK_BASE_MB >= 1234.5 * 1.25);
    }

    #[test]
    fn script_words_are_quoted_where_needed() {
        assert_eq!(shell_word("/a/b-c_d.json"), "/a/b-c_d.json");
        assert_eq!(shell_word("my run"), "'my run'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
        assert_eq!(shell_word(""), "''");
    }

    #[test]
    fn job_ids_and_times_parse_as_sbatch_prints_and_takes_them() {
        assert_eq!(parse_job_id("1234\n").as_deref(), Some("1234"));
        assert_eq!(parse_job_id("1234;cluster\n").as_deref(), Some("1234"));
        assert_eq!(parse_job_id("Submitted batch job 1"), None);
        for ok in ["30", "10:00", "02:00:00", "1-00", "2-12:00:00"] {
            assert!(check_time(ok).is_ok(), "{ok}");
        }
        for bad in ["", "2h", "1:2:3:4", "x-01:00"] {
            assert!(check_time(bad).is_err(), "{bad}");
        }
    }
}
