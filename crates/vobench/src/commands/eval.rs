use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_dataset::{Trajectory, TrajectoryFormat};
use vo_metrics::{
    evaluate, path_distances, AlignMode, Delta, EvalOptions, EvalReport, KittiErrors, MetricsError,
    Stats, DEFAULT_STAMP_TOLERANCE_S,
};
use vo_plot::{Chart, Figure};

use crate::exit::bad_input;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DeltaUnit {
    /// Frames.
    Frames,
    /// Metres of ground-truth path length.
    M,
}

#[derive(clap::Args)]
pub struct Args {
    /// Ground-truth trajectory file.
    #[arg(long)]
    pub gt: PathBuf,
    /// Estimated trajectory file.
    #[arg(long)]
    pub est: PathBuf,
    /// Format of the ground truth: kitti, kitti13, tum or euroc (CSV). Default: detected from the column
    /// count (12 kitti, 13 kitti13, 8 tum).
    #[arg(long, value_name = "FORMAT")]
    pub gt_format: Option<TrajectoryFormat>,
    /// Format of the estimate: kitti, kitti13, tum or euroc (CSV). Default: detected from the column count.
    #[arg(long, value_name = "FORMAT")]
    pub est_format: Option<TrajectoryFormat>,
    /// Shorthand for the same --gt-format and --est-format.
    #[arg(long, value_name = "FORMAT", conflicts_with_all = ["gt_format", "est_format"])]
    pub format: Option<TrajectoryFormat>,
    /// A KITTI times.txt giving the ground truth's frames their timestamps (a kitti or kitti13
    /// ground truth), so that it pairs by timestamp with a timestamped estimate.
    #[arg(long, value_name = "FILE")]
    pub gt_times: Option<PathBuf>,
    /// A KITTI times.txt giving the estimate's frames their timestamps (kitti or kitti13).
    #[arg(long, value_name = "FILE")]
    pub est_times: Option<PathBuf>,
    /// Alignment of the estimate onto the ground truth (Umeyama): none, se3, sim3 or scale.
    #[arg(long, default_value = "none")]
    pub align: AlignMode,
    /// Align on the first N paired poses only.
    #[arg(long, value_name = "N")]
    pub align_first: Option<usize>,
    /// RPE step.
    #[arg(long, default_value_t = 1.0)]
    pub delta: f64,
    /// Unit of --delta.
    #[arg(long, value_enum, default_value = "frames")]
    pub delta_unit: DeltaUnit,
    /// Largest timestamp difference (s) for pairing when both files have timestamps.
    #[arg(long, default_value_t = DEFAULT_STAMP_TOLERANCE_S)]
    pub t_max_diff: f64,
    /// Write every figure as JSON here (atomically).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the plots (PNG and SVG) into this folder.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

fn delta_of(args: &Args) -> anyhow::Result<Delta> {
    match args.delta_unit {
        DeltaUnit::Frames => {
            if !(args.delta >= 1.0 && args.delta.fract() == 0.0 && args.delta.is_finite()) {
                return Err(bad_input(anyhow::anyhow!(
                    "--delta in frames must be a whole number ≥ 1, got {}",
                    args.delta
                )));
            }
            Ok(Delta::Frames(args.delta as usize))
        }
        DeltaUnit::M => Ok(Delta::Metres(args.delta)),
    }
}

/// One input file as read: its format and where its timestamps came from.
#[derive(serde::Serialize)]
struct InputFile {
    path: PathBuf,
    format: Option<TrajectoryFormat>,
    /// "given" (--gt-format, --est-format or --format) or "detected" (from the column count).
    format_from: &'static str,
    poses: usize,
    /// The times.txt the stamps were read from (KITTI files given --gt-times/--est-times).
    #[serde(skip_serializing_if = "Option::is_none")]
    times_from: Option<PathBuf>,
}

impl InputFile {
    fn describe(&self) -> String {
        let format = self.format.map_or("no pose line".to_string(), |f| {
            format!("{f} ({})", self.format_from)
        });
        let times = self
            .times_from
            .as_ref()
            .map(|t| format!(", timestamps from {}", t.display()))
            .unwrap_or_default();
        format!(
            "{}: {format}, {} poses{times}",
            self.path.display(),
            self.poses
        )
    }
}

/// The JSON report: the files as read, then every figure.
#[derive(serde::Serialize)]
struct EvalJson<'a> {
    gt_file: &'a InputFile,
    est_file: &'a InputFile,
    #[serde(flatten)]
    report: &'a EvalReport,
}

