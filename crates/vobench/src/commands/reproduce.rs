//! `vobench reproduce`: the paper's experiments (`bench-configs/paper.json`) as one sweep, then
//! its tables, figures, keypoint overlays and a side-by-side report.

use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_config::BenchConfig;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_harness::sweep::Record;

use crate::exit::bad_input;
use crate::paper::{figures, overlay, report, tables};

/// The committed `bench-configs/paper.json`, built in so the command runs from any folder.
pub const PAPER_CONFIG: &str = include_str!("../../../../bench-configs/paper.json");
/// The name of the recorded dataset in paper.json (the one `--kitti` replaces).
pub const KITTI_DATASET: &str = "kitti";
/// The default sequence with `--kitti`: 05 (2206 m) is the KITTI sequence with ground truth
/// closest in length to the paper's 2299 m drift route.
pub const DEFAULT_FULL_SEQUENCE: &str = "05";
/// Frames per window of the comparison's units with `--kitti`: about 100 m of KITTI driving
/// at 10 Hz (our choice), a dozen or more units per sequence with ground truth.
pub const FULL_SEQUENCE_WINDOW_FRAMES: usize = 100;
/// Frames of a full sequence used as scenes: evenly spaced (our choice; the paper gives no
/// frame numbers).
pub const FULL_SEQUENCE_SCENES: usize = 6;

#[derive(clap::Args)]
pub struct Args {
    /// A full KITTI odometry root (holding sequences/ and poses/): the drift study runs on the
    /// whole sequence and the scenes are six evenly spaced frames of it. Default: the carried
    /// excerpt (KITTI 06, frames 0–10, in the checkout) and a synthetic route for the drift
    /// study.
    #[arg(long, value_name = "ROOT")]
    pub kitti: Option<PathBuf>,
    /// Sequence with --kitti (default 05, the closest in length to the paper's route).
    #[arg(long, value_name = "NN", requires = "kitti")]
    pub sequence: Option<String>,
    /// Output folder. Default: results/paper in the checkout.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub control: super::sweep::RunControl,
    /// Another experiment file of the paper.json shape (default: the built-in paper.json).
    /// Relative dataset paths resolve against its folder.
    #[arg(long, value_name = "JSON")]
    pub config: Option<PathBuf>,
    /// Build the tables, figures and report from a sweep run folder filled by cluster tasks
    /// (merging it first) instead of running the sweep here.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["slurm", "config", "resume", "jobs"])]
    pub from_sweep: Option<PathBuf>,
    /// Run the study on a Slurm cluster: an array job for the sweep, then a job that merges it
    /// and builds the tables, figures and report (`reproduce --from-sweep`).
    #[arg(long)]
    pub slurm: bool,
    #[command(flatten)]
    pub submit: super::slurm::SubmitFlags,
    /// Only these detectors (comma-separated), e.g. the paper's five:
    /// `--detectors fast,gftt,orb,brisk,kaze` leaves out XFeat, which is beyond the paper.
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub detectors: Option<Vec<vo_config::DetectorKind>>,
    /// Write into the checkout's results/ although the tree has uncommitted changes (outside
    /// the output folder). Without it that is refused: the report names the commit its numbers
    /// came from, and a dirty tree's come from no commit anyone can check out.
    #[arg(long)]
    pub allow_dirty: bool,
}

/// The checkout's folder of committed results: what `reproduce` writes there is committed, with
/// the report naming the commit that produced it.
const RESULTS_DIR: &str = "results";

/// Why writing to `out` must be refused, if it must: `out` lies in `results` (both absolute,
/// symbolic links resolved) and the tree that would produce it is `commit` with uncommitted
/// changes (`machine::git_commit`'s "-dirty").
fn dirty_results_refusal(out: &Path, results: &Path, commit: &str) -> Option<String> {
    let clean = commit.strip_suffix("-dirty")?;
    out.starts_with(results).then(|| {
        format!(
            "{} is in the checkout's {RESULTS_DIR}/, and the tree has uncommitted changes \
             outside it: the report would name commit {clean}, which did not produce it. \
             Commit or stash the changes, write elsewhere with --out DIR, or pass --allow-dirty",
            out.display()
        )
    })
}

