use std::path::PathBuf;

use anyhow::Context;
use serde::Serialize;
use vo_config::{DescriptorKind, DetectorKind, OdometryConfig};
use vo_dataset::{StereoDataset, Trajectory, TrajectoryFormat, KITTI_DEFAULT_FRAME_INTERVAL_S};
use vo_metrics::RunAccuracy;
use vo_vision::runner::{run_sequence_checkpointed, RunCheckpoint, RunSummary};
use vo_vision::FrameRecord;

use crate::dataset_args::{DatasetArgs, RawRigArgs, StereoInput};
use crate::exit::bad_input;
use crate::run_setup::{load_config, prepare_outputs};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub dataset: DatasetArgs,
    #[command(flatten)]
    pub raw: RawRigArgs,
    /// Detector: fast, gftt, orb, brisk, kaze, akaze or sift.
    #[arg(long, default_value = "orb")]
    pub detector: DetectorKind,
    /// Descriptor: orb, brisk, kaze, akaze or sift. Default: the detector's own, ORB for FAST
    /// and GFTT.
    #[arg(long)]
    pub descriptor: Option<DescriptorKind>,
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
    /// OpenCV's thread count (1: timings free of OpenCV's own parallelism).
    #[arg(long, default_value_t = 1)]
    pub opencv_threads: i32,
    /// stereo, or mono: the monocular pipeline on the pair's left camera (0 or 2), as
    /// `vobench mono` with its defaults (--config is then a monocular configuration;
    /// --detector is ignored).
    #[arg(long, value_enum, default_value_t = Pipeline::Stereo)]
    pub pipeline: Pipeline,
    /// Write the run's figures (PNG and SVG) into this folder: the learnt disparity offset
    /// per frame (`disparity_offset`), to see it converge.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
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
                "--plot draws the stereo pipeline's learnt disparity offset; the monocular one has none"
            )));
        }
        return super::mono::run(super::mono::Args {
            camera: args.dataset.pair.left_camera(),
            dataset: args.dataset.kitti,
            raw: RawRigArgs::default(),
            parking: None,
            malaga: None,
            config: args.config,
            detection_interval: None,
            gt_scale: false,
            out: args.out,
            stats: args.stats,
            opencv_threads: args.opencv_threads,
        });
    }
    let mut config: OdometryConfig = load_config(args.config.as_ref())?;
    config.detector = args.detector;
    if args.descriptor.is_some() {
        config.descriptor = args.descriptor;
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
    prepare_outputs(
        args.opencv_threads,
        &[
            Some(&args.out),
            args.stats.as_deref(),
            tum_path.as_deref(),
            args.gt_out.as_deref(),
        ],
    )?;
    let input = StereoInput::open(&args.dataset, &args.raw)?;
    let seq = input.dataset();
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
    let output = run_sequence_checkpointed(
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
        |checkpoint| {
            let json = serde_json::to_vec(checkpoint)
                .map_err(|e| vo_vision::VisionError::Output(e.to_string()))?;
            vo_dataset::write_atomic(&checkpoint_path, &json)
                .map_err(|e| vo_vision::VisionError::Output(format!("writing the checkpoint: {e}")))
        },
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
    let (accuracy, accuracy_pairing) = match (seq.timed_ground_truth(), seq.ground_truth()) {
        (Some(gt), _) => {
            let (accuracy, pairing) = accuracy_by_timestamp(seq, gt, &output.poses_cam0)?;
            (Some(accuracy), Some(pairing))
        }
        (None, Some(gt)) => (
            Some(RunAccuracy::compute(gt, &output.poses_cam0)?),
            Some("by frame".to_string()),
        ),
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
    if let Some(dir) = &args.plot {
        write_offset_plot(&output.records, &config, dir)?;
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
        println!("plots      {}", dir.display());
    }
    Ok(())
}

/// `DIR/disparity_offset.{png,svg}`: the learnt disparity offset each frame's depths used
/// (the records' `disparity_offset_px`, plus the configured correction), against the frame.
fn write_offset_plot(
    records: &[FrameRecord],
    config: &OdometryConfig,
    dir: &std::path::Path,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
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
    vo_plot::Chart::new(title, "frame", "disparity offset (px)")
        .line("offset used by the frame", learnt)
        .write_png_svg(&dir.join("disparity_offset"))
        .with_context(|| format!("plotting into {}", dir.display()))?;
    Ok(())
}

/// Accuracy on the timestamp pairing: each estimated pose is paired with the ground-truth pose
/// of the same stamp (within evo's default tolerance), and both are expressed in the frame of
/// the first pair, so an estimate that starts before the ground truth is compared from there.
fn accuracy_by_timestamp(
    seq: &dyn StereoDataset,
    gt: &Trajectory,
    poses_cam0: &[vo_geometry::Pose],
) -> anyhow::Result<(RunAccuracy, String)> {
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
    ))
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