/// Reads a trajectory in the given or detected format and, with a times file, gives its frames
/// their timestamps. `format_for_both`: the format came from --format, which names one format
/// for both files.
fn read_input(
    path: &Path,
    format: Option<TrajectoryFormat>,
    format_for_both: bool,
    times: Option<&Path>,
    times_option: &str,
) -> anyhow::Result<(Trajectory, InputFile)> {
    let (mut trajectory, read_format) = match Trajectory::read_detecting(path, format) {
        Ok(read) => read,
        Err(e) => {
            // A file of another format than --format's: say which, and what to use instead.
            let detected = format_for_both
                .then(|| Trajectory::read_detecting(path, None).ok())
                .flatten()
                .and_then(|(_, detected)| detected);
            return Err(bad_input(match (detected, format) {
                (Some(detected), Some(given)) if detected != given => anyhow::anyhow!(
                    "{e} ({} reads as {detected}; --format {given} applies to both files: give each its own with --gt-format and --est-format, or leave them out to detect them)",
                    path.display()
                ),
                _ => e.into(),
            }));
        }
    };
    if let Some(times_path) = times {
        if read_format == Some(TrajectoryFormat::Tum) {
            return Err(bad_input(anyhow::anyhow!(
                "{times_option} {}: {} is a TUM file, which has its own timestamps; a times file is for a KITTI (kitti or kitti13) file",
                times_path.display(),
                path.display()
            )));
        }
        let stamps = vo_dataset::read_times(times_path).map_err(bad_input)?;
        trajectory
            .set_stamps_from_times(&stamps, times_path)
            .map_err(|e| bad_input(anyhow::anyhow!("{e} (the times of {})", path.display())))?;
    }
    let info = InputFile {
        path: path.to_path_buf(),
        format: read_format,
        format_from: if format.is_some() {
            "given"
        } else {
            "detected"
        },
        poses: trajectory.len(),
        times_from: times.map(Path::to_path_buf),
    };
    Ok((trajectory, info))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (gt, gt_file) = read_input(
        &args.gt,
        args.gt_format.or(args.format),
        args.format.is_some(),
        args.gt_times.as_deref(),
        "--gt-times",
    )?;
    let (est, est_file) = read_input(
        &args.est,
        args.est_format.or(args.format),
        args.format.is_some(),
        args.est_times.as_deref(),
        "--est-times",
    )?;
    let options = EvalOptions {
        align: args.align,
        align_first_n: args.align_first,
        delta: delta_of(&args)?,
        stamp_tolerance_s: args.t_max_diff,
    };
    let report = evaluate(&gt, &est, &options).map_err(|e| {
        let files = format!("{} vs {}", args.gt.display(), args.est.display());
        match e {
            MetricsError::CountMismatch { gt, est } => bad_input(anyhow::anyhow!(
                "{} has {gt} poses but {} has {est}: files without frame indices or timestamps are paired line by line, so the counts must be equal (a partial estimate pairs by frame when written as kitti13, frame index first, or by timestamp with --gt-times and --est-times)",
                args.gt.display(),
                args.est.display()
            )),
            other => bad_input(anyhow::anyhow!("{files}: {other}")),
        }
    })?;
    print!("{}", summary(&report, &gt_file, &est_file));
    if let Some(path) = &args.json {
        let json = EvalJson {
            gt_file: &gt_file,
            est_file: &est_file,
            report: &report,
        };
        let text = serde_json::to_string_pretty(&json).context("serialising the report")?;
        vo_dataset::write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        println!("json         {}", path.display());
    }
    if let Some(dir) = &args.plot {
        write_plots(&report, &args, dir)?;
        println!("plots        {}", dir.display());
    }
    Ok(())
}

fn stats_line(label: &str, s: &Stats) -> String {
    format!(
        "{label:<13}rmse {:.4}  mean {:.4}  median {:.4}  std {:.4}  min {:.4}  max {:.4}\n",
        s.rmse, s.mean, s.median, s.std, s.min, s.max
    )
}

