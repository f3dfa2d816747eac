//! `vobench compare RUN_DIR`: which detectors a sweep's VO runs tell apart, on one metric.
//! The units are what the runs replicate over (datasets, windows of them: `vo.windows`); trials
//! (`trials`) are averaged within a unit first, so RANSAC seeds never pass for data.

use std::path::{Path, PathBuf};

use vo_harness::units::{unit_table, UnitMetric};
use vo_metrics::comparison::{DEFAULT_ALPHA, DEFAULT_RESAMPLES, DEFAULT_SEED};

use clap::ValueEnum;
use vo_harness::record::Record;

use crate::comparison::{compare, options, to_markdown};
use crate::exit::bad_input;
use crate::run_setup::BackendArg;

#[derive(clap::Args)]
pub struct Args {
    /// A sweep's run folder (its records.jsonl), or a records.jsonl file.
    pub run: PathBuf,
    /// What to compare: ape (APE after SE(3) alignment, mm), t_rel (KITTI %, units of 100 m
    /// and more), rpe (mean frame-to-frame translation error, mm), frame_ms (median frame
    /// time), lost (frames lost, %). Lower is better for each.
    #[arg(long, default_value = "ape", value_parser = parse_metric)]
    pub metric: UnitMetric,
    /// Significance level over all pairs (Holm's correction).
    #[arg(long, default_value_t = DEFAULT_ALPHA)]
    pub alpha: f64,
    #[command(flatten)]
    pub bootstrap: BootstrapArgs,
    /// Compare only the runs of this back-end (a sweep over `vo.backends` holds both). Default:
    /// every run, each back-end a method of its own ("FAST + window").
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// Print the comparison as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// The intervals' resampling, as every command over units takes it.
#[derive(clap::Args)]
pub struct BootstrapArgs {
    /// Bootstrap resamples of each interval.
    #[arg(long, default_value_t = DEFAULT_RESAMPLES)]
    pub resamples: usize,
    /// Seed of the bootstrap's resampling (the same seed, the same intervals).
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
}

pub(crate) fn parse_metric(s: &str) -> Result<UnitMetric, String> {
    UnitMetric::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = UnitMetric::ALL.iter().map(|m| m.name()).collect();
        format!("not a metric: {s:?} (one of {})", names.join(", "))
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let path = records_path(&args.run);
    let mut records = super::reproduce::read_records(&path).map_err(bad_input)?;
    if let Some(backend) = args.backend {
        records.retain(|r| match r {
            Record::Vo { job, .. } => backend.is(&job.backend),
            _ => true,
        });
        if !records.iter().any(|r| matches!(r, Record::Vo { .. })) {
            return Err(bad_input(anyhow::anyhow!(
                "{}: no VO runs with the back-end {}",
                path.display(),
                backend
                    .to_possible_value()
                    .map_or("?".into(), |v| v.get_name().to_string())
            )));
        }
    }
    let table = unit_table(&records, args.metric)
        .map_err(|e| bad_input(anyhow::Error::new(e).context(path.display().to_string())))?;
    let options = options(args.alpha, args.bootstrap.resamples, args.bootstrap.seed);
    let report = compare(&path.display().to_string(), &table, &options).map_err(bad_input)?;
    crate::comparison::print(args.json, &report, to_markdown)
}

pub(crate) fn records_path(run: &Path) -> PathBuf {
    if run.is_dir() {
        run.join("records.jsonl")
    } else {
        run.to_path_buf()
    }
}
