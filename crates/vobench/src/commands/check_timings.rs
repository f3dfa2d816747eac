use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_config::DetectorKind;
use vo_dataset::StereoDataset;
use vo_timing::{
    judge, CpuInfo, Figure, Outcome, RowVerdict, Samples, TimingBaselines, TimingReport,
    BASELINE_FORMAT, DEFAULT_MAX_SPREAD, DEFAULT_TOLERANCE,
};
use vo_vision::simd;
use vo_vision::timing::{measure_stages, reference_workload_ms, stage_kernels};

use crate::dataset_args::DatasetArgs;
use crate::exit::{bad_input, Finished, EXIT_REGRESSION, EXIT_TOO_NOISY};
use crate::machine::{cpu_features, cpu_model, machine_description};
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
    /// Odometry configuration (JSON).
    #[arg(long, value_name = "JSON")]
    pub config: Option<PathBuf>,
    /// Test-only: repeat each detection this many times (1–100), a deliberate slowdown
    /// without a code edit, to show the check catches it. Hidden from --help.
    #[arg(long, hide = true, default_value_t = 1)]
    pub repeat_detection: u32,
    /// Write this run's figures into the baseline as the set of this run's kernel level
    /// (replacing that level's set; the other levels' sets stay).
    #[arg(long)]
    pub update: bool,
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
    let baseline_path = match args.baseline.clone() {
        Some(path) => path,
        None => crate::workspace::path_in_checkout(
            Path::new(DEFAULT_BASELINE),
            "timing baseline",
            "--baseline FILE",
        )?,
    };
    if !(1..=100).contains(&args.repeat_detection) {
        return Err(bad_input(anyhow::anyhow!(
            "--repeat-detection must be in 1..=100, got {}",
            args.repeat_detection
        )));
    }
    let mut base_config: vo_config::OdometryConfig = load_config(args.config.as_ref())?;
    base_config.detector_params.repeat_detection = args.repeat_detection;
    vo_vision::set_threads(1)?;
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
    // Each detector's front-end, and FAST's with the sliding window behind it (the issue-34
    // speed target is FAST's): its figures are `fast+window/…`.
    let mut runs: Vec<(String, vo_config::OdometryConfig)> = detectors
        .iter()
        .map(|&d| {
            let mut config = base_config.clone();
            config.detector = d;
            (d.to_string(), config)
        })
        .collect();
    if detectors.contains(&DetectorKind::Fast) {
        let mut config = base_config.clone();
        config.detector = DetectorKind::Fast;
        if config.backend.window().is_none() {
            config.backend = vo_config::Backend::Window(Default::default());
        }
        runs.push((format!("{}+window", DetectorKind::Fast), config));
    }

    let bar = indicatif::ProgressBar::new((args.repeats * runs.len()) as u64);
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
    let mut kernels: BTreeMap<String, String> = BTreeMap::new();
    for repeat in 0..args.repeats {
        for (d, config) in &runs {
            bar.set_message(format!("{d} (repeat {})", repeat + 1));
            let ref_before = reference_workload_ms()?;
            let s = measure_stages(&frames, seq.rig(), config, 1)?;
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
                ("window", &s.window),
            ] {
                let key = format!("{d}/{stage}");
                kernels
                    .entry(key.clone())
                    .or_insert_with(|| stage_kernels(config, stage));
                for v in values {
                    normalized
                        .entry(key.clone())
                        .or_default()
                        .push(v / local_reference);
                    raw.entry(key.clone()).or_default().push(*v);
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
                kernels: kernels.get(key).cloned().unwrap_or_default(),
            },
        );
    }
    let now = TimingReport {
        machine: machine_description(),
        cpu: CpuInfo {
            model: cpu_model(),
            features: cpu_features(),
        },
        kernel_level: simd::active().name().into(),
        note: None,
        reference,
        frames: n,
        figures,
    };
    let read = || -> anyhow::Result<TimingBaselines> {
        let text = std::fs::read_to_string(&baseline_path).with_context(|| {
            format!(
                "reading the baseline {} (write one with --update)",
                baseline_path.display()
            )
        })?;
        TimingBaselines::parse(&text).with_context(|| format!("{}", baseline_path.display()))
    };

    if args.update {
        // Other levels' sets stay; a file that is not a baseline is not overwritten.
        let mut baselines = if baseline_path.exists() {
            read().map_err(bad_input)?
        } else {
            TimingBaselines {
                format: BASELINE_FORMAT,
                sets: Vec::new(),
            }
        };
        let (level, figures, reference) = (
            now.kernel_level.clone(),
            now.figures.len(),
            now.reference.median_ms,
        );
        baselines.update(now);
        if let Some(dir) = baseline_path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        vo_dataset::write_atomic(&baseline_path, &serde_json::to_vec_pretty(&baselines)?)
            .with_context(|| format!("writing {}", baseline_path.display()))?;
        let levels: Vec<&str> = baselines
            .sets
            .iter()
            .map(|s| s.kernel_level.as_str())
            .collect();
        println!(
            "baseline   {}: set {level} written ({figures} figures, reference {reference:.2} ms on {}); sets now: {}",
            baseline_path.display(),
            machine_description(),
            levels.join(", ")
        );
        return Ok(());
    }
    let baselines = read().map_err(bad_input)?;
    let (rows, outcome) = judge(&baselines, &now, args.tolerance, args.max_spread);
    println!("baseline   {}", baseline_path.display());
    for set in &baselines.sets {
        println!(
            "  set {:<7} {}; reference {:.2} ms{}",
            set.kernel_level,
            set.machine,
            set.reference.median_ms,
            set.note
                .as_deref()
                .map(|n| format!(" ({n})"))
                .unwrap_or_default()
        );
    }
    println!(
        "now        {}; reference {:.2} ms",
        now.machine, now.reference.median_ms
    );
    println!(
        "kernels    {} (this CPU runs up to {}{})",
        now.kernel_level,
        simd::cpu_level(),
        std::env::var(simd::SIMD_ENV)
            .map(|v| format!("; {}={v}", simd::SIMD_ENV))
            .unwrap_or_default()
    );
    println!(
        "{:<22} {:>9} {:>9} {:>7} {:>7}  {:<7} {:<34} verdict",
        "figure", "baseline", "now", "ratio", "spread", "vs set", "kernels"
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
            RowVerdict::NoKernelBaseline => "NO BASELINE FOR THIS KERNEL SET",
            RowVerdict::Missing => "missing",
        };
        println!(
            "{:<22} {:>9} {:>9} {:>7} {:>7}  {:<7} {:<34} {verdict}",
            r.key,
            fmt(r.baseline, 4),
            fmt(r.now, 4),
            fmt(r.ratio, 2),
            fmt(r.spread, 2),
            r.baseline_set.as_deref().unwrap_or("-"),
            r.kernels
        );
    }
    let unjudged = rows
        .iter()
        .filter(|r| r.verdict == RowVerdict::NoKernelBaseline)
        .count();
    if unjudged > 0 {
        let note = format!(
            "NOTE: {unjudged} figure(s) have NO BASELINE FOR THIS KERNEL SET ({}): they were not judged. \
             `vobench check-timings --update` on this machine adds the set to {}.",
            now.kernel_level,
            baseline_path.display()
        );
        println!("{note}");
        eprintln!("{note}");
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
