//! The files of a sweep's run folder, which a local run, the tasks of a cluster run and the
//! merge share: `config.json`, `plan.json` (every job with its cost and shard),
//! `jobs/<id>.json` (a record) or `jobs/<id>.failed.json` (a failure), and the aggregates the
//! merge writes (`records.jsonl`, `summary.json`, `summary.csv`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vo_config::{BenchConfig, DescriptorKind};
use vo_dataset::write_atomic;

use crate::error::HarnessError;
pub use crate::job::MissingJob;
use crate::job::{JobSpec, PlannedJob};
use crate::record::Record;
use crate::shard::{Balance, CostModel, ShardSpec};
use crate::summary::{summarize, summary_csv};

/// The plan file of a run folder.
pub const PLAN_FILE: &str = "plan.json";
/// The effective configuration of a run folder.
pub const CONFIG_FILE: &str = "config.json";
/// Format of [`PlanFile`].
pub const PLAN_FORMAT: u32 = 1;

/// One planned job as listed (`sweep --plan`) and stored in `plan.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanEntry {
    /// The job's id (its record's file name).
    pub id: String,
    /// `image` or `vo`.
    pub kind: String,
    /// The dataset's name.
    pub dataset: String,
    /// Image jobs: the scene and frame number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<String>,
    /// The frame number (image jobs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<usize>,
    /// Stereo pairs processed.
    pub frames: usize,
    /// The detector.
    pub detector: vo_config::DetectorKind,
    /// The descriptor.
    pub descriptor: DescriptorKind,
    /// The image size's label.
    pub resolution: String,
    /// The degradation's label.
    pub degradation: String,
    /// Which repeat of the job (from 0).
    pub repeat: u32,
    /// Predicted seconds.
    pub cost_s: f64,
    /// Predicted peak memory (MB); 0 in plans written before it was predicted.
    #[serde(default)]
    pub memory_mb: f64,
    /// The shard it is assigned to, when the plan is split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<usize>,
    /// VO jobs of a parameter grid: the setting's label (`threshold=20`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setting: Option<String>,
    /// The job whose extractions this VO job reads (the first earlier one of the same images,
    /// detector and parameters): its cost is the rest, and a split keeps the two together.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub follows: Option<String>,
}

/// A run folder's plan: every job in plan order, with its predicted cost and shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanFile {
    /// Format number ([`PLAN_FORMAT`]).
    pub format: u32,
    /// The run's name.
    pub run: String,
    /// The folder the config's relative paths resolve against.
    pub config_dir: PathBuf,
    /// Where the cost model's figures come from.
    pub costs: String,
    /// Number of shards, when the plan is split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shards: Option<usize>,
    /// Every job, in plan order.
    pub jobs: Vec<PlanEntry>,
}

impl PlanFile {
    /// The plan split into `shards`: the assignment every task of a cluster run computes.
    pub fn split(mut self, shards: usize) -> Self {
        let assignment = self.assignment(shards);
        for (j, s) in self.jobs.iter_mut().zip(assignment) {
            j.shard = Some(s);
        }
        self.shards = Some(shards);
        self
    }

    /// Whether the plan's split puts its large-memory jobs together
    /// ([`crate::shard::assign_groups_by_memory`]).
    pub fn split_by_memory(&self) -> bool {
        self.shards.is_some_and(|n| self.assign(n).1)
    }

    /// Each job's shard of `shards`: jobs sharing extractions together, groups balanced by
    /// their predicted costs, large-memory jobs together where that costs little time.
    fn assignment(&self, shards: usize) -> Vec<usize> {
        self.assign(shards).0
    }

    fn assign(&self, shards: usize) -> (Vec<usize>, bool) {
        let costs: Vec<f64> = self.jobs.iter().map(|j| j.cost_s).collect();
        let memory: Vec<f64> = self.jobs.iter().map(|j| j.memory_mb).collect();
        let index: BTreeMap<&str, usize> = self
            .jobs
            .iter()
            .enumerate()
            .map(|(i, j)| (j.id.as_str(), i))
            .collect();
        let leaders: Vec<Option<usize>> = self
            .jobs
            .iter()
            .map(|j| j.follows.as_deref().and_then(|f| index.get(f).copied()))
            .collect();
        crate::shard::assign_groups_by_memory(
            &costs,
            &memory,
            &crate::dispatch::groups(&leaders),
            shards,
        )
    }

