//! `vobench mono`: the monocular pipeline on a sequence (KITTI left camera, parking or MALAGA).

use std::path::PathBuf;

use anyhow::Context;
use serde::Serialize;
use vo_config::MonoConfig;
use vo_dataset::{LeftCamera, Trajectory, TrajectoryFormat, KITTI_DEFAULT_FRAME_INTERVAL_S};
use vo_metrics::{align, ape, rpe, AlignMode, Delta};
use vo_mono::{run_mono_viewed, MonoFrameRecord, MonoSequence, MonoStatus, MonoSummary};

use crate::dataset_args::{KittiArgs, RawRigArgs};
use crate::exit::bad_input;
use crate::run_setup::{create_output_folders, load_config, set_opencv_threads};

#[derive(clap::Args)]
pub struct Args {
    /// The KITTI sequence and frames (--first/--last/--step select --parking and --malaga
    /// frames too).
    #[command(flatten)]
    pub dataset: KittiArgs,
    /// The rectified left camera of a raw rig (--euroc, or --camchain with --left/--right).
    #[command(flatten)]
    pub raw: RawRigArgs,
    /// KITTI camera: 0 (image_0, P0; grayscale) or 2 (image_2, P2; colour, read as grayscale).
    #[arg(
        long,
        value_name = "N",
        default_value = "0",
        conflicts_with_all = ["parking", "malaga"]
    )]
    pub camera: LeftCamera,
    /// Read the parking layout (DIR/images/img_00000.png, DIR/K.txt, DIR/poses.txt) instead.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["kitti", "malaga"])]
    pub parking: Option<PathBuf>,
    /// Read the MALAGA extract 07 layout (rectified left JPGs) instead.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["kitti", "parking"])]
    pub malaga: Option<PathBuf>,
    /// Monocular configuration (JSON; overrides only the keys it names).
    #[arg(long, value_name = "JSON")]
    pub config: Option<PathBuf>,
    /// The back-end behind the tracking: none (the report's pipeline) or window (a
    /// sliding-window bundle adjustment of the poses and the map, its two oldest keyframes
    /// held, docs/odometry.md#the-sliding-window). Default: the config's (none without one).
    #[arg(long, value_enum)]
    pub backend: Option<crate::run_setup::BackendArg>,
    /// Run SIFT for new candidates every N frames (the report: 1).
    #[arg(long, value_name = "N")]
    pub detection_interval: Option<usize>,
    /// NOT MONOCULAR: take each bootstrap baseline's length from the ground truth, so the
    /// trajectory is in metres. Without it the first baseline is 1 and only Sim(3)-aligned
    /// figures are meaningful.
    #[arg(long)]
    pub gt_scale: bool,
    /// Trajectory output: one camera pose per frame (KITTI format).
    #[arg(long)]
    pub out: PathBuf,
    /// Per-frame records, summary and accuracy (JSON).
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// OpenCV's thread count (1: timings free of OpenCV's own parallelism).
    #[arg(long, default_value_t = 1)]
    pub opencv_threads: i32,
    /// Write one picture per frame into this folder (frame_NNNNNN.png, the VAMR report's
    /// Fig. 6 layout): tracked landmarks, new landmarks and candidates on the image, the
    /// landmarks and the last 20 frames from above, the whole trajectory (against the ground
    /// truth with --gt-scale). The trajectory and records are the same as without it.
    #[arg(long, value_name = "DIR")]
    pub viz: Option<PathBuf>,
    /// With --viz: also encode the pictures as DIR/viz.mp4 (H.264, 10 frames/s) with ffmpeg
    /// (Debian package `ffmpeg`), which must be on PATH.
    #[arg(long, requires = "viz")]
    pub viz_video: bool,
}

/// Accuracy against ground truth.
#[derive(Serialize)]
struct MonoAccuracy {
    /// APE translation RMSE after Sim(3) Umeyama alignment on all poses (m).
    ape_sim3_rmse_m: f64,
    sim3_scale: f64,
    /// APE translation RMSE after SE(3) alignment: meaningful only with --gt-scale.
    ape_se3_rmse_m: f64,
    /// Mean per-frame rotation error, RPE Δ = 1 frame (degrees); scale-free.
    rpe_rotation_mean_deg: f64,
    gt_scale: bool,
}