/// Refuses (exit 3) to write into the checkout's results/ from a dirty tree, unless
/// `allow_dirty`.
fn refuse_dirty_results(out: &Path, allow_dirty: bool) -> anyhow::Result<()> {
    let Some(checkout) = crate::workspace::find().filter(|_| !allow_dirty) else {
        return Ok(());
    };
    let results = resolved(&checkout.join(RESULTS_DIR))?;
    let out_resolved = resolved(out)?;
    match dirty_results_refusal(&out_resolved, &results, &crate::machine::git_commit(out)) {
        Some(why) => Err(bad_input(anyhow::anyhow!(why))),
        None => Ok(()),
    }
}

/// `path` absolute with its existing part's symbolic links and `..` resolved (an output folder
/// need not exist yet).
fn resolved(path: &Path) -> anyhow::Result<PathBuf> {
    let absolute = super::slurm::absolute(path)?;
    let mut existing = absolute.as_path();
    let mut rest = Vec::new();
    while !existing.exists() {
        let (Some(parent), Some(name)) = (existing.parent(), existing.file_name()) else {
            return Ok(absolute);
        };
        rest.push(name);
        existing = parent;
    }
    let mut out = existing
        .canonicalize()
        .with_context(|| format!("resolving {}", existing.display()))?;
    out.extend(rest.iter().rev());
    Ok(out)
}

/// Keeps the configured detectors `--detectors` names; naming one the config lacks is an error.
fn restrict_detectors(
    config: &mut BenchConfig,
    only: Option<&[vo_config::DetectorKind]>,
    source: &str,
) -> anyhow::Result<()> {
    let Some(only) = only else { return Ok(()) };
    if let Some(missing) = only
        .iter()
        .find(|d| !config.detectors.iter().any(|s| s.detector == **d))
    {
        return Err(bad_input(anyhow::anyhow!(
            "--detectors: {source} has no detector {missing}"
        )));
    }
    config.detectors.retain(|s| only.contains(&s.detector));
    // An experiment's empty list means every detector; one that named only removed detectors
    // goes (emptied, it would run them all).
    config.experiments.retain_mut(|e| {
        if e.detectors.is_empty() {
            return true;
        }
        e.detectors.retain(|d| only.contains(d));
        !e.detectors.is_empty()
    });
    Ok(())
}

/// An absolute `path` relative to `base` when it lies inside it, else `path` as it is (a
/// relative one already is relative to `base`: the sweep resolves it there).
fn relative_inside(path: &str, base: &Path) -> anyhow::Result<String> {
    if Path::new(path).is_relative() {
        return Ok(path.to_string());
    }
    let base = std::path::absolute(base)?;
    Ok(match Path::new(path).strip_prefix(&base) {
        Ok(inside) if !inside.as_os_str().is_empty() => inside.display().to_string(),
        _ => path.to_string(),
    })
}

/// Moves an earlier run of the same study in `sweep_dir` aside, so that `reproduce` measures
/// afresh (the committed results/paper included, in a fresh clone): the folder is renamed to
/// `sweep.previous` and removed once the new run has its records. A folder holding another
/// configuration's run is refused as the sweep refuses it (exit 8).
fn set_earlier_run_aside(
    sweep_dir: &Path,
    config: &BenchConfig,
) -> anyhow::Result<Option<PathBuf>> {
    if !sweep_dir.join("jobs").is_dir() {
        return Ok(None);
    }
    vo_harness::run_folder::check_run_folder(sweep_dir, config)
        .map_err(super::sweep::harness_error)?;
    let aside = sweep_dir.with_extension("previous");
    if aside.exists() {
        std::fs::remove_dir_all(&aside).with_context(|| format!("removing {}", aside.display()))?;
    }
    std::fs::rename(sweep_dir, &aside).with_context(|| {
        format!(
            "moving the earlier run {} to {}",
            sweep_dir.display(),
            aside.display()
        )
    })?;
    println!(
        "earlier    run moved to {} (removed when this run completes; --resume continues one instead)",
        aside.display()
    );
    Ok(Some(aside))
}

/// The default output folder, relative to the checkout.
const DEFAULT_OUT: &str = "results/paper";

