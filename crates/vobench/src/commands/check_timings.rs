use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_config::DetectorKind;
use vo_dataset::StereoDataset;
use vo_timing::{
    judge, Figure, Outcome, RowVerdict, Samples, TimingReport, DEFAULT_MAX_SPREAD,
    DEFAULT_TOLERANCE,
};
use vo_vision::timing::{measure_stages, reference_workload_ms};

use crate::dataset_args::DatasetArgs;
use crate::exit::{bad_input, Finished, EXIT_REGRESSION, EXIT_TOO_NOISY};
use crate::machine::machine_description;
use crate::run_setup::load_config;

/// The committed baseline, relative to the workspace root.
const DEFAULT_BASELINE: &str = "results/baselines/timings.json";

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Baseline to compare with (or to write with --update).
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Allowed slowdown as a fraction (0.30: 30 % slower fails).
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Largest spread (interquartile range / median) of a figure's repeats that can be judged.
    #[arg(long, default_value_t = DEFAULT_MAX_SPREAD)]
    pub max_spread: f64,
    /// Repeats of each measurement.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Frames per repeat (from the first selected frame).
    #[arg(long, default_value_t = 5)]
    pub frames: usize,
    /// Detectors to time (comma-separated). Default: the paper's five.
    #[arg(long, value_delimiter = ',')]
    pub detectors: Option<Vec<DetectorKind>>,
    /// Odometry configuration (JSON). Its `detector_params.debug_repeat_detection` knob slows
    /// detection down on purpose, to show the check catches it.
    #[arg(long, value_name = "JSON")]
    pub config: Option<PathBuf>,
    /// Rewrite the baseline with this run's figures.
    #[arg(long)]
    pub update: bool,
}