    /// Each shard's largest predicted job memory (MB), when the plan is split.
    pub fn shard_memory_mb(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.shards.unwrap_or(0)];
        for j in &self.jobs {
            if let Some(m) = j.shard.and_then(|s| out.get_mut(s)) {
                *m = f64::max(*m, j.memory_mb);
            }
        }
        out
    }

    /// The predicted balance of the plan split into `shards`.
    pub fn balance(&self, shards: usize) -> Balance {
        let costs: Vec<f64> = self.jobs.iter().map(|j| j.cost_s).collect();
        Balance::of(&costs, &self.assignment(shards), shards)
    }
}

/// A job that failed, kept beside the records (`jobs/<id>.failed.json`) so the merge and
/// `slurm status` list it; a rerun retries the job and removes it on success.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureRecord {
    /// The failed job's id.
    pub job_id: String,
    /// The shard that ran it, when the run was split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardSpec>,
    /// The data or the config is wrong (a rerun fails again), rather than the machine.
    pub bad_input: bool,
    /// The error's message.
    pub error: String,
}

fn plan_entry(job: &PlannedJob, cost_s: f64, memory_mb: f64, follows: Option<String>) -> PlanEntry {
    match &job.spec {
        JobSpec::Image(j) => PlanEntry {
            id: job.id.clone(),
            kind: "image".into(),
            dataset: j.dataset.clone(),
            scene: Some(j.scene.clone()),
            frame: Some(j.frame),
            frames: job.frames,
            detector: j.detector,
            descriptor: j.descriptor,
            resolution: j.resolution.label(),
            degradation: j.degradation.clone(),
            repeat: j.repeat,
            cost_s,
            memory_mb,
            shard: None,
            setting: None,
            follows,
        },
        JobSpec::Vo(j) => PlanEntry {
            id: job.id.clone(),
            kind: "vo".into(),
            dataset: j.dataset.clone(),
            scene: None,
            frame: None,
            frames: job.frames,
            detector: j.detector,
            descriptor: j.descriptor,
            resolution: j.resolution.label(),
            degradation: j
                .degradation
                .as_ref()
                .map_or_else(|| "original".into(), crate::job::degradation_label),
            repeat: j.repeat,
            cost_s,
            memory_mb,
            shard: None,
            setting: j.setting.clone(),
            follows,
        },
    }
}

/// The plan file of `plan` under `model`, split into `shards` when given. `leaders[j]`: the
/// job whose extractions job `j` reads ([`crate::dispatch::leaders`]; all `None` when nothing
/// is shared): such a job costs its frames less their extraction, and shares its leader's
/// shard.
pub fn plan_file(
    config: &BenchConfig,
    config_dir: &Path,
    plan: &[PlannedJob],
    model: &CostModel,
    shards: Option<usize>,
    leaders: &[Option<usize>],
) -> PlanFile {
    let leader = |i: usize| leaders.get(i).copied().flatten();
    let costs: Vec<f64> = plan
        .iter()
        .enumerate()
        .map(|(i, j)| match leader(i) {
            Some(_) => model.follower_cost(j),
            None => model.job_cost(j),
        })
        .collect();
    let mut file = PlanFile {
        format: PLAN_FORMAT,
        run: config.name.clone(),
        config_dir: std::path::absolute(config_dir).unwrap_or_else(|_| config_dir.to_path_buf()),
        costs: model.source.clone(),
        shards: None,
        jobs: plan
            .iter()
            .zip(&costs)
            .enumerate()
            .map(|(i, (j, &c))| {
                let follows = leader(i).map(|l| plan[l].id.clone());
                plan_entry(j, c, model.job_memory_mb(j), follows)
            })
            .collect(),
    };
    if let Some(n) = shards {
        file = file.split(n);
    }
    file
}