/// The configuration with the data of this run: the carried excerpt (or `--kitti`), the
/// synthetic cache under `out/cache/`, the sweep in `out/sweep/`.
fn effective_config(args: &Args, out: &Path) -> anyhow::Result<(BenchConfig, PathBuf)> {
    let (text, source, config_dir) = match &args.config {
        Some(p) => (
            std::fs::read_to_string(p)
                .with_context(|| format!("reading {}", p.display()))
                .map_err(bad_input)?,
            p.display().to_string(),
            super::sweep::config_folder(p),
        ),
        // The built-in config's paths are the checkout's (where its run folder is committed).
        None => (
            PAPER_CONFIG.to_string(),
            "paper.json (built in)".to_string(),
            match crate::workspace::find() {
                Some(checkout) => checkout,
                None => std::env::current_dir()?,
            },
        ),
    };
    let mut config: BenchConfig = vo_config::from_json_str(&text, &source).map_err(bad_input)?;
    restrict_detectors(&mut config, args.detectors.as_deref(), &source)?;
    for d in &mut config.datasets {
        if d.synthetic.is_some() {
            let leaf = Path::new(&d.kitti_root)
                .file_name()
                .map(PathBuf::from)
                .unwrap_or_else(|| PathBuf::from("synthetic"));
            d.kitti_root = out.join("cache").join(leaf).display().to_string();
        } else if d.display_name() == KITTI_DATASET && args.config.is_none() && args.kitti.is_none()
        {
            // With --kitti this dataset is replaced below, so no checkout is needed.
            d.kitti_root = crate::workspace::carried_kitti_root()?
                .display()
                .to_string();
        }
    }
    if let Some(root) = &args.kitti {
        let sequence = args
            .sequence
            .clone()
            .unwrap_or_else(|| DEFAULT_FULL_SEQUENCE.to_string());
        let seq = KittiSequence::open(root, &sequence, CameraPair::Gray, FrameSelection::default())
            .map_err(bad_input)?;
        if seq.ground_truth().is_none() {
            return Err(bad_input(anyhow::anyhow!(
                "{}: sequence {sequence} has no ground truth (poses/{sequence}.txt); the drift \
                 study needs it",
                root.display()
            )));
        }
        let n = seq.len();
        let Some(d) = config
            .datasets
            .iter_mut()
            .find(|d| d.display_name() == KITTI_DATASET)
        else {
            return Err(bad_input(anyhow::anyhow!(
                "{source}: no dataset named {KITTI_DATASET:?} for --kitti to replace"
            )));
        };
        d.kitti_root = std::path::absolute(root)?.display().to_string();
        d.sequence = sequence;
        d.first = 0;
        d.last = None;
        d.step = 1;
        let old_labels: Vec<String> = d.scenes.iter().map(|s| s.label.clone()).collect();
        d.scenes = (0..FULL_SEQUENCE_SCENES)
            .map(|k| {
                let frame = seq.frame_number(k * (n - 1) / (FULL_SEQUENCE_SCENES - 1).max(1));
                vo_config::SceneSpec {
                    label: format!("frame {frame:06}"),
                    frames: vec![frame],
                }
            })
            .collect();
        let first_scene = d.scenes[0].label.clone();
        // The full sequence is the drift route: the synthetic one is not needed.
        let synthetic: Vec<String> = config
            .datasets
            .iter()
            .filter(|d| d.synthetic.is_some())
            .map(|d| d.display_name())
            .collect();
        config.datasets.retain(|d| d.synthetic.is_none());
        for e in &mut config.experiments {
            e.datasets.retain(|n| !synthetic.contains(n));
            // A long route in windows as long as the carried one's would be hundreds of units
            // of a few metres each; a sequence shorter than one window is one unit.
            if e.windows.is_some() {
                e.windows = Some(vo_config::VoWindows {
                    length_frames: FULL_SEQUENCE_WINDOW_FRAMES.min(n),
                });
            }
            // Experiments on one named scene move to the first chosen frame.
            if !e.scenes.is_empty() && e.scenes.iter().all(|s| old_labels.contains(s)) {
                e.scenes = vec![first_scene.clone()];
            }
        }
    }
    config.output = Some(out.join("sweep").display().to_string());
    // Paths inside the config's folder (the checkout, for the built-in config) are kept
    // relative to it, so a run folder reads the same from every clone: the committed
    // results/paper/sweep is this run's, wherever the checkout is.
    for d in &mut config.datasets {
        d.kitti_root = relative_inside(&d.kitti_root, &config_dir)?;
    }
    config.output = config
        .output
        .as_deref()
        .map(|o| relative_inside(o, &config_dir))
        .transpose()?;
    let mut v = vo_config::Validator::new();
    vo_config::Validate::validate(&config, &mut v);
    v.finish(&source).map_err(bad_input)?;
    Ok((config, config_dir))
}

