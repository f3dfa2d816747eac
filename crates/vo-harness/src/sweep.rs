//! A sweep: plan the jobs of a [`BenchConfig`] ([`crate::plan`]), run them on worker threads (all
//! of them, or one shard of a cluster run: [`crate::shard`]), stream the records,
//! resume after a kill, aggregate ([`crate::summary`]).
//!
//! Files in the run folder:
//! - `jobs/<id>.json`: one record per finished job, written atomically (write, then rename):
//!   the source of truth. `<id>` is a hash of everything the job's result depends on.
//! - `records.jsonl`: one JSON object per measurement. Lines are appended as jobs finish (a
//!   stream to follow), and the file is rewritten atomically from `jobs/` at the start of a
//!   resumed run and at the end, in plan order, so a kill at any point leaves no torn state.
//! - `summary.json`, `summary.csv`: means per group, computed from the records only.
//! - `config.json`: the effective configuration; `plan.json`: every planned job with its
//!   predicted cost (and shard); `jobs/<id>.failed.json`: a job's failure
//!   ([`crate::run_folder`]).
//!
//! A shard (one task of a cluster run) writes only `jobs/`, `config.json` and `plan.json`; the
//! merge writes `records.jsonl` and the summaries.
//!
//! `--resume` skips the jobs whose record exists; the aggregates of a resumed run equal those
//! of an uninterrupted run in every non-timing field (timings differ between any two runs).
//!
//! The sweep is the top of the crate: it uses every other module, and none uses it. The types
//! and functions it re-exports are defined below it, where they arise.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use vo_config::BenchConfig;
use vo_dataset::{write_atomic, CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_vision::odometry::{ExtractionCache, ExtractionCacheStats};

pub use crate::budget::MemoryBudget;
use crate::dispatch::{leaders, Dispatch, Extraction, Needs, Schedule};
pub use crate::error::HarnessError;
use crate::isolated::{IsolatedError, MemoryProbe, MemoryRequest};
use crate::job::ImageJob;
pub use crate::job::{JobSpec, PlannedJob};
pub use crate::measure::VoCheckpointing;
use crate::measure::{extraction_key, measure_image, measure_vo, CleanCache};
pub use crate::plan::{plan_jobs, DatasetShape, MAX_PLANNED_JOBS};
pub use crate::record::Record;
use crate::record::{ImageMeasurement, Timing};
use crate::run_folder::{
    check_run_folder, failure_path, plan_file, read_records, write_aggregates, write_jsonl,
    write_run_files, FailureRecord, PlanFile,
};
use crate::shard::{CostModel, ShardSpec};
pub use crate::summary::{
    is_timing_field, summarize, summary_csv, without_timings, Group, Summary,
};

struct Datasets {
    /// Every frame (per-image jobs), and the configured range (VO runs).
    full: Vec<Box<dyn StereoDataset>>,
    range: Vec<Box<dyn StereoDataset>>,
    names: Vec<String>,
    /// The rendering stamps of the synthetic datasets (in job ids: a changed renderer makes
    /// new jobs, so `--resume` never reuses records of other images).
    synthetic_stamps: Vec<String>,
}

impl Datasets {
    fn shapes(&self) -> Vec<DatasetShape> {
        (0..self.names.len())
            .map(|i| {
                let frames =
                    |s: &dyn StereoDataset| (0..s.len()).map(|k| s.frame_number(k)).collect();
                let rig = self.full[i].rig();
                DatasetShape {
                    name: self.names[i].clone(),
                    native_size: (rig.width, rig.height),
                    all_frames: frames(self.full[i].as_ref()),
                    range_frames: frames(self.range[i].as_ref()),
                }
            })
            .collect()
    }
}

fn resolve(base: &Path, p: &str) -> PathBuf {
    let path = PathBuf::from(p);
    if path.is_absolute() {
        path
    } else {
        base.join(path)
    }
}

fn open_datasets(
    config: &BenchConfig,
    config_dir: &Path,
    progress: bool,
) -> Result<Datasets, HarnessError> {
    let mut synthetic_stamps = Vec::new();
    for (i, spec) in config.datasets.iter().enumerate() {
        if let Some(synth) = &spec.synthetic {
            let root = resolve(config_dir, &spec.kitti_root);
            let (_, stamp) =
                crate::synthetic::ensure_rendered(synth, &root, &spec.sequence, progress)
                    .map_err(|message| HarnessError::SyntheticRender { index: i, message })?;
            synthetic_stamps.push(stamp);
        }
    }
    let mut d = Datasets {
        full: Vec::new(),
        range: Vec::new(),
        names: Vec::new(),
        synthetic_stamps,
    };
    for (i, spec) in config.datasets.iter().enumerate() {
        let root = resolve(config_dir, &spec.kitti_root);
        let euroc = spec.euroc.as_ref().map(|dir| resolve(config_dir, dir));
        let open = |sel| -> Result<Box<dyn StereoDataset>, HarnessError> {
            let open_failed = |source| HarnessError::DatasetOpen { index: i, source };
            match &euroc {
                Some(dir) => {
                    let raw = vo_dataset::euroc::open_euroc(dir, sel).map_err(open_failed)?;
                    Ok(Box::new(
                        vo_vision::rectified::RectifiedSequence::new(raw)
                            .map_err(|source| HarnessError::DatasetRectify { index: i, source })?,
                    ))
                }
                None => Ok(Box::new(
                    KittiSequence::open(&root, &spec.sequence, CameraPair::Gray, sel)
                        .map_err(open_failed)?,
                )),
            }
        };
        d.full.push(open(FrameSelection::default())?);
        d.range.push(open(FrameSelection {
            first: spec.first,
            last: spec.last,
            step: spec.step,
        })?);
        d.names.push(spec.display_name());
    }
    Ok(d)
}

/// How to run a sweep.
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    /// Worker threads (OpenCV at one thread each).
    pub jobs: usize,
    /// Continue the run in the folder: skip the jobs that have a record.
    pub resume: bool,
    /// Timed sections one at a time.
    pub exclusive_timing: bool,
    /// The run folder; default from the config (`output`, or `../results/<name>` relative to
    /// the config file's folder).
    pub out_dir: Option<PathBuf>,
    /// Show a progress bar.
    pub progress: bool,
    /// Run only this shard of the plan, as one task of a cluster run: it resumes (skips the
    /// jobs that have a record) and leaves `records.jsonl` and the summary to the merge.
    pub shard: Option<ShardSpec>,
    /// Records of an earlier run (`records.jsonl`) to fit the cost model that balances the
    /// shards; built-in figures without it.
    pub costs: Option<PathBuf>,
    /// VO jobs write a checkpoint every this many frames under `checkpoints/` and a rerun
    /// continues from it (0: never).
    pub checkpoint_every: usize,
    /// The extraction cache's budget in MB, shared by VO jobs that read the same images with
    /// the same detector (trials): `None` gives [`DEFAULT_EXTRACTION_CACHE_MB`], 0 computes
    /// every extraction. A sweep with no two such jobs keeps no cache.
    pub extraction_cache_mb: Option<usize>,
    /// The memory the sweep may use: a job starts only while the running jobs' predicted
    /// memory, its own, the process's resident size at the start and the extraction cache's
    /// budget fit in it. `None`: no budget.
    pub memory_budget: Option<MemoryBudget>,
}