pub(crate) fn read_records(jobs_dir: &Path, ids: &[&str]) -> BTreeMap<String, Record> {
    let mut out = BTreeMap::new();
    for id in ids {
        let path = jobs_dir.join(format!("{id}.json"));
        if let Ok(text) = std::fs::read_to_string(&path) {
            // A record that does not parse (an older format) is redone.
            if let Ok(r) = serde_json::from_str::<Record>(&text) {
                if r.job_id() == *id {
                    out.insert(id.to_string(), r);
                }
            }
        }
    }
    out
}

pub(crate) fn failure_path(jobs_dir: &Path, id: &str) -> PathBuf {
    jobs_dir.join(format!("{id}.failed.json"))
}

pub(crate) fn read_failure(jobs_dir: &Path, id: &str) -> Option<FailureRecord> {
    let text = std::fs::read_to_string(failure_path(jobs_dir, id)).ok()?;
    serde_json::from_str(&text).ok()
}

pub(crate) fn write_jsonl(
    path: &Path,
    ids: &[&str],
    records: &BTreeMap<String, Record>,
) -> Result<(), HarnessError> {
    let mut text = String::new();
    for id in ids {
        if let Some(r) = records.get(*id) {
            text.push_str(&serde_json::to_string(r)?);
            text.push('\n');
        }
    }
    write_atomic(path, text.as_bytes()).map_err(HarnessError::Write)
}

/// `records.jsonl`, `summary.json` and `summary.csv` of a run folder, from its job records in
/// plan order: what a local run writes at its end and the merge writes for a cluster run.
/// Every job has ended by then, so the temporaries of writers killed midway (a cancelled Slurm
/// task's half-written record) are removed from `jobs/` too.
pub(crate) fn write_aggregates(
    out_dir: &Path,
    run: &str,
    ids: &[&str],
    records: &BTreeMap<String, Record>,
) -> Result<(), HarnessError> {
    write_jsonl(&out_dir.join("records.jsonl"), ids, records)?;
    let ordered: Vec<&Record> = ids.iter().filter_map(|id| records.get(*id)).collect();
    let summary = summarize(run, &ordered);
    write_atomic(
        &out_dir.join("summary.json"),
        &serde_json::to_vec_pretty(&summary)?,
    )
    .map_err(HarnessError::Write)?;
    write_atomic(
        &out_dir.join("summary.csv"),
        summary_csv(&summary).as_bytes(),
    )
    .map_err(HarnessError::Write)?;
    let jobs_dir = out_dir.join("jobs");
    if jobs_dir.is_dir() {
        vo_dataset::remove_temporaries(&jobs_dir).map_err(HarnessError::Write)?;
    }
    Ok(())
}

/// A config as a run folder compares it: its `output` says where the run is, not what it is.
fn comparable(config: &BenchConfig) -> Result<serde_json::Value, HarnessError> {
    let mut c = config.clone();
    c.output = None;
    Ok(serde_json::to_value(&c)?)
}

/// Refuses a run folder that holds another configuration's run: tasks of two configs writing
/// into one folder would mix their records. A folder without `config.json` is new.
pub fn check_run_folder(out_dir: &Path, config: &BenchConfig) -> Result<(), HarnessError> {
    let path = out_dir.join(CONFIG_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(source) => {
            return Err(HarnessError::Io {
                action: "reading",
                path,
                source,
            })
        }
    };
    let theirs: BenchConfig =
        serde_json::from_str(&text).map_err(|e| HarnessError::ForeignRun {
            dir: out_dir.to_path_buf(),
            detail: format!("its {CONFIG_FILE} is not a sweep config: {e}"),
        })?;
    if comparable(&theirs)? != comparable(config)? {
        return Err(HarnessError::ForeignRun {
            dir: out_dir.to_path_buf(),
            detail: format!(
                "its {CONFIG_FILE} is another configuration's (run {:?}; this is {:?})",
                theirs.name, config.name
            ),
        });
    }
    Ok(())
}