#[derive(Serialize)]
struct Stats<'a> {
    dataset: String,
    config: &'a MonoConfig,
    summary: &'a MonoSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    accuracy: Option<&'a MonoAccuracy>,
    notes: &'a [String],
    frames: &'a [MonoFrameRecord],
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config: MonoConfig = load_config(args.config.as_ref())?;
    if let Some(backend) = args.backend {
        config.backend = backend.apply(&config.backend);
    }
    if let Some(n) = args.detection_interval {
        if n == 0 {
            return Err(bad_input(anyhow::anyhow!(
                "--detection-interval must be ≥ 1"
            )));
        }
        config.candidates.detection_interval = n;
    }
    set_opencv_threads(args.opencv_threads)?;
    let d = &args.dataset;
    let selection = d.selection();
    if args.raw.is_given() && (args.parking.is_some() || args.malaga.is_some()) {
        return Err(bad_input(anyhow::anyhow!(
            "--euroc/--camchain and --parking/--malaga name two datasets: give one"
        )));
    }
    let seq = if let Some(raw) = args.raw.open(selection)? {
        Ok(MonoSequence::from_rectified(raw))
    } else if let Some(dir) = &args.parking {
        MonoSequence::parking(dir, selection)
    } else if let Some(dir) = &args.malaga {
        MonoSequence::malaga(dir, selection)
    } else {
        MonoSequence::kitti(&d.root()?, &d.sequence, args.camera, selection)
    }
    .map_err(bad_input)?;
    if args.gt_scale && seq.ground_truth().is_none() {
        return Err(bad_input(anyhow::anyhow!(
            "--gt-scale needs ground truth, and {} has none",
            seq.name
        )));
    }
    create_output_folders(&[Some(&args.out), args.stats.as_deref()])?;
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
    bar.set_message(format!("{} mono", seq.name));
    let mut viz = match &args.viz {
        Some(dir) => Some(crate::viz::VizWriter::create(
            dir,
            format!("{}, monocular (SIFT, KLT)", seq.name),
            "sift",
            // Without the ground truth's scale the estimate's unit is the first baseline.
            seq.ground_truth().filter(|_| args.gt_scale),
            args.viz_video,
        )?),
        None => None,
    };
    let mut draw = viz.as_mut().map(|writer| {
        move |image: &vo_dataset::GrayImage,
              record: &MonoFrameRecord,
              vo: &vo_mono::MonoOdometry| {
            writer.mono_frame(image, record, vo, args.gt_scale)
        }
    });
    let output = run_mono_viewed(
        &seq,
        &config,
        args.gt_scale,
        |_, record| {
            if let MonoStatus::Lost { reason, fallback } = &record.status {
                bar.println(format!(
                    "frame {}: lost ({reason}); pose by {fallback}",
                    record.frame
                ));
            }
            bar.inc(1);
        },
        draw.as_mut().map(|d| d as &mut vo_mono::MonoViewer<'_>),
    )?;
    bar.finish_and_clear();

    Trajectory::new(output.poses.clone())
        .write(
            &args.out,
            TrajectoryFormat::Kitti,
            KITTI_DEFAULT_FRAME_INTERVAL_S,
        )
        .with_context(|| format!("writing {}", args.out.display()))?;
    let summary = MonoSummary::new(&output, &config, args.gt_scale);
    let accuracy = match seq.ground_truth() {
        Some(gt) => {
            let sim3 = align(&output.poses, gt, AlignMode::Sim3, None)?;
            let se3 = align(&output.poses, gt, AlignMode::Se3, None)?;
            Some(MonoAccuracy {
                ape_sim3_rmse_m: ape(gt, &sim3.apply(&output.poses))?.translation_m.rmse,
                sim3_scale: sim3.scale,
                ape_se3_rmse_m: ape(gt, &se3.apply(&output.poses))?.translation_m.rmse,
                rpe_rotation_mean_deg: rpe(gt, &output.poses, Delta::Frames(1))?
                    .rotation_deg
                    .map_or(0.0, |s| s.mean),
                gt_scale: args.gt_scale,
            })
        }
        None => None,
    };
    if let Some(path) = &args.stats {
        let stats = Stats {
            dataset: seq.name.clone(),
            config: &config,
            summary: &summary,
            accuracy: accuracy.as_ref(),
            notes: seq.notes(),
            frames: &output.records,
        };
        let json = serde_json::to_vec_pretty(&stats)?;
        vo_dataset::write_atomic(path, &json)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let s = &summary;
    println!(
        "mono       {}, SIFT every {} frame(s){}",
        seq.name,
        s.detection_interval,
        if args.gt_scale {
            ", bootstrap scale FROM GROUND TRUTH"
        } else {
            ""
        }
    );
    println!(
        "frames     {} ({} lost, {} bootstrap(s))",
        s.frames, s.lost_frames, s.bootstraps
    );
    println!(
        "state      {:.0} tracked landmarks, {:.0} PnP inliers, {:.0} candidates (means)",
        s.mean_tracked_landmarks, s.mean_pnp_inliers, s.mean_candidates
    );
    println!(
        "time (ms)  frame {:.1} | detect {:.1} klt {:.1} pnp {:.1} (means)",
        s.mean_frame_ms, s.mean_detect_ms, s.mean_klt_ms, s.mean_pnp_ms
    );
    match &accuracy {
        None => println!("accuracy   no ground truth"),
        Some(a) => {
            print!(
                "accuracy   APE Sim(3) rmse {:.3} m (scale {:.3}) | per-frame rotation {:.4} deg",
                a.ape_sim3_rmse_m, a.sim3_scale, a.rpe_rotation_mean_deg
            );
            if a.gt_scale {
                print!(" | APE SE(3) rmse {:.3} m (gt scale)", a.ape_se3_rmse_m);
            }
            println!();
        }
    }
    println!("trajectory {}", args.out.display());
    if let Some(p) = &args.stats {
        println!("stats      {}", p.display());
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