/// The extraction cache's budget when a sweep names none (MB). A KITTI frame's shared
/// extraction holds about 0.5 MB (FAST with ORB descriptors) to 2.5 MB (KAZE's floats), so
/// this keeps a few hundred frames: the trials of a unit run one after another and reread
/// only the latest.
pub const DEFAULT_EXTRACTION_CACHE_MB: usize = 512;

/// What a sweep did.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// The run folder.
    pub out_dir: PathBuf,
    /// Jobs in the plan.
    pub planned: usize,
    /// Jobs of this run's share of the plan (all of them without a shard).
    pub assigned: usize,
    /// Jobs skipped because they already had a record.
    pub skipped: usize,
    /// Jobs run.
    pub ran: usize,
    /// (job id, error) of each job that failed.
    pub failed: Vec<(String, String)>,
    /// Wall time of the sweep (s).
    pub wall_s: f64,
    /// How the extraction cache was used, when the sweep kept one.
    pub extraction_cache: Option<ExtractionCacheStats>,
    /// How the memory budget was kept, when the sweep had one.
    pub memory: Option<MemoryUse>,
}

/// How a sweep kept its memory budget.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryUse {
    /// The budget.
    pub budget: MemoryBudget,
    /// The process's resident size when the workers started (MB): datasets, models, the
    /// program.
    pub process_mb: f64,
    /// The extraction cache's budget (MB; 0 without a cache).
    pub extraction_cache_mb: f64,
    /// What is left for the jobs (MB).
    pub jobs_mb: f64,
    /// The largest predicted memory of jobs running together (MB).
    pub largest_concurrent_mb: f64,
    /// Jobs predicted above the jobs' share of the budget, which ran alone: (id, MB).
    pub ran_alone: Vec<(String, f64)>,
}

