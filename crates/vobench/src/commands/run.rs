use std::path::PathBuf;

use anyhow::Context;
use serde::Serialize;
use vo_config::{DescriptorKind, DetectorKind, OdometryConfig};
use vo_dataset::{StereoDataset, Trajectory, TrajectoryFormat, KITTI_DEFAULT_FRAME_INTERVAL_S};
use vo_metrics::RunAccuracy;
use vo_vision::runner::{run_sequence_viewed, RunCheckpoint, RunSummary};
use vo_vision::FrameRecord;

use crate::dataset_args::{DatasetArgs, RawRigArgs, StereoInput};
use crate::exit::bad_input;
use crate::run_setup::{create_output_folders, load_config, set_opencv_threads, BackendArg};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub dataset: DatasetArgs,
    #[command(flatten)]
    pub raw: RawRigArgs,
    /// Detector: fast, gftt, orb, brisk, kaze, akaze, sift, xfeat, or external:NAME (a program
    /// speaking the detector protocol: docs/external-detectors.md). Default: the config's
    /// (ORB without one).
    #[arg(long)]
    pub detector: Option<DetectorKind>,
    /// The external detector's command (program and arguments, split as a shell would, not
    /// run by one), for --detector external:NAME; a config may name it instead.
    #[arg(long, value_name = "COMMAND")]
    pub detector_command: Option<String>,
    /// Descriptor: orb, brisk, kaze, akaze, sift or xfeat. Default: the detector's own, ORB for
    /// FAST and GFTT.
    #[arg(long)]
    pub descriptor: Option<DescriptorKind>,
    /// The back-end behind the front-end: none (the paper's pipeline) or window (a
    /// sliding-window bundle adjustment, docs/odometry.md#the-sliding-window). Default: the
    /// config's (none without one); window keeps a config's window parameters.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// Odometry configuration (JSON; overrides only the keys it names). --detector and
    /// --descriptor take precedence over the file.
    #[arg(long, value_name = "JSON")]
    pub config: Option<PathBuf>,
    /// Trajectory output: camera-0 poses, one line per frame (KITTI format).
    #[arg(long)]
    pub out: PathBuf,
    /// The trajectory also as TUM (timestamps in seconds). Default with --euroc or
    /// --camchain: OUT with the extension `.tum`.
    #[arg(long, value_name = "FILE")]
    pub tum: Option<PathBuf>,
    /// With --euroc or --camchain: write the camera-0 ground truth at the image times as TUM,
    /// in the frame of the first frame that has one (as the estimate starts at the identity),
    /// for `vobench eval` or evo.
    #[arg(long, value_name = "FILE")]
    pub gt_out: Option<PathBuf>,
    /// Per-frame records, summary and accuracy (JSON).
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Continue the run that was interrupted with these arguments, from its checkpoint
    /// (OUT.checkpoint.json); the result is the uninterrupted run's.
    #[arg(long)]
    pub resume: bool,
    /// Write the checkpoint every N frames (atomically; 0: never).
    #[arg(long, default_value_t = DEFAULT_CHECKPOINT_EVERY)]
    pub checkpoint_every: usize,
    /// OpenCV's and XFeat's thread count (1: timings free of the libraries' own parallelism;
    /// 0: one per core).
    #[arg(long, default_value_t = 1)]
    pub opencv_threads: i32,
    /// stereo, or mono: the monocular pipeline on the pair's left camera (0 or 2), as
    /// `vobench mono` with its defaults (--config is then a monocular configuration;
    /// --detector is ignored).
    #[arg(long, value_enum, default_value_t = Pipeline::Stereo)]
    pub pipeline: Pipeline,
    /// Write the run's figures (trajectory against the ground truth with a zoom on the largest
    /// deviation, drift and APE per frame, time per stereo pair, features per frame, the learnt
    /// disparity offset per frame) as PNG and SVG into this folder, with an index.html of them.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Write one picture per frame into this folder (frame_NNNNNN.png, the VAMR report's
    /// Fig. 6 layout): the left image with stereo matches and temporal inliers and outliers by
    /// colour, the frame's points and the last 20 frames from above, the whole trajectory
    /// against the ground truth. The trajectory and records are the same as without it.
    #[arg(long, value_name = "DIR")]
    pub viz: Option<PathBuf>,
    /// With --viz: also encode the pictures as DIR/viz.mp4 (H.264, 10 frames/s) with ffmpeg
    /// (Debian package `ffmpeg`), which must be on PATH.
    #[arg(long, requires = "viz")]
    pub viz_video: bool,
}