fn summary(r: &EvalReport, gt_file: &InputFile, est_file: &InputFile) -> String {
    let mut out = String::new();
    out += &format!("ground truth {}\n", gt_file.describe());
    out += &format!("estimate     {}\n", est_file.describe());
    out += &format!("pairing      {}\n", r.pairing_statement);
    out += &format!(
        "pairs        {} (paired ground-truth path {:.1} m)\n",
        r.pairs, r.gt_path_length_m
    );
    let a = &r.alignment;
    out += &match a.mode {
        AlignMode::None => "alignment    none\n".to_string(),
        _ => format!(
            "alignment    {} on {} poses, scale {:.6}\n",
            serde_json::to_value(a.mode)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default(),
            a.poses_used,
            a.scale
        ),
    };
    out += &stats_line("APE t (m)", &r.ape.translation_m);
    out += &stats_line("APE r (deg)", &r.ape.rotation_deg);
    let delta = match r.rpe.delta {
        Delta::Frames(n) => format!("{n} frames"),
        Delta::Metres(m) => format!("{m} m"),
    };
    match (&r.rpe.translation_m, &r.rpe.rotation_deg) {
        (Some(t), Some(rot)) => {
            out += &format!("RPE          Δ = {delta}, {} pairs\n", r.rpe.pairs.len());
            out += &stats_line("RPE t (m)", t);
            out += &stats_line("RPE r (deg)", rot);
        }
        _ => out += &format!("RPE          no pair Δ = {delta} apart\n"),
    }
    out += &match &r.kitti {
        KittiErrors::Segments {
            t_rel_percent,
            r_rel_deg_per_100m,
            segments,
            segments_missing_frames,
            ..
        } => {
            let missing = if *segments_missing_frames > 0 {
                format!(
                    "; {segments_missing_frames} more lack their first or last frame in the estimate"
                )
            } else {
                String::new()
            };
            format!(
                "KITTI        t_rel {t_rel_percent:.3} %  r_rel {r_rel_deg_per_100m:.4} deg/100 m ({segments} segments{missing})\n"
            )
        }
        KittiErrors::NoSegment { path_length_m } => format!(
            "KITTI        no segment (the ground-truth path is {path_length_m:.1} m, under 100 m)\n"
        ),
        KittiErrors::NoCompleteSegment {
            segments_missing_frames,
            ..
        } => format!(
            "KITTI        no segment: the estimate lacks the first or last frame of each of the ground truth's {segments_missing_frames}\n"
        ),
    };
    out += &format!(
        "drift        D(N) {:.3} m (paper's drift); cumulative position error {:.3} m\n",
        r.drift.final_drift_m, r.drift.final_cumulative_position_error_m
    );
    for w in &r.warnings {
        out += &format!("warning      {w}\n");
    }
    out
}

fn write_plots(r: &EvalReport, args: &Args, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let xz = |poses: &[vo_geometry::Pose]| -> Vec<(f64, f64)> {
        poses
            .iter()
            .map(|p| (p.translation.vector.x, p.translation.vector.z))
            .collect()
    };
    let aligned = match r.alignment.mode {
        AlignMode::None => "estimate".to_string(),
        mode => format!("estimate ({} aligned)", format!("{mode:?}").to_lowercase()),
    };
    let file = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| p.display().to_string())
    };
    let subtitle = format!("{} vs ground truth {}", file(&args.est), file(&args.gt));
    let distance = path_distances(&r.gt);
    let estimate = vo_plot::SeriesStyle::estimate();
    let track = [vo_plot::trajectory::Track {
        detector: None,
        name: aligned,
        points: xz(&r.est_aligned),
    }];
    let figures: Vec<(&str, Figure, String)> = vec![
        (
            "trajectory",
            vo_plot::trajectory::overview_and_zoom(
                &format!("Trajectory (x–z plane, from above)\n{subtitle}"),
                ("x (m)", "z (m)"),
                &xz(&r.gt),
                &track,
            ),
            "Camera positions in the x–z plane at equal aspect; right: a zoom on the largest \
             deviation from the ground truth (outlined on the left)."
                .into(),
        ),
        (
            "ape",
            Chart::new(
                format!("APE along the trajectory\n{subtitle}"),
                "ground-truth distance travelled (m)",
                "APE translation (m)",
            )
            .series(
                "APE translation",
                distance
                    .iter()
                    .copied()
                    .zip(r.ape.per_frame_translation_m.iter().copied())
                    .collect(),
                estimate,
            )
            .into(),
            "Absolute position error of each pose against the distance travelled along the \
             ground truth."
                .into(),
        ),
        (
            "drift",
            Chart::new(
                format!("Drift D(N) (Budzan et al. 2025)\n{subtitle}"),
                "frame N",
                "D(N) (m)",
            )
            .x_integer()
            .series(
                "D(N)",
                r.drift
                    .paper_drift_m
                    .iter()
                    .enumerate()
                    .map(|(i, &d)| (i as f64, d))
                    .collect(),
                estimate,
            )
            .into(),
            "The paper's drift D(N) at each frame.".into(),
        ),
    ];
    let index = crate::html::write_figures(dir, figures)?;
    let meta = vec![
        ("ground truth".to_string(), args.gt.display().to_string()),
        ("estimate".to_string(), args.est.display().to_string()),
        (
            "alignment".to_string(),
            format!("{:?}", r.alignment.mode).to_lowercase(),
        ),
        (
            "APE".to_string(),
            format!("rmse {:.4} m", r.ape.translation_m.rmse),
        ),
        ("commit".to_string(), crate::machine::git_commit(dir)),
    ];
    crate::html::write_figure_index(dir, &format!("vobench eval: {subtitle}"), &meta, &index)?;
    Ok(())
}