/// The cost model of `options.costs`, or the built-in one.
fn cost_model(costs: Option<&Path>) -> Result<CostModel, HarnessError> {
    match costs {
        Some(p) => Ok(CostModel::from_records_file(p)?),
        None => Ok(CostModel::built_in()),
    }
}

/// Plans a config without running it: opens (and renders) its datasets, lists every job with
/// its predicted cost, split into `shards` when given.
pub fn plan_config(
    config: &BenchConfig,
    config_dir: &Path,
    costs: Option<&Path>,
    shards: Option<usize>,
    progress: bool,
) -> Result<PlanFile, HarnessError> {
    let ds = open_datasets(config, config_dir, progress)?;
    let plan = plan_jobs(config, &ds.shapes(), &ds.synthetic_stamps)?;
    let all: Vec<&PlannedJob> = plan.iter().collect();
    Ok(plan_file(
        config,
        config_dir,
        &plan,
        &cost_model(costs)?,
        shards,
        &leaders(&extractions(config, &ds, &all)),
    ))
}

/// The run folder for a config.
pub fn default_out_dir(config: &BenchConfig, config_dir: &Path) -> PathBuf {
    match &config.output {
        Some(o) => resolve(config_dir, o),
        None => config_dir.join("../results").join(&config.name),
    }
}

/// Runs (or resumes) a sweep. `config_dir` anchors the config's relative paths.
pub fn run_sweep(
    config: &BenchConfig,
    config_dir: &Path,
    options: &SweepOptions,
) -> Result<SweepOutcome, HarnessError> {
    run_sweep_with(config, config_dir, options, None)
}

/// Whether a record lacks the isolated memory figure `probe` would give it.
fn lacks_isolated_memory(record: &Record, probe: Option<&MemoryProbe>) -> bool {
    match (record, probe) {
        (
            Record::Image {
                job, measurement, ..
            },
            Some(p),
        ) => (p.select)(job) && measurement.isolated_memory.is_none(),
        _ => false,
    }
}