pub(crate) fn read_records(path: &Path) -> anyhow::Result<Vec<Record>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{}: line {}: not a sweep record", path.display(), i + 1))
        })
        .collect()
}

/// Writes the tables (Markdown and CSV) into `dir`.
pub fn write_tables(set: &tables::TableSet, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, text) in table_files(set)? {
        vo_dataset::write_atomic(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}

/// Every file of `tables/`: each table as Markdown and CSV, then the comparisons.
pub fn table_files(set: &tables::TableSet) -> anyhow::Result<Vec<(String, String)>> {
    let mut files = Vec::new();
    for (g, _) in &set.pairs {
        files.push((format!("{}.md", g.id), g.to_markdown()));
        files.push((format!("{}.csv", g.id), g.to_csv()));
    }
    files.extend(resolved_files(&set.resolved)?);
    Ok(files)
}

/// The comparisons' files in `tables/`: `resolved_<metric>.md` as `vobench compare` prints it,
/// and `.json` as `compare --json` does.
pub fn resolved_files(
    r: &crate::paper::resolved::Resolved,
) -> anyhow::Result<Vec<(String, String)>> {
    let mut files = Vec::new();
    for c in &r.comparisons {
        files.push((
            format!("resolved_{}.md", c.metric),
            crate::comparison::to_markdown(c),
        ));
        files.push((
            format!("resolved_{}.json", c.metric),
            serde_json::to_string_pretty(c)? + "\n",
        ));
    }
    Ok(files)
}

/// The tables of a run folder, rebuilt from its `sweep/records.jsonl`.
#[cfg(test)]
pub fn tables_from_run(out: &Path) -> anyhow::Result<tables::TableSet> {
    let records = read_records(&out.join("sweep").join("records.jsonl"))?;
    Ok(tables::build_all(&records))
}

/// The effective config with every dataset path absolute, written where the cluster tasks read
/// it: they run in other folders.
fn absolute_config(mut config: BenchConfig, config_dir: &Path) -> anyhow::Result<BenchConfig> {
    for d in &mut config.datasets {
        let p = Path::new(&d.kitti_root);
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            config_dir.join(p)
        };
        d.kitti_root = std::path::absolute(&p)?.display().to_string();
    }
    Ok(config)
}