/// Frames between checkpoints: a checkpoint holds every record so far, so writing it each frame
/// would cost quadratic time on long runs; at 50 frames a kill loses a few seconds of work.
pub const DEFAULT_CHECKPOINT_EVERY: usize = 50;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pipeline {
    Stereo,
    Mono,
}

#[derive(Serialize)]
struct Stats<'a> {
    dataset: String,
    config: &'a OdometryConfig,
    summary: &'a RunSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    accuracy: Option<&'a RunAccuracy>,
    /// How the estimate was paired with the ground truth for `accuracy`.
    #[serde(skip_serializing_if = "Option::is_none")]
    accuracy_pairing: Option<&'a str>,
    notes: &'a [String],
    /// Peak resident memory of the whole run (MB, `VmHWM`).
    peak_memory_mb: Option<f64>,
    frames: &'a [FrameRecord],
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.pipeline == Pipeline::Mono {
        if args.raw.is_given() {
            return Err(bad_input(anyhow::anyhow!(
                "--pipeline mono runs on KITTI here; for a raw rig use `vobench mono --euroc DIR`"
            )));
        }
        if args.resume {
            return Err(bad_input(anyhow::anyhow!(
                "--resume is for the stereo pipeline; the monocular one runs from the start"
            )));
        }
        if args.plot.is_some() {
            return Err(bad_input(anyhow::anyhow!(
                "--plot is for the stereo pipeline"
            )));
        }
        return super::mono::run(super::mono::Args {
            camera: args.dataset.pair.left_camera(),
            dataset: args.dataset.kitti,
            raw: RawRigArgs::default(),
            parking: None,
            malaga: None,
            config: args.config,
            backend: args.backend,
            detection_interval: None,
            gt_scale: false,
            out: args.out,
            stats: args.stats,
            opencv_threads: args.opencv_threads,
            viz: args.viz,
            viz_video: args.viz_video,
        });
    }
    let mut config: OdometryConfig = load_config(args.config.as_ref())?;
    if let Some(detector) = args.detector {
        config.detector = detector;
    }
    crate::run_setup::attach_detector_command(
        &[config.detector],
        args.detector_command.as_deref(),
    )?;
    if args.descriptor.is_some() {
        config.descriptor = args.descriptor;
    }
    if let Some(backend) = args.backend {
        config.backend = backend.apply(&config.backend);
    }
    let tum_path = args
        .tum
        .clone()
        .or_else(|| args.raw.is_given().then(|| args.out.with_extension("tum")));
    if args.gt_out.is_some() && !args.raw.is_given() {
        return Err(bad_input(anyhow::anyhow!(
            "--gt-out is for --euroc and --camchain (KITTI's ground truth is a file already)"
        )));
    }
    set_opencv_threads(args.opencv_threads)?;
    let input = StereoInput::open(&args.dataset, &args.raw)?;
    let seq = input.dataset();
    create_output_folders(&[
        Some(&args.out),
        args.stats.as_deref(),
        tum_path.as_deref(),
        args.gt_out.as_deref(),
    ])?;
    if let Some(path) = &args.gt_out {
        let gt = seq.timed_ground_truth().ok_or_else(|| {
            bad_input(anyhow::anyhow!(
                "--gt-out: {} has no ground truth at its frames",
                seq.name()
            ))
        })?;
        gt.write(path, TrajectoryFormat::Tum, KITTI_DEFAULT_FRAME_INTERVAL_S)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    for note in seq.notes() {
        eprintln!("note: {note}");
    }
    let bar = indicatif::ProgressBar::new(seq.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} frames, {per_sec}, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(format!(
        "{} {}+{}",
        seq.name(),
        config.detector,
        config.descriptor()
    ));
    let checkpoint_path = checkpoint_path(&args.out);
    let resume = read_checkpoint(&checkpoint_path, args.resume)?;
    if let Some(c) = &resume {
        if let Some(why) = c.mismatch(seq, &config) {
            return Err(bad_input(anyhow::anyhow!(
                "{}: cannot resume: {why}",
                checkpoint_path.display()
            )));
        }
        bar.println(format!(
            "resuming   at frame {} of {} from {}",
            c.next_index,
            seq.len(),
            checkpoint_path.display()
        ));
        bar.set_position(c.next_index as u64);
    }
    if args.viz.is_some() && resume.is_some() {
        return Err(bad_input(anyhow::anyhow!(
            "--viz draws a run from its first frame: it cannot continue one with --resume"
        )));
    }
    let mut viz = match &args.viz {
        Some(dir) => Some(crate::viz::VizWriter::create(
            dir,
            format!(
                "{}, {} detector, {} descriptor",
                seq.name(),
                config.detector.label(),
                config.descriptor().to_string().to_uppercase()
            ),
            config.detector.name(),
            viz_ground_truth(seq).as_deref(),
            args.viz_video,
        )?),
        None => None,
    };
    let rig = *seq.rig();
    let mut draw = viz.as_mut().map(|writer| {
        move |frame: &vo_dataset::StereoFrame, record: &FrameRecord, view: &vo_vision::FrameView| {
            writer.stereo_frame(&rig, &frame.left, record, view)
        }
    });
    let output = run_sequence_viewed(
        seq,
        &config,
        resume,
        args.checkpoint_every,
        |_, record| {
            if let vo_vision::FrameStatus::Lost {
                reason, fallback, ..
            } = &record.status
            {
                bar.println(format!(
                    "frame {}: lost ({reason}); pose by {fallback}",
                    record.frame
                ));
            }
            bar.inc(1);
        },
        |checkpoint| checkpoint.save(&checkpoint_path),
        draw.as_mut()
            .map(|d| d as &mut vo_vision::runner::FrameViewer<'_>),
    )?;
    bar.finish_and_clear();

    Trajectory::new(output.poses_cam0.clone())
        .write(
            &args.out,
            TrajectoryFormat::Kitti,
            KITTI_DEFAULT_FRAME_INTERVAL_S,
        )
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(path) = &tum_path {
        Trajectory::with_stamps(
            output.poses_cam0.clone(),
            (0..seq.len()).map(|i| seq.timestamp(i)).collect(),
        )
        .write(path, TrajectoryFormat::Tum, KITTI_DEFAULT_FRAME_INTERVAL_S)
        .with_context(|| format!("writing {}", path.display()))?;
    }
    let summary = RunSummary::from_records(&output.records);
    // The ground truth and the estimate as paired for the accuracy (for the plots too).
    let mut paired: Option<(Vec<vo_geometry::Pose>, Vec<vo_geometry::Pose>)> = None;
    let (accuracy, accuracy_pairing) = match (seq.timed_ground_truth(), seq.ground_truth()) {
        (Some(gt), _) => {
            let (accuracy, pairing, gt_poses, est_poses) =
                accuracy_by_timestamp(seq, gt, &output.poses_cam0)?;
            paired = Some((gt_poses, est_poses));
            (Some(accuracy), Some(pairing))
        }
        (None, Some(gt)) => {
            paired = Some((gt.to_vec(), output.poses_cam0.clone()));
            (
                Some(RunAccuracy::compute(gt, &output.poses_cam0)?),
                Some("by frame".to_string()),
            )
        }
        (None, None) => (None, None),
    };
    if let Some(path) = &args.stats {
        let stats = Stats {
            dataset: seq.name(),
            config: &config,
            summary: &summary,
            accuracy: accuracy.as_ref(),
            accuracy_pairing: accuracy_pairing.as_deref(),
            notes: seq.notes(),
            peak_memory_mb: vo_harness::sysstat::peak_memory_mb(),
            frames: &output.records,
        };
        let json = serde_json::to_vec_pretty(&stats)?;
        vo_dataset::write_atomic(path, &json)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if checkpoint_path.exists() {
        std::fs::remove_file(&checkpoint_path)
            .with_context(|| format!("removing {}", checkpoint_path.display()))?;
    }
    print_summary(&seq.name(), &config, &summary, accuracy.as_ref());
    if let Some(pairing) = &accuracy_pairing {
        println!("paired     {pairing}");
    }
    if let Some(mb) = vo_harness::sysstat::peak_memory_mb() {
        println!("memory     peak RSS {mb:.0} MB");
    }
    println!("trajectory {}", args.out.display());
    if let Some(p) = &tum_path {
        println!("tum        {}", p.display());
    }
    if let Some(p) = &args.gt_out {
        println!("truth      {} (camera 0, TUM)", p.display());
    }
    if let Some(p) = &args.stats {
        println!("stats      {}", p.display());
    }
    if let Some(dir) = &args.plot {
        let index = write_plots(
            dir,
            &seq.name(),
            &config,
            &output.records,
            &output.poses_cam0,
            paired.as_ref(),
        )?;
        println!("plots      {}", index.display());
    }
    if let (Some(writer), Some(dir)) = (&viz, &args.viz) {
        println!(
            "viz        {} ({} pictures)",
            dir.display(),
            writer.written()
        );
        if args.viz_video {
            println!("video      {}", writer.write_video()?.display());
        }
    }
    Ok(())
}

/// The learnt disparity offset each frame's depths used (the records' `disparity_offset_px`,
/// plus the configured correction), against the frame.
fn offset_chart(
    records: &[FrameRecord],
    config: &OdometryConfig,
    subtitle: &str,
) -> vo_plot::Chart {
    let configured = config.stereo.disparity_offset_px;
    let learnt: Vec<(f64, f64)> = records
        .iter()
        .map(|r| (r.frame as f64, configured + r.disparity_offset_px))
        .collect();
    let title = if config.stereo.estimate_disparity_offset {
        "Learnt disparity offset"
    } else {
        "Disparity offset (configured, not learnt)"
    };
    vo_plot::Chart::new(
        format!("{title}\n{subtitle}"),
        "frame",
        "disparity offset (px)",
    )
    .x_integer()
    .detector(config.detector.name(), "offset used by the frame", learnt)
}

/// The run's figures and their index.html in `dir`; returns the index's path.
fn write_plots(
    dir: &std::path::Path,
    name: &str,
    config: &OdometryConfig,
    records: &[FrameRecord],
    poses_cam0: &[vo_geometry::Pose],
    paired: Option<&(Vec<vo_geometry::Pose>, Vec<vo_geometry::Pose>)>,
) -> anyhow::Result<PathBuf> {
    use vo_plot::{Chart, Figure, Scale, SeriesStyle};
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let detector = config.detector.name();
    let label = config.detector.label().to_string();
    let subtitle = format!(
        "{name}, {} frames, {label} detector, {} descriptor",
        records.len(),
        config.descriptor().to_string().to_uppercase()
    );
    let xz = |poses: &[vo_geometry::Pose]| -> Vec<(f64, f64)> {
        poses
            .iter()
            .map(|p| (p.translation.vector.x, p.translation.vector.z))
            .collect()
    };
    let mut figures: Vec<(&str, Figure, String)> = Vec::new();
    let trajectory_title = format!("Trajectory (x–z plane, from above)\n{subtitle}");
    match paired {
        Some((gt, est)) => {
            let track = [vo_plot::trajectory::Track {
                detector: Some(detector.to_string()),
                name: label.clone(),
                points: xz(est),
            }];
            figures.push((
                "trajectory",
                vo_plot::trajectory::overview_and_zoom(
                    &trajectory_title,
                    ("x (m)", "z (m)"),
                    &xz(gt),
                    &track,
                ),
                "Camera-0 positions at equal aspect, unaligned; right: a zoom on the largest \
                 deviation from the ground truth (outlined on the left)."
                    .into(),
            ));
            let series = vo_harness::measure::VoSeries::compute(gt, est)?;
            let per_frame = |v: &[f64]| -> Vec<(f64, f64)> {
                v.iter().enumerate().map(|(i, y)| (i as f64, *y)).collect()
            };
            figures.push((
                "drift",
                Chart::new(
                    format!("Drift D vs frame\n{subtitle}"),
                    "frame",
                    "drift D (m)",
                )
                .x_integer()
                .detector(detector, label.clone(), per_frame(&series.drift_m))
                .into(),
                "The paper's drift D(N) at each paired frame.".into(),
            ));
            figures.push((
                "ape",
                Chart::new(
                    format!("APE (translation, SE(3) Umeyama) vs frame\n{subtitle}"),
                    "frame",
                    "APE (m)",
                )
                .x_integer()
                .detector(detector, label.clone(), per_frame(&series.ape_se3_m))
                .into(),
                "Absolute position error of each paired frame after an SE(3) alignment.".into(),
            ));
        }
        None => figures.push((
            "trajectory",
            Chart::new(trajectory_title, "x (m)", "z (m)")
                .equal_aspect()
                .detector(detector, label.clone(), xz(poses_cam0))
                .into(),
            "Camera-0 positions at equal aspect (no ground truth).".into(),
        )),
    }
    let mut times: Vec<f64> = records.iter().map(|r| r.timings.total_ms).collect();
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    let frame_x = |f: &dyn Fn(&FrameRecord) -> f64| -> Vec<(f64, f64)> {
        records.iter().map(|r| (r.frame as f64, f(r))).collect()
    };
    figures.push((
        "frame_time",
        Chart::new(
            format!("Processing time per stereo pair\n{subtitle}"),
            "frame",
            "time per stereo pair (ms, log scale)",
        )
        .x_integer()
        .y_scale(Scale::Log10)
        .detector(
            detector,
            format!("{label} (median {} ms)", vo_plot::format_number(median, 1)),
            frame_x(&|r| r.timings.total_ms),
        )
        .reference("real-time budget 400 ms (2.5 Hz)", 400.0)
        .into(),
        "Time per stereo pair (everything after loading) on a log axis, with the 400 ms \
         real-time budget of the paper's 2.5 Hz."
            .into(),
    ));
    let base = SeriesStyle::detector(detector);
    let quantity = |k: usize| SeriesStyle {
        dash: Some(
            [
                vo_plot::Dash::Solid,
                vo_plot::Dash::Dashed,
                vo_plot::Dash::Dotted,
            ][k % 3],
        ),
        marker: Some(vo_plot::Marker::ALL[k % vo_plot::Marker::ALL.len()]),
        ..base
    };
    let mut features = Chart::new(
        format!("Features per frame\n{subtitle}"),
        "frame",
        "features (count)",
    )
    .x_integer()
    .y_integer()
    .y_scale(Scale::Auto);
    type Count = (&'static str, fn(&FrameRecord) -> f64);
    let counts: [Count; 4] = [
        ("keypoints (left)", |r| r.keypoints_left as f64),
        ("stereo matches", |r| r.stereo_matches as f64),
        ("temporal matches", |r| r.temporal_matches as f64),
        ("PnP inliers", |r| r.pnp_inliers as f64),
    ];
    for (k, (what, f)) in counts.iter().enumerate() {
        features = features.series(*what, frame_x(f), quantity(k));
    }
    figures.push((
        "features",
        features.into(),
        format!(
            "Keypoints, stereo matches, temporal matches and PnP inliers at each frame, in \
             {label}'s colour (a log axis where they span more than 10×)."
        ),
    ));
    figures.push((
        "disparity_offset",
        offset_chart(records, config, &subtitle).into(),
        "The learnt disparity offset each frame's depths used (records' disparity_offset_px, \
         plus any configured correction), to see it converge."
            .into(),
    ));
    let index = crate::html::write_figures(dir, figures)?;
    let meta = vec![
        ("data".to_string(), name.to_string()),
        (
            "pipeline".to_string(),
            format!(
                "stereo, {label} detector, {} descriptor",
                config.descriptor().to_string().to_uppercase()
            ),
        ),
        ("frames".to_string(), records.len().to_string()),
        (
            "machine".to_string(),
            format!(
                "{}; OpenCV {}",
                crate::machine::cpu_model(),
                vo_vision::opencv_version()
            ),
        ),
        ("commit".to_string(), crate::machine::git_commit(dir)),
    ];
    crate::html::write_figure_index(dir, &format!("vobench run: {subtitle}"), &meta, &index)
}

/// Accuracy on the timestamp pairing: each estimated pose is paired with the ground-truth pose
/// of the same stamp (within evo's default tolerance), and both are expressed in the frame of
/// the first pair, so an estimate that starts before the ground truth is compared from there.
#[allow(clippy::type_complexity)]
fn accuracy_by_timestamp(
    seq: &dyn StereoDataset,
    gt: &Trajectory,
    poses_cam0: &[vo_geometry::Pose],
) -> anyhow::Result<(
    RunAccuracy,
    String,
    Vec<vo_geometry::Pose>,
    Vec<vo_geometry::Pose>,
)> {
    let est = Trajectory::with_stamps(
        poses_cam0.to_vec(),
        (0..seq.len()).map(|i| seq.timestamp(i)).collect(),
    );
    let paired = vo_metrics::pair_by_timestamp(gt, &est, vo_metrics::DEFAULT_STAMP_TOLERANCE_S)?;
    let (gt0, est0) = (paired.gt[0].inverse(), paired.est[0].inverse());
    let gt_poses: Vec<_> = paired.gt.iter().map(|p| gt0 * p).collect();
    let est_poses: Vec<_> = paired.est.iter().map(|p| est0 * p).collect();
    let accuracy = RunAccuracy::compute(&gt_poses, &est_poses)?;
    Ok((
        accuracy,
        format!(
            "by timestamp (within {} s): {} of {} frames have ground truth",
            vo_metrics::DEFAULT_STAMP_TOLERANCE_S,
            paired.len(),
            seq.len()
        ),
        gt_poses,
        est_poses,
    ))
}

/// The ground truth `--viz` draws, in the estimate's frame (the first frame's camera 0): by
/// frame as it is (KITTI), or by time from the pose at the first frame's stamp (EuRoC, a
/// camchain with --gt); none when the first frame has no ground-truth pose.
fn viz_ground_truth(seq: &dyn StereoDataset) -> Option<Vec<vo_geometry::Pose>> {
    if let Some(gt) = seq.ground_truth() {
        return Some(gt.to_vec());
    }
    let gt = seq.timed_ground_truth()?;
    let stamps = gt.stamps.as_ref()?;
    let t0 = seq.timestamp(0);
    let nearest = (0..stamps.len())
        .min_by(|&a, &b| (stamps[a] - t0).abs().total_cmp(&(stamps[b] - t0).abs()))?;
    if (stamps[nearest] - t0).abs() > vo_metrics::DEFAULT_STAMP_TOLERANCE_S {
        return None;
    }
    let origin = gt.poses[nearest].inverse();
    Some(gt.poses.iter().map(|p| origin * p).collect())
}

/// Where a run writing its trajectory to `out` keeps its checkpoint.
fn checkpoint_path(out: &std::path::Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".checkpoint.json");
    out.with_file_name(name)
}

/// The checkpoint to resume from: with `--resume` the one present (none: start afresh);
/// without it a checkpoint present is refused, since starting over would overwrite it.
fn read_checkpoint(path: &std::path::Path, resume: bool) -> anyhow::Result<Option<RunCheckpoint>> {
    if !path.exists() {
        if resume {
            eprintln!(
                "note: {} not found: nothing to resume, starting from the first frame",
                path.display()
            );
        }
        return Ok(None);
    }
    if !resume {
        return Err(bad_input(anyhow::anyhow!(
            "{} holds an interrupted run: pass --resume to continue it, or remove it",
            path.display()
        )));
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(bad_input)?;
    let checkpoint = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a run checkpoint", path.display()))
        .map_err(bad_input)?;
    Ok(Some(checkpoint))
}

fn print_summary(
    name: &str,
    config: &OdometryConfig,
    s: &RunSummary,
    accuracy: Option<&RunAccuracy>,
) {
    println!(
        "run        {name}, {} detector, {} descriptor",
        config.detector,
        config.descriptor()
    );
    println!(
        "frames     {} ({} lost, {} unreadable)",
        s.frames, s.lost_frames, s.unreadable_frames
    );
    if !s.lost_by_cause.is_empty() {
        let counts: Vec<String> = s
            .lost_by_cause
            .iter()
            .map(|(cause, n)| format!("{n} {}", cause.name()))
            .collect();
        println!("lost by    {}", counts.join(", "));
    }
    println!(
        "features   {:.0} keypoints left, {:.0} stereo matches, {:.0} temporal matches, {:.0} PnP inliers (means)",
        s.mean_keypoints_left, s.mean_stereo_matches, s.mean_temporal_matches, s.mean_pnp_inliers
    );
    println!(
        "time (ms)  frame {:.1} | load {:.1} detect {:.1} describe {:.1} stereo {:.1} temporal {:.1} pnp {:.1} (medians)",
        s.median_frame_ms,
        s.median_load_ms,
        s.median_detect_ms,
        s.median_describe_ms,
        s.median_stereo_match_ms,
        s.median_temporal_match_ms,
        s.median_pnp_ms
    );
    match accuracy {
        None => println!("accuracy   no ground truth"),
        Some(a) => {
            println!(
                "accuracy   per frame {:.2} cm, {:.4} deg | end point {:.2} % of {:.1} m | APE (SE3) rmse {:.3} m | drift {:.2} m",
                a.rpe_translation_mean_m * 100.0,
                a.rpe_rotation_mean_deg,
                a.end_point_error_percent,
                a.gt_path_length_m,
                a.ape_se3_rmse_m,
                a.final_drift_m
            );
            match (a.kitti.t_rel_percent(), a.kitti.r_rel_deg_per_100m()) {
                (Some(t), Some(r)) => println!("KITTI      t_rel {t:.2} %, r_rel {r:.3} deg/100 m"),
                _ => println!("KITTI      no segment (path shorter than 100 m)"),
            }
        }
    }
}