/// [`run_sweep`], and the image jobs `probe` selects also measured alone in a process of their
/// own ([`crate::isolated`]) for their `isolated_memory`. On `--resume` their records without
/// it are redone.
pub fn run_sweep_with(
    config: &BenchConfig,
    config_dir: &Path,
    options: &SweepOptions,
    probe: Option<&MemoryProbe>,
) -> Result<SweepOutcome, HarnessError> {
    let start = std::time::Instant::now();
    let out_dir = options
        .out_dir
        .clone()
        .unwrap_or_else(|| default_out_dir(config, config_dir));
    let jobs_dir = out_dir.join("jobs");
    check_run_folder(&out_dir, config)?;
    let has_jobs = std::fs::read_dir(&jobs_dir)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    // A shard is one task of a cluster run: the folder fills with the other tasks' records,
    // and a requeued task continues its own.
    if has_jobs && !options.resume && options.shard.is_none() {
        return Err(HarnessError::RunExists {
            dir: out_dir.to_path_buf(),
        });
    }
    std::fs::create_dir_all(&jobs_dir).map_err(|source| HarnessError::Io {
        action: "creating",
        path: jobs_dir.clone(),
        source,
    })?;
    vo_dataset::check_writable(&jobs_dir).map_err(HarnessError::Write)?;
    let model = cost_model(options.costs.as_deref())?;
    let ds = open_datasets(config, config_dir, options.progress)?;
    let plan = plan_jobs(config, &ds.shapes(), &ds.synthetic_stamps)?;
    let all: Vec<&PlannedJob> = plan.iter().collect();
    let listing = plan_file(
        config,
        config_dir,
        &plan,
        &model,
        options.shard.map(|s| s.count),
        &leaders(&extractions(config, &ds, &all)),
    );
    write_run_files(&out_dir, config, &listing)?;
    let ids: Vec<&str> = plan.iter().map(|j| j.id.as_str()).collect();

    let mine: Vec<&PlannedJob> = plan
        .iter()
        .zip(&listing.jobs)
        .filter(|(_, e)| options.shard.is_none_or(|s| e.shard == Some(s.index)))
        .map(|(j, _)| j)
        .collect();
    let mine_ids: Vec<&str> = mine.iter().map(|j| j.id.as_str()).collect();
    let mut done = read_records(&jobs_dir, &mine_ids);
    done.retain(|_, r| !lacks_isolated_memory(r, probe));
    let todo: Vec<&PlannedJob> = mine
        .iter()
        .copied()
        .filter(|j| !done.contains_key(&j.id))
        .collect();
    // Only a local run streams records.jsonl: tasks of a cluster run never append to a shared
    // file, the merge writes it.
    let records_path = out_dir.join("records.jsonl");
    let stream = if options.shard.is_none() {
        // Without a shard, `done` holds every planned job's record already.
        write_jsonl(&records_path, &ids, &done)?;
        Some(Mutex::new(
            std::fs::OpenOptions::new()
                .append(true)
                .open(&records_path)
                .map_err(|source| HarnessError::Io {
                    action: "opening",
                    path: records_path.clone(),
                    source,
                })?,
        ))
    } else {
        None
    };
    let checkpoints_dir = out_dir.join("checkpoints");
    if options.checkpoint_every > 0 {
        std::fs::create_dir_all(&checkpoints_dir).map_err(|source| HarnessError::Io {
            action: "creating",
            path: checkpoints_dir.clone(),
            source,
        })?;
    }

    vo_vision::set_threads(1)?;
    let bar = if options.progress {
        indicatif::ProgressBar::new(todo.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "sweep {msg} [{bar:30}] {pos}/{len} jobs, elapsed {elapsed}, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(match options.shard {
        Some(s) => format!("{} shard {s}", config.name),
        None => config.name.clone(),
    });
    let timing_lock = Mutex::new(());
    let timing = if options.exclusive_timing {
        Timing::Exclusive
    } else {
        Timing::Concurrent
    };
    let timed = |f: &mut dyn FnMut()| {
        if options.exclusive_timing {
            let _guard = timing_lock.lock().unwrap_or_else(|p| p.into_inner());
            f();
        } else {
            f();
        }
    };
    let failed = Mutex::new(Vec::new());
    // The first failed write (a full disk, a folder gone read-only) stops the sweep: the jobs
    // after it could not be saved either. Jobs already written stay for --resume.
    let write_error: Mutex<Option<String>> = Mutex::new(None);
    let note_write_error = |e: String| {
        write_error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get_or_insert(e);
    };
    let cache = CleanCache::default();
    let todo_extractions = extractions(config, &ds, &todo);
    let todo_leaders = leaders(&todo_extractions);
    let extraction_cache = extraction_cache(todo_leaders.iter().any(Option::is_some), options);
    let needs: Vec<Needs> = todo
        .iter()
        .zip(&todo_leaders)
        .map(|(j, l)| Needs {
            seconds: match l {
                Some(_) => model.follower_cost(j),
                None => model.job_cost(j),
            },
            memory_mb: model.job_memory_mb(j),
        })
        .collect();
    let mut memory = options.memory_budget.as_ref().map(|budget| {
        let process_mb = crate::sysstat::resident_memory_mb().unwrap_or(0.0);
        let extraction_cache_mb = extraction_cache
            .as_ref()
            .map_or(0.0, |c| c.budget_bytes() as f64 / (1 << 20) as f64);
        let jobs_mb = (budget.total_mb - process_mb - extraction_cache_mb).max(0.0);
        let ran_alone = todo
            .iter()
            .zip(&needs)
            .filter(|(_, n)| n.memory_mb > jobs_mb)
            .map(|(j, n)| (j.id.clone(), n.memory_mb))
            .collect();
        MemoryUse {
            budget: budget.clone(),
            process_mb,
            extraction_cache_mb,
            jobs_mb,
            largest_concurrent_mb: 0.0,
            ran_alone,
        }
    });
    if let Some(m) = &memory {
        for (id, mb) in &m.ran_alone {
            let job = todo.iter().find(|j| &j.id == id).map(|j| describe(j));
            let warning = format!(
                "warning: job {id} ({}) is predicted to need {:.0} MB, more than the {:.0} MB \
                 the budget leaves for jobs ({}): it runs alone",
                job.unwrap_or_default(),
                mb,
                m.jobs_mb,
                m.budget.source
            );
            // A hidden bar (no terminal: a Slurm task's log, a pipe) prints nothing.
            if bar.is_hidden() {
                eprintln!("{warning}");
            } else {
                bar.println(warning);
            }
        }
    }
    let dispatch = Dispatch::scheduled(Schedule::new(
        &todo_extractions,
        &units_of(&todo),
        &needs,
        memory.as_ref().map(|m| m.jobs_mb),
    ));
    let workers = options.jobs.max(1);
    let run_one = |index: usize| {
        let job = todo[index];
        if write_error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_some()
        {
            return;
        }
        let isolate = probe.map(|p| (p, config_dir));
        let checkpoint = (options.checkpoint_every > 0).then(|| VoCheckpointing {
            path: checkpoints_dir.join(format!("{}.json", job.id)),
            every: options.checkpoint_every,
        });
        // With one worker the process's growth during the job is the job's own.
        let resident_before = if workers == 1 {
            crate::sysstat::reset_peak_memory();
            crate::sysstat::resident_memory_mb()
        } else {
            None
        };
        let job_start = std::time::Instant::now();
        let result = run_job(
            config,
            &ds,
            job,
            timing,
            &cache,
            extraction_cache.as_ref(),
            &timed,
            isolate,
            checkpoint.as_ref(),
        );
        let wall_ms = job_start.elapsed().as_secs_f64() * 1e3;
        let own_memory_mb = resident_before
            .zip(crate::sysstat::peak_memory_mb())
            .map(|(before, peak)| (peak - before).max(0.0));
        crate::sysstat::release_free_memory();
        match result {
            Ok(mut record) => {
                record.set_wall_ms(wall_ms);
                if let Some(mb) = own_memory_mb {
                    record.set_own_memory_mb(mb);
                }
                let saved = serde_json::to_string(&record)
                    .map_err(|e| e.to_string())
                    .and_then(|json| {
                        write_atomic(&jobs_dir.join(format!("{}.json", job.id)), json.as_bytes())
                            .map_err(|e| e.to_string())?;
                        if let Some(stream) = &stream {
                            let mut f = stream.lock().unwrap_or_else(|p| p.into_inner());
                            // A short write (disk full) is cut back off, so the stream
                            // never ends in half a record.
                            let before = f.metadata().map(|m| m.len()).ok();
                            f.write_all(format!("{json}\n").as_bytes()).map_err(|e| {
                                if let Some(len) = before {
                                    let _ = f.set_len(len);
                                }
                                format!("{}: {e}", records_path.display())
                            })?;
                        }
                        Ok(())
                    });
                match saved {
                    Ok(()) => {
                        // The record supersedes an earlier attempt's failure and the
                        // run's checkpoint.
                        let _ = std::fs::remove_file(failure_path(&jobs_dir, &job.id));
                        if let Some(c) = &checkpoint {
                            let _ = std::fs::remove_file(&c.path);
                        }
                    }
                    Err(e) => note_write_error(e),
                }
            }
            Err(e) => {
                bar.println(format!("job {} failed: {e}", job.id));
                let failure = FailureRecord {
                    job_id: job.id.clone(),
                    shard: options.shard,
                    bad_input: e.is_bad_input(),
                    error: e.to_string(),
                };
                if let Err(w) = serde_json::to_vec_pretty(&failure)
                    .map_err(|e| e.to_string())
                    .and_then(|bytes| {
                        write_atomic(&failure_path(&jobs_dir, &job.id), &bytes)
                            .map_err(|e| e.to_string())
                    })
                {
                    note_write_error(w);
                }
                failed
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .push((job.id.clone(), e.to_string()));
            }
        }
        bar.inc(1);
    };
    dispatch
        .run_on(workers, run_one)
        .map_err(HarnessError::Workers)?;
    bar.finish_and_clear();
    if let Some(m) = &mut memory {
        m.largest_concurrent_mb = dispatch.largest_concurrent_mb();
    }
    if let Some(e) = write_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(HarnessError::WriteStopped { message: e });
    }
    let failed = failed.into_inner().unwrap_or_else(|p| p.into_inner());
    if options.shard.is_none() {
        let all = read_records(&jobs_dir, &ids);
        write_aggregates(&out_dir, &config.name, &ids, &all)?;
    }
    Ok(SweepOutcome {
        out_dir,
        planned: plan.len(),
        assigned: mine.len(),
        skipped: done.len(),
        ran: todo.len() - failed.len(),
        failed,
        wall_s: start.elapsed().as_secs_f64(),
        extraction_cache: extraction_cache.map(|c| c.stats()),
        memory,
    })
}