/// Writes the run folder's `config.json` and `plan.json` (atomically: every task of a cluster
/// run writes the same bytes).
pub fn write_run_files(
    out_dir: &Path,
    config: &BenchConfig,
    plan: &PlanFile,
) -> Result<(), HarnessError> {
    write_atomic(
        &out_dir.join(CONFIG_FILE),
        &serde_json::to_vec_pretty(config)?,
    )
    .map_err(HarnessError::Write)?;
    write_atomic(&out_dir.join(PLAN_FILE), &serde_json::to_vec_pretty(plan)?)
        .map_err(HarnessError::Write)
}

/// Reads a run folder's `config.json` and `plan.json`.
pub fn read_run_files(out_dir: &Path) -> Result<(BenchConfig, PlanFile), HarnessError> {
    let read = |name: &str| {
        let path = out_dir.join(name);
        std::fs::read_to_string(&path)
            .map(|t| (t, path.clone()))
            .map_err(|source| HarnessError::RunFileRead {
                path: path.clone(),
                source,
            })
    };
    let (text, path) = read(CONFIG_FILE)?;
    let config: BenchConfig = vo_config::from_json_str(&text, &path.display().to_string())?;
    Ok((config, read_plan_file(out_dir)?))
}

/// Reads a run folder's `plan.json`, checking its format.
pub fn read_plan_file(out_dir: &Path) -> Result<PlanFile, HarnessError> {
    let path = out_dir.join(PLAN_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| HarnessError::RunFileRead {
        path: path.clone(),
        source,
    })?;
    let plan: PlanFile = serde_json::from_str(&text).map_err(|source| HarnessError::PlanJson {
        path: path.clone(),
        source,
    })?;
    if plan.format != PLAN_FORMAT {
        return Err(HarnessError::PlanFormat {
            path,
            found: plan.format,
            expected: PLAN_FORMAT,
        });
    }
    Ok(plan)
}

/// Where a run folder stands: each planned job's record, failure, or neither.
#[derive(Debug, Clone)]
pub struct RunProgress {
    /// The run's configuration.
    pub config: BenchConfig,
    /// The run's plan.
    pub plan: PlanFile,
    /// Each job's record, by job id.
    pub done: BTreeMap<String, Record>,
    /// Planned jobs without a record (in plan order), failed or not yet run.
    pub missing: Vec<MissingJob>,
}

/// Reads a run folder's plan and records.
pub fn run_progress(out_dir: &Path) -> Result<RunProgress, HarnessError> {
    let (config, plan) = read_run_files(out_dir)?;
    let jobs_dir = out_dir.join("jobs");
    let ids: Vec<&str> = plan.jobs.iter().map(|j| j.id.as_str()).collect();
    let done = read_records(&jobs_dir, &ids);
    let missing = plan
        .jobs
        .iter()
        .filter(|j| !done.contains_key(&j.id))
        .map(|j| MissingJob {
            id: j.id.clone(),
            shard: j.shard,
            kind: j.kind.clone(),
            dataset: j.dataset.clone(),
            detector: j.detector,
            failure: read_failure(&jobs_dir, &j.id).map(|f| f.error),
        })
        .collect();
    Ok(RunProgress {
        config,
        plan,
        done,
        missing,
    })
}

/// What a merge wrote.
#[derive(Debug, Clone)]
pub struct MergeOutcome {
    /// The run folder.
    pub out_dir: PathBuf,
    /// Records merged.
    pub records: usize,
}

/// Merges a run folder whose jobs were run by separate tasks: checks that every planned job
/// has a record, then writes `records.jsonl`, `summary.json` and `summary.csv` as a local run
/// does. A planned job without a record fails the merge ([`HarnessError::Incomplete`]) and
/// nothing is written.
pub fn merge_run(out_dir: &Path) -> Result<MergeOutcome, HarnessError> {
    let progress = run_progress(out_dir)?;
    if !progress.missing.is_empty() {
        return Err(HarnessError::Incomplete {
            dir: out_dir.to_path_buf(),
            planned: progress.plan.jobs.len(),
            missing: progress.missing,
        });
    }
    let ids: Vec<&str> = progress.plan.jobs.iter().map(|j| j.id.as_str()).collect();
    write_aggregates(out_dir, &progress.config.name, &ids, &progress.done)?;
    Ok(MergeOutcome {
        out_dir: out_dir.to_path_buf(),
        records: progress.done.len(),
    })
}
