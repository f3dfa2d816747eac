//! `vobench bench`: the stereo odometry's time per frame against the floor of OpenCV's own
//! detect + describe, per detector, with OpenCV at one thread; and, on request, a sweep's
//! scaling from one worker to two.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;
use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::StereoDataset;
use vo_harness::sweep::SweepOptions;
use vo_vision::bench::{bench_odometry, BenchResult, RepeatTimes};
use vo_vision::runner::median;

use crate::dataset_args::DatasetArgs;
use crate::exit::bad_input;
use crate::machine::{load_average, machine_description};
use crate::run_setup::load_config;

/// Where results go by default, relative to the workspace root.
const DEFAULT_OUT: &str = "results/bench";
/// The paper's real-time budget per stereo pair (Budzan et al. 2025, Section 3.2.2: 2.5 Hz).
const PAPER_REAL_TIME_BUDGET_MS: f64 = 400.0;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Frames per repeat (from the first selected frame; the first of them only starts the
    /// track and is not timed). Default: all selected frames.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Repeats per detector and mode; medians over repeats are reported.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Detectors (comma-separated; external:NAME for a program speaking the detector
    /// protocol). Default: the paper's five.
    #[arg(long, value_delimiter = ',')]
    pub detectors: Option<Vec<DetectorKind>>,
    /// The external detector's command (split as a shell would, not run by one).
    #[arg(long, value_name = "COMMAND")]
    pub detector_command: Option<String>,
    /// Also time each detector with the left and right extraction on two threads
    /// (`parallel_extraction`).
    #[arg(long)]
    pub parallel: bool,
    /// Back-ends to time each detector with (comma-separated: none, window); with both, the
    /// report gives the window's frame time against the front-end's alone, measured in the
    /// same run. Default: the config's.
    #[arg(long, value_delimiter = ',', value_enum)]
    pub backends: Option<Vec<crate::run_setup::BackendArg>>,
    /// Odometry configuration (JSON) the detectors are applied to.
    #[arg(long, value_name = "JSON")]
    pub config: Option<PathBuf>,
    /// Also run this sweep config with 1 and then 2 workers and report the speed-up.
    #[arg(long, value_name = "BENCH_JSON")]
    pub sweep: Option<PathBuf>,
    /// Output folder for bench.json and bench.md (default: results/bench in the workspace).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the JSON here instead of OUT/bench.json.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct DetectorRow {
    detector: DetectorKind,
    descriptor: String,
    parallel_extraction: bool,
    /// `none` or `window`.
    backend: &'static str,
    /// Medians over repeats.
    frame_ms: f64,
    floor_ms: f64,
    ratio: f64,
    detect_ms: f64,
    describe_ms: f64,
    stereo_match_ms: f64,
    temporal_match_ms: f64,
    pnp_ms: f64,
    window_ms: f64,
    /// With a window and a row of the same detector and mode without one: `frame_ms` over
    /// that row's.
    #[serde(skip_serializing_if = "Option::is_none")]
    frame_over_front_end: Option<f64>,
    other_ms: f64,
    repeats: Vec<RepeatTimes>,
    timed_frames: usize,
    /// The vector kernels the frame ran (see `vo_vision::timing::stage_kernels`).
    kernels: String,
}

#[derive(Debug, Serialize)]
struct SweepScaling {
    config: String,
    jobs: usize,
    one_worker_s: f64,
    two_workers_s: f64,
    speedup: f64,
}

#[derive(Debug, Serialize)]
struct BenchReport {
    machine: String,
    /// The CPU's vector feature flags.
    cpu_features: Vec<String>,
    /// The kernel level the run used, and the best this CPU runs (`VOBENCH_SIMD` caps it).
    kernel_level: String,
    cpu_kernel_level: String,
    opencv: String,
    commit: String,
    load_average_before: Option<[f64; 3]>,
    load_average_after: Option<[f64; 3]>,
    dataset: String,
    frames: usize,
    image_size: (u32, u32),
    /// Median decode time of a stereo pair (both PNGs), outside every other figure.
    load_ms: f64,
    repeats: usize,
    detectors: Vec<DetectorRow>,
    sweep_scaling: Option<SweepScaling>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.repeats == 0 {
        return Err(bad_input(anyhow::anyhow!("--repeats must be at least 1")));
    }
    let base: OdometryConfig = load_config(args.config.as_ref())?;
    // Each back-end asked for, the front-end alone first so the window's row can be set
    // against it.
    let mut backends: Vec<vo_config::Backend> = match &args.backends {
        Some(list) => list.iter().map(|b| b.apply(&base.backend)).collect(),
        None => vec![base.backend.clone()],
    };
    backends.sort_by_key(|b| !b.is_none());
    backends.dedup();
    let out_dir = crate::workspace::output_dir(args.out.as_ref(), Path::new(DEFAULT_OUT))?;
    let json_path = args
        .json
        .clone()
        .unwrap_or_else(|| out_dir.join("bench.json"));
    for dir in [Some(out_dir.as_path()), json_path.parent()]
        .into_iter()
        .flatten()
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    vo_vision::set_threads(1)?;
    let load_before = load_average();