/// The cache the sweep's VO jobs share their extractions through: only when some job `shares`
/// (reads frames another extracts alike), so that a sweep with nothing to share (one job per
/// detector, as `reproduce`'s whole runs; one trial per window) keeps nothing in memory.
fn extraction_cache(shares: bool, options: &SweepOptions) -> Option<Arc<ExtractionCache>> {
    let mb = options
        .extraction_cache_mb
        .unwrap_or(DEFAULT_EXTRACTION_CACHE_MB);
    (mb > 0 && shares).then(|| Arc::new(ExtractionCache::new(mb << 20)))
}

/// Each job's unit for the dispatch: a VO job's is its dataset and first frame (a window, or a
/// whole run); a per-image job is a unit of its own.
fn units_of(todo: &[&PlannedJob]) -> Vec<Option<(usize, usize)>> {
    todo.iter()
        .map(|job| match job.spec {
            JobSpec::Vo(_) => Some((job.dataset_index, job.frame_index)),
            JobSpec::Image(_) => None,
        })
        .collect()
}

/// A job in a few words, for warnings: kind, detector, resolution, dataset.
fn describe(job: &PlannedJob) -> String {
    match &job.spec {
        JobSpec::Image(j) => format!(
            "{} per-image at {} on {} frame {}",
            j.detector,
            j.resolution.label(),
            j.dataset,
            j.frame
        ),
        JobSpec::Vo(j) => format!(
            "{} VO at {} on {}, {} frames",
            j.detector,
            j.resolution.label(),
            j.dataset,
            job.frames
        ),
    }
}