fn default_baseline() -> PathBuf {
    crate::workspace::path_in_checkout_or_exit(
        Path::new(DEFAULT_BASELINE),
        "timing baseline",
        "--baseline FILE",
    )
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.tolerance > 0.0 && args.tolerance.is_finite()) {
        return Err(bad_input(anyhow::anyhow!(
            "--tolerance must be positive, got {}",
            args.tolerance
        )));
    }
    if args.repeats < 3 || args.frames < 2 {
        return Err(bad_input(anyhow::anyhow!("--repeats must be ≥ 3 and --frames ≥ 2 (a spread needs repeats; timing needs a tracked frame)")));
    }
    let baseline_path = args.baseline.clone().unwrap_or_else(default_baseline);
    let base_config: vo_config::OdometryConfig = load_config(args.config.as_ref())?;
    vo_vision::set_opencv_threads(1)?;
    let seq = args.dataset.open()?;
    let n = args.frames.min(seq.len());
    let frames = (0..n)
        .map(|i| seq.load(i))
        .collect::<Result<Vec<_>, _>>()
        .map_err(bad_input)?;
    let detectors = args
        .detectors
        .clone()
        .unwrap_or_else(|| DetectorKind::PAPER.to_vec());

    let bar = indicatif::ProgressBar::new((args.repeats * detectors.len()) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("timing {msg} [{bar:30}] {pos}/{len}, ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    // Repeats outermost, each with its own reference sample next to the measurements it
    // normalises: load that comes and goes during the run then scales both alike.
    let mut reference = Vec::new();
    let mut normalized: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut raw: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for repeat in 0..args.repeats {
        for d in &detectors {
            bar.set_message(format!("{d} (repeat {})", repeat + 1));
            let ref_before = reference_workload_ms()?;
            let mut config = base_config.clone();
            config.detector = *d;
            let s = measure_stages(&frames, seq.rig(), &config, 1)?;
            let ref_after = reference_workload_ms()?;
            let local_reference = 0.5 * (ref_before + ref_after);
            reference.extend([ref_before, ref_after]);
            for (stage, values) in [
                ("detect", &s.detect),
                ("describe", &s.describe),
                ("stereo_match", &s.stereo_match),
                ("temporal_match", &s.temporal_match),
                ("pnp", &s.pnp),
                ("vo_frame", &s.vo_frame),
            ] {
                for v in values {
                    let key = format!("{d}/{stage}");
                    normalized
                        .entry(key.clone())
                        .or_default()
                        .push(v / local_reference);
                    raw.entry(key).or_default().push(*v);
                }
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let reference = Samples::from_ms(&reference).context("no reference timing")?;
    let mut figures = BTreeMap::new();
    for (key, values) in &normalized {
        let (Some(norm), Some(samples)) = (
            Samples::from_ms(values),
            raw.get(key).and_then(|r| Samples::from_ms(r)),
        ) else {
            continue;
        };
        // The judged spread is that of the normalised figure.
        let samples = Samples {
            spread: norm.spread,
            ..samples
        };
        figures.insert(
            key.clone(),
            Figure {
                samples,
                normalized: norm.median_ms,
            },
        );
    }
    let now = TimingReport {
        machine: machine_description(),
        reference,
        frames: n,
        figures,
    };

    if args.update {
        if let Some(dir) = baseline_path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        vo_dataset::write_atomic(&baseline_path, &serde_json::to_vec_pretty(&now)?)
            .with_context(|| format!("writing {}", baseline_path.display()))?;
        println!(
            "baseline   {} ({} figures, reference {:.2} ms on {})",
            baseline_path.display(),
            now.figures.len(),
            now.reference.median_ms,
            now.machine
        );
        return Ok(());
    }
    let text = std::fs::read_to_string(&baseline_path)
        .with_context(|| {
            format!(
                "reading the baseline {} (write one with --update)",
                baseline_path.display()
            )
        })
        .map_err(bad_input)?;
    let baseline: TimingReport = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a timing baseline", baseline_path.display()))
        .map_err(bad_input)?;
    let (rows, outcome) = judge(&baseline, &now, args.tolerance, args.max_spread);
    println!(
        "baseline   {} ({})",
        baseline_path.display(),
        baseline.machine
    );
    println!(
        "now        {}; reference {:.2} ms (baseline {:.2} ms)",
        now.machine, now.reference.median_ms, baseline.reference.median_ms
    );
    println!(
        "{:<22} {:>9} {:>9} {:>7} {:>7}  verdict",
        "figure", "baseline", "now", "ratio", "spread"
    );
    let fmt =
        |v: Option<f64>, p: usize| v.map(|x| format!("{x:.p$}")).unwrap_or_else(|| "-".into());
    for r in &rows {
        let verdict = match r.verdict {
            RowVerdict::Ok => "ok",
            RowVerdict::Faster => "faster",
            RowVerdict::Regression => "REGRESSION",
            RowVerdict::Noisy => "too noisy",
            RowVerdict::New => "new",
            RowVerdict::Missing => "missing",
        };
        println!(
            "{:<22} {:>9} {:>9} {:>7} {:>7}  {verdict}",
            r.key,
            fmt(r.baseline, 4),
            fmt(r.now, 4),
            fmt(r.ratio, 2),
            fmt(r.spread, 2)
        );
    }
    match outcome {
        Outcome::Pass => {
            println!(
                "verdict    pass: every figure within {:.0} % of the baseline",
                args.tolerance * 100.0
            );
            Ok(())
        }
        Outcome::Regression => {
            println!(
                "verdict    REGRESSION: a figure is more than {:.0} % slower than the baseline",
                args.tolerance * 100.0
            );
            Err(anyhow::Error::new(Finished(EXIT_REGRESSION)))
        }
        Outcome::TooNoisy => {
            println!(
                "verdict    too noisy to judge: a figure out of tolerance has a spread over {:.0} %; run again on a quieter machine",
                args.max_spread * 100.0
            );
            Err(anyhow::Error::new(Finished(EXIT_TOO_NOISY)))
        }
    }
}