    let root = args.dataset.root()?;
    let seq = args.dataset.open()?;
    let n = args.frames.unwrap_or(seq.len()).min(seq.len());
    if n < 2 {
        return Err(bad_input(anyhow::anyhow!(
            "the benchmark needs at least 2 frames (the first only starts the track), got {n}"
        )));
    }
    let mut load_times = Vec::with_capacity(n);
    let mut frames = Vec::with_capacity(n);
    for i in 0..n {
        let t = Instant::now();
        frames.push(seq.load(i).map_err(bad_input)?);
        load_times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let detectors = args
        .detectors
        .clone()
        .unwrap_or_else(|| DetectorKind::PAPER.to_vec());
    crate::run_setup::attach_detector_command(&detectors, args.detector_command.as_deref())?;
    let modes: &[bool] = if args.parallel {
        &[false, true]
    } else {
        &[false]
    };

    let bar = indicatif::ProgressBar::new((detectors.len() * modes.len() * backends.len()) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("bench {msg} [{bar:30}] {pos}/{len}, ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut rows = Vec::new();
    for &d in &detectors {
        for &parallel in modes {
            let mut front_end_ms = None;
            for backend in &backends {
                bar.set_message(format!(
                    "{d}{}{}",
                    if parallel { " (parallel)" } else { "" },
                    if backend.is_none() { "" } else { " + window" }
                ));
                let mut config = base.clone();
                config.detector = d;
                config.parallel_extraction = parallel;
                config.backend = backend.clone();
                let result = bench_odometry(&frames, seq.rig(), &config, args.repeats)?;
                let mut r = row(d, &config, parallel, result);
                if backend.is_none() {
                    front_end_ms = Some(r.frame_ms);
                } else {
                    r.frame_over_front_end = front_end_ms.map(|f| r.frame_ms / f);
                }
                rows.push(r);
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();

    let sweep_scaling = match &args.sweep {
        Some(path) => Some(sweep_scaling(path, &out_dir)?),
        None => None,
    };

    let report = BenchReport {
        machine: machine_description(),
        cpu_features: crate::machine::cpu_features(),
        kernel_level: vo_vision::simd::active().name().into(),
        cpu_kernel_level: vo_vision::simd::cpu_level().name().into(),
        opencv: vo_vision::opencv_version(),
        commit: crate::machine::git_commit(&out_dir),
        load_average_before: load_before,
        load_average_after: load_average(),
        dataset: format!(
            "{} sequence {} frames {}..",
            root.display(),
            args.dataset.kitti.sequence,
            args.dataset.kitti.first
        ),
        frames: n,
        image_size: (seq.rig().width, seq.rig().height),
        load_ms: median(load_times),
        repeats: args.repeats,
        detectors: rows,
        sweep_scaling,
    };
    let markdown = render_markdown(&report);
    print!("{markdown}");
    vo_dataset::write_atomic(&json_path, &serde_json::to_vec_pretty(&report)?)
        .with_context(|| format!("writing {}", json_path.display()))?;
    let md_path = out_dir.join("bench.md");
    vo_dataset::write_atomic(&md_path, markdown.as_bytes())
        .with_context(|| format!("writing {}", md_path.display()))?;
    println!(
        "\njson       {}\nmarkdown   {}",
        json_path.display(),
        md_path.display()
    );
    Ok(())
}

fn row(d: DetectorKind, config: &OdometryConfig, parallel: bool, r: BenchResult) -> DetectorRow {
    DetectorRow {
        detector: d,
        descriptor: config.descriptor().to_string(),
        parallel_extraction: parallel,
        backend: config.backend.name(),
        frame_ms: r.median_of(|t| t.frame_ms),
        floor_ms: r.median_of(|t| t.floor_ms),
        ratio: r.median_of(|t| t.ratio),
        detect_ms: r.median_of(|t| t.detect_ms),
        describe_ms: r.median_of(|t| t.describe_ms),
        stereo_match_ms: r.median_of(|t| t.stereo_match_ms),
        temporal_match_ms: r.median_of(|t| t.temporal_match_ms),
        pnp_ms: r.median_of(|t| t.pnp_ms),
        window_ms: r.median_of(|t| t.window_ms),
        frame_over_front_end: None,
        other_ms: r.median_of(|t| t.other_ms),
        timed_frames: r.timed_frames,
        repeats: r.repeats,
        kernels: vo_vision::timing::stage_kernels(config, "vo_frame"),
    }
}

/// Runs the sweep twice into fresh folders under `out_dir`, with 1 and 2 workers.
fn sweep_scaling(config_path: &Path, out_dir: &Path) -> anyhow::Result<SweepScaling> {
    let (config, config_dir) = super::sweep::load_bench_config(config_path)?;
    let mut times = Vec::new();
    let mut planned = 0;
    for workers in [1usize, 2] {
        let run_dir = out_dir.join(format!("sweep-{workers}-worker"));
        if run_dir.exists() {
            std::fs::remove_dir_all(&run_dir)
                .with_context(|| format!("removing the old {}", run_dir.display()))?;
        }
        let options = SweepOptions {
            jobs: workers,
            resume: false,
            exclusive_timing: false,
            out_dir: Some(run_dir),
            progress: true,
            ..SweepOptions::default()
        };
        let outcome = super::sweep::run_sweep_reporting(&config, &config_dir, &options)?;
        planned = outcome.planned;
        times.push(outcome.wall_s);
    }
    Ok(SweepScaling {
        config: config_path.display().to_string(),
        jobs: planned,
        one_worker_s: times[0],
        two_workers_s: times[1],
        speedup: times[0] / times[1],
    })
}

fn render_markdown(r: &BenchReport) -> String {
    let mut s = String::new();
    let load = |l: Option<[f64; 3]>| {
        l.map(|[a, b, c]| format!("{a:.2} {b:.2} {c:.2}"))
            .unwrap_or_else(|| "unknown".into())
    };
    let _ = writeln!(s, "# vobench bench\n");
    let _ = writeln!(
        s,
        "{} · OpenCV {} at 1 thread · kernels {} (CPU: up to {}) · commit {} · load average {} before, {} after\n",
        r.machine,
        r.opencv,
        r.kernel_level,
        r.cpu_kernel_level,
        r.commit,
        load(r.load_average_before),
        load(r.load_average_after)
    );
    let _ = writeln!(
        s,
        "Data: {} ({} frames, {}×{}); medians over {} repeats of the per-frame medians over {} \
         tracked frames. Image decode (both PNGs, not in any figure below): {:.1} ms per pair.\n",
        r.dataset,
        r.frames,
        r.image_size.0,
        r.image_size.1,
        r.repeats,
        r.frames.saturating_sub(1),
        r.load_ms
    );
    let _ = writeln!(
        s,
        "| detector | descriptor | extraction | back-end | VO frame (ms) | floor (ms) | frame / floor | frame / front-end | detect | describe | stereo match | temporal match | PnP + refinement | window | other | within {PAPER_REAL_TIME_BUDGET_MS:.0} ms | kernels |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for d in &r.detectors {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.2} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} |",
            d.detector,
            d.descriptor,
            if d.parallel_extraction { "2 threads" } else { "1 thread" },
            d.backend,
            d.frame_ms,
            d.floor_ms,
            d.ratio,
            d.frame_over_front_end.map_or("—".to_string(), |r| format!("{r:.2}")),
            d.detect_ms,
            d.describe_ms,
            d.stereo_match_ms,
            d.temporal_match_ms,
            d.pnp_ms,
            d.window_ms,
            d.other_ms,
            if d.frame_ms <= PAPER_REAL_TIME_BUDGET_MS { "yes" } else { "no" },
            d.kernels
        );
    }
    let _ = writeln!(
        s,
        "\nThe floor is detect + describe of the left and right image alone (a separate extractor, \
         timed just before the odometry step on the same frame). With 2-thread extraction the \
         detect column holds the wall time of both images' detect + describe, and the first \
         temporal search runs beside stereo matching: the two columns overlap in time, so \
         'other' (the frame minus the stages) can be negative."
    );
    if let Some(w) = &r.sweep_scaling {
        let _ = writeln!(
            s,
            "\nSweep `{}` ({} jobs): {:.1} s with 1 worker, {:.1} s with 2 workers: {:.2}× faster.",
            w.config, w.jobs, w.one_worker_s, w.two_workers_s, w.speedup
        );
    }
    s
}