/// Each job's extraction key ([`extraction_key`]: same images, detector, parameters) and
/// frames, for VO jobs.
fn extractions(config: &BenchConfig, ds: &Datasets, jobs: &[&PlannedJob]) -> Vec<Extraction> {
    jobs.iter()
        .map(|job| match &job.spec {
            JobSpec::Vo(v) => Some((
                extraction_key(config, v, &job.params, &ds.range[job.dataset_index].name()),
                job.frame_index,
                job.frame_index + job.frames,
            )),
            JobSpec::Image(_) => None,
        })
        .collect()
}

/// `isolate`: the probe for memory measured alone, and the folder the config's paths are
/// relative to; `checkpoint`: where a VO job keeps its checkpoint.
#[allow(clippy::too_many_arguments)]
fn run_job(
    config: &BenchConfig,
    ds: &Datasets,
    job: &PlannedJob,
    timing: Timing,
    cache: &CleanCache,
    extraction_cache: Option<&Arc<ExtractionCache>>,
    timed: &(dyn Fn(&mut dyn FnMut()) + Sync),
    isolate: Option<(&MemoryProbe, &Path)>,
    checkpoint: Option<&VoCheckpointing>,
) -> Result<Record, HarnessError> {
    match &job.spec {
        JobSpec::Image(j) => {
            let frame = ds.full[job.dataset_index]
                .load(job.frame_index)
                .map_err(HarnessError::FrameLoad)?;
            let mut m = measure_image(config, j, &job.params, &frame, cache, timed)?;
            if let Some((p, config_dir)) = isolate.filter(|(p, _)| (p.select)(j)) {
                m.isolated_memory =
                    Some(measure_isolated(config, config_dir, job, j, &m, p, timed)?);
            }
            Ok(Record::Image {
                job_id: job.id.clone(),
                timing,
                wall_ms: None,
                own_memory_mb: None,
                job: j.clone(),
                measurement: m,
            })
        }
        JobSpec::Vo(j) => {
            let m = measure_vo(
                config,
                j,
                &job.params,
                ds.range[job.dataset_index].as_ref(),
                timed,
                checkpoint,
                extraction_cache,
            )?;
            Ok(Record::Vo {
                job_id: job.id.clone(),
                timing,
                wall_ms: None,
                own_memory_mb: None,
                job: j.clone(),
                measurement: m,
            })
        }
    }
}