/// `reproduce --slurm`: submits the sweep as an array job and `reproduce --from-sweep` after it.
fn submit_to_slurm(args: &Args) -> anyhow::Result<()> {
    if args.control.resume {
        return Err(bad_input(anyhow::anyhow!(
            "--resume is implied on a cluster: a task skips the jobs that have a record"
        )));
    }
    super::slurm::check_flags(&args.submit)?;
    let out = super::slurm::absolute(&crate::workspace::output_dir(
        args.out.as_ref(),
        Path::new(DEFAULT_OUT),
    )?)?;
    refuse_dirty_results(&out, args.allow_dirty)?;
    let (config, config_dir) = effective_config(args, &out)?;
    let config = absolute_config(config, &config_dir)?;
    let run_dir = out.join("sweep");
    vo_harness::run_folder::check_run_folder(&run_dir, &config)
        .map_err(super::sweep::harness_error)?;
    let slurm_dir = out.join(super::slurm::SLURM_DIR);
    std::fs::create_dir_all(&slurm_dir)
        .with_context(|| format!("creating {}", slurm_dir.display()))?;
    let config_path = slurm_dir.join("paper.json");
    // The synthetic route is rendered here, once, into the shared cache; the tasks reuse it.
    let plan = vo_harness::sweep::plan_config(
        &config,
        &slurm_dir,
        args.submit.costs.as_deref(),
        None,
        true,
    )
    .map_err(super::sweep::harness_error)?;
    let tasks = super::slurm::task_count(&args.submit, &plan)?;
    let plan = plan.split(tasks);
    if !args.submit.dry_run {
        vo_dataset::write_atomic(&config_path, &serde_json::to_vec_pretty(&config)?)?;
    }
    let costs = super::slurm::frozen_costs(&args.submit, &slurm_dir)?;
    let mut task_command =
        super::slurm::sweep_task_command(&config_path, &run_dir, &args.submit, costs.as_deref())?;
    task_command.push("--isolate-table7-memory".into());
    if args.control.exclusive_timing {
        task_command.push("--exclusive-timing".into());
    }
    let program = super::slurm::this_program()?;
    let mut final_command = vec![
        program,
        "reproduce".into(),
        "--from-sweep".into(),
        run_dir.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    if let Some(k) = &args.kitti {
        final_command.extend([
            "--kitti".into(),
            super::slurm::absolute(k)?.display().to_string(),
        ]);
    }
    if let Some(seq) = &args.sequence {
        final_command.extend(["--sequence".into(), seq.clone()]);
    }
    if args.allow_dirty {
        final_command.push("--allow-dirty".into());
    }
    super::slurm::submit(&super::slurm::Submission {
        name: &config.name,
        run_dir: &run_dir,
        slurm_dir: &slurm_dir,
        config: &config,
        plan: &plan,
        task_command,
        final_command,
        flags: &args.submit,
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.slurm {
        return submit_to_slurm(&args);
    }
    let options = args.control.options(None)?;
    let jobs = options.jobs;
    let started = std::time::Instant::now();
    let out = crate::workspace::output_dir(args.out.as_ref(), Path::new(DEFAULT_OUT))?;
    refuse_dirty_results(&out, args.allow_dirty)?;
    if let Some(dir) = &args.from_sweep {
        super::sweep::merge_and_report(dir)?;
        let (config, plan) =
            vo_harness::run_folder::read_run_files(dir).map_err(super::sweep::harness_error)?;
        let mut records = read_records(&dir.join("records.jsonl"))?;
        if let Some(only) = &args.detectors {
            records.retain(|r| only.contains(&r.detector()));
        }
        let timing = format!(
            "a cluster run of {} task(s) (sweep in {}), each task timing its jobs on its own CPUs",
            plan.shards.unwrap_or(1),
            dir.display()
        );
        return write_outputs(
            &args,
            &out,
            &config,
            &plan.config_dir,
            &records,
            &options,
            timing,
            started,
        );
    }
    let (config, config_dir) = effective_config(&args, &out)?;
    // Table 7's memory: each of its jobs also run alone in a child process, so the jobs on
    // the other workers (3840×2160 KAZE among them) do not count in it. A child per job
    // rather than exclusive execution in this process: here the allocator keeps memory that
    // earlier jobs freed, which would serve the job without the resident size growing.
    let probe = super::measure_memory::probe(tables::is_table7_job)?;
    let earlier = if options.resume {
        None
    } else {
        let sweep_dir = vo_harness::sweep::default_out_dir(&config, &config_dir);
        set_earlier_run_aside(&sweep_dir, &config)?
    };
    let outcome =
        super::sweep::run_sweep_reporting_with(&config, &config_dir, &options, Some(&probe))?;
    println!(
        "sweep      {} jobs ({} resumed, {} run, {} failed) in {:.1} s with {jobs} worker(s)",
        outcome.planned,
        outcome.skipped,
        outcome.ran,
        outcome.failed.len(),
        outcome.wall_s
    );
    super::sweep::print_memory(&outcome);
    if let Some((id, e)) = outcome.failed.first() {
        anyhow::bail!(
            "{} job(s) failed (first: {id}: {e}); --resume retries them",
            outcome.failed.len()
        );
    }
    if let Some(aside) = earlier {
        std::fs::remove_dir_all(&aside)
            .with_context(|| format!("removing the earlier run {}", aside.display()))?;
    }
    let records = read_records(&outcome.out_dir.join("records.jsonl"))?;
    let timing = format!(
        "{} worker(s), {} timing",
        jobs,
        if args.control.exclusive_timing {
            "exclusive (one timed section at a time)"
        } else {
            "concurrent (timed while other jobs ran)"
        }
    );
    write_outputs(
        &args,
        &out,
        &config,
        &config_dir,
        &records,
        &options,
        timing,
        started,
    )
}

/// What each dataset is, for figure titles: "KITTI 06, frames 0–10", "synthetic turn route
/// (vo-synth), 160 frames".
fn data_titles(config: &BenchConfig) -> figures::DataTitles {
    config
        .datasets
        .iter()
        .map(|d| {
            let title = match &d.synthetic {
                Some(s) => format!(
                    "synthetic {} route (vo-synth), {} frames",
                    format!("{:?}", s.route).to_lowercase(),
                    s.frames
                        .map(|f| f.to_string())
                        .unwrap_or_else(|| "all".into())
                ),
                None => format!(
                    "KITTI {}, frames {}–{}",
                    d.sequence,
                    d.first,
                    d.last
                        .map(|l| l.to_string())
                        .unwrap_or_else(|| "last".into())
                ),
            };
            (d.display_name(), title)
        })
        .collect()
}

/// The tables, figures, overlays and report of a finished sweep's records.
#[allow(clippy::too_many_arguments)]
fn write_outputs(
    args: &Args,
    out: &Path,
    config: &BenchConfig,
    config_dir: &Path,
    records: &[Record],
    options: &vo_harness::sweep::SweepOptions,
    timing: String,
    started: std::time::Instant,
) -> anyhow::Result<()> {
    let out = out.to_path_buf();
    let set = tables::build_all(records);
    write_tables(&set, &out.join("tables"))?;
    let figure_set = figures::write_all(records, &set, &data_titles(config), &out.join("figures"))?;
    for s in &figure_set.skipped {
        println!("not drawn  {}: {}", s.stem, s.reason);
    }
    let overlay_list = overlay::write_all(
        config,
        config_dir,
        &out.join("overlays"),
        options.jobs,
        options.memory_budget.as_ref(),
    )?;

    let rel = |p: &Path| p.strip_prefix(&out).unwrap_or(p).display().to_string();
    let data =
        config
            .datasets
            .iter()
            .map(|d| match &d.synthetic {
                Some(s) => format!(
                "`{}`: synthetic {:?} route (vo-synth, seed {}), {} frames, exact ground truth; \
                 rendered into `{}` (reused while identical).",
                d.display_name(),
                s.route,
                s.seed,
                s.frames.map(|f| f.to_string()).unwrap_or_else(|| "all".into()),
                rel(Path::new(&d.kitti_root))
            ),
                None => format!(
                    "`{}`: KITTI sequence {} frames {}–{}, scenes {}.",
                    d.display_name(),
                    d.sequence,
                    d.first,
                    d.last
                        .map(|l| l.to_string())
                        .unwrap_or_else(|| "last".into()),
                    d.scenes
                        .iter()
                        .map(|s| format!("{} = frame {:?}", s.label, s.frames))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })
            .collect();
    let mut command = String::from("vobench reproduce");
    if let Some(k) = &args.kitti {
        command.push_str(&format!(" --kitti {}", k.display()));
    }
    if let Some(s) = &args.sequence {
        command.push_str(&format!(" --sequence {s}"));
    }
    let ctx = report::RunContext {
        cpu: crate::machine::cpu_model(),
        cores: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        opencv: vo_vision::opencv_version(),
        commit: crate::machine::git_commit(&out),
        data,
        timing,
        memory: "each Table 7 job run again alone, in a fresh vobench process (process \
                 baseline = its resident size once the images are ready; job's own = its peak \
                 while it builds the detector, detects, describes and matches − the baseline); \
                 timings and CPU % are the sweep's"
            .into(),
        command,
        figures: figure_set
            .written
            .iter()
            .map(|f| (rel(&f.stem), f.caption.clone()))
            .collect(),
        skipped_figures: figure_set
            .skipped
            .iter()
            .map(|s| (s.stem.clone(), s.reason.clone()))
            .collect(),
        overlays: overlay_list,
    };
    let md = report::render(&set, &ctx);
    let report_path = out.join("report.md");
    vo_dataset::write_atomic(&report_path, md.as_bytes())?;
    let html_started = std::time::Instant::now();
    let html = crate::paper::report_html::render(&set, &ctx, &out)?;
    let html_path = out.join("report.html");
    vo_dataset::write_atomic(&html_path, html.as_bytes())?;
    let html_ms = html_started.elapsed().as_secs_f64() * 1e3;
    println!("tables     {}", out.join("tables").display());
    println!("figures    {}", out.join("figures").display());
    println!("overlays   {}", out.join("overlays").display());
    println!("report     {}", report_path.display());
    println!(
        "html       {} ({:.0} kB, {html_ms:.0} ms)",
        html_path.display(),
        html.len() as f64 / 1e3
    );
    println!("done in {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_dirty_tree_writing_into_results_is_refused() {
        let results = Path::new("/c/results");
        let why = dirty_results_refusal(Path::new("/c/results/paper"), results, "abc1234-dirty");
        assert!(why.is_some_and(|w| w.contains("commit abc1234,")));
        for (out, commit) in [
            ("/c/results/paper", "abc1234"),
            ("/c/results/paper", "unknown"),
            ("/c/elsewhere/paper", "abc1234-dirty"),
            ("/c/results-old/paper", "abc1234-dirty"),
        ] {
            assert_eq!(
                dirty_results_refusal(Path::new(out), results, commit),
                None,
                "{out} {commit}"
            );
        }
    }

    #[test]
    fn a_folder_that_does_not_exist_yet_resolves_through_its_existing_part() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().canonicalize().unwrap();
        std::fs::create_dir(real.join("a")).unwrap();
        let through_dots = real.join("a/../b/c");
        assert_eq!(resolved(&through_dots).unwrap(), real.join("b/c"));
    }

    fn committed() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../results/paper")
    }

    /// The committed tables and report are what the committed records give: regenerating them
    /// costs milliseconds where a rerun costs minutes.
    #[test]
    fn committed_tables_and_report_follow_from_the_committed_records() {
        let out = committed();
        let set = tables_from_run(&out).unwrap();
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        let files = table_files(&set).unwrap();
        assert_eq!(
            files.len(),
            2 * set.pairs.len() + 4,
            "each table as Markdown and CSV; APE and frame time compared, Markdown and JSON"
        );
        for (name, text) in files {
            let path = out.join("tables").join(&name);
            let committed = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(
                committed,
                text,
                "{} differs from its records",
                path.display()
            );
        }
        for (g, paper) in &set.pairs {
            assert!(
                report.contains(&g.to_markdown_body()),
                "report.md: {}",
                g.id
            );
            if let Some(p) = paper {
                assert!(
                    report.contains(&g.ratio_to(p).to_markdown_body()),
                    "report.md: ratios of {}",
                    g.id
                );
            }
        }
        assert!(report.contains(&crate::paper::resolved::reading(&set.resolved)));
    }

    /// Two deterministic keypoint counts re-measured on the carried images agree with the
    /// committed records (the records are this code's, not stale).
    #[test]
    fn committed_keypoint_counts_are_re_measured() {
        let records = read_records(&committed().join("sweep/records.jsonl")).unwrap();
        let seq = KittiSequence::open(
            &vo_dataset::testdata::carried_kitti_root(),
            vo_dataset::testdata::CARRIED_KITTI_SEQUENCE,
            CameraPair::Gray,
            FrameSelection::default(),
        )
        .unwrap();
        let mut checked = 0;
        for detector in [vo_config::DetectorKind::Fast, vo_config::DetectorKind::Orb] {
            let (job, m) = records
                .iter()
                .find_map(|r| match r {
                    Record::Image {
                        job, measurement, ..
                    } if job.dataset == KITTI_DATASET
                        && job.detector == detector
                        && job.resolution == vo_config::Resolution::Native
                        && job.degradation == "original" =>
                    {
                        Some((job, measurement))
                    }
                    _ => None,
                })
                .unwrap_or_else(|| panic!("no native original record of {detector}"));
            let index = (0..seq.len())
                .find(|&i| seq.frame_number(i) == job.frame)
                .unwrap();
            let frame = seq.load(index).unwrap();
            let mut fx = vo_vision::FeatureExtractor::new(
                detector,
                detector.default_descriptor(),
                &vo_config::DetectorParams::default(),
            )
            .unwrap();
            assert_eq!(
                fx.detect(&frame.left).unwrap().len(),
                m.keypoints_left,
                "{detector}"
            );
            assert_eq!(
                fx.detect(&frame.right).unwrap().len(),
                m.keypoints_right,
                "{detector}"
            );
            checked += 1;
        }
        assert_eq!(checked, 2);
    }
}