/// The job's memory measured by `probe` in a child process. The child's CPU time goes through
/// `timed` like a timed section: with exclusive timing it never runs beside another one.
fn measure_isolated(
    config: &BenchConfig,
    config_dir: &Path,
    job: &PlannedJob,
    image_job: &ImageJob,
    measured: &ImageMeasurement,
    probe: &MemoryProbe,
    timed: &(dyn Fn(&mut dyn FnMut()) + Sync),
) -> Result<crate::isolated::IsolatedMemory, HarnessError> {
    let spec = config
        .datasets
        .get(job.dataset_index)
        .ok_or(HarnessError::DatasetIndex {
            index: job.dataset_index,
        })?;
    if spec.euroc.is_some() {
        return Err(HarnessError::IsolatedEuroc {
            index: job.dataset_index,
        });
    }
    let root = resolve(config_dir, &spec.kitti_root);
    let request = MemoryRequest {
        config: config.clone(),
        job: image_job.clone(),
        params: job.params.clone(),
        // The child may resolve relative paths elsewhere: give it the absolute one.
        kitti_root: std::path::absolute(&root).unwrap_or(root),
        sequence: spec.sequence.clone(),
        frame_index: job.frame_index,
    };
    let mut answer = None;
    timed(&mut || answer = Some(probe.measure(&request)));
    let report = answer
        .unwrap_or_else(|| Err(IsolatedError::Child("the measurement did not run".into())))
        .map_err(HarnessError::Isolated)?;
    let ours = (measured.keypoints_left, measured.keypoints_right);
    let theirs = (report.keypoints_left, report.keypoints_right);
    if ours != theirs {
        return Err(HarnessError::IsolatedMismatch {
            child: theirs,
            sweep: ours,
        });
    }
    Ok(report.memory)
}
