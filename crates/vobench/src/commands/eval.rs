use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_dataset::{Trajectory, TrajectoryFormat};
use vo_metrics::{
    evaluate, path_distances, AlignMode, Delta, EvalOptions, EvalReport, KittiErrors, MetricsError,
    Stats, DEFAULT_STAMP_TOLERANCE_S,
};
use vo_plot::Chart;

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
    /// Format of both files: kitti, kitti13 or tum. Default: detected from the column count.
    #[arg(long)]
    pub format: Option<TrajectoryFormat>,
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

pub fn run(args: Args) -> anyhow::Result<()> {
    let gt = Trajectory::read(&args.gt, args.format).map_err(bad_input)?;
    let est = Trajectory::read(&args.est, args.format).map_err(bad_input)?;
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
                "{} has {gt} poses but {} has {est}: without timestamps in both files poses are paired by index, so the counts must be equal",
                args.gt.display(),
                args.est.display()
            )),
            other => bad_input(anyhow::anyhow!("{files}: {other}")),
        }
    })?;
    print!("{}", summary(&report));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report).context("serialising the report")?;
        vo_dataset::write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        println!("json         {}", path.display());
    }
    if let Some(dir) = &args.plot {
        write_plots(&report, dir)?;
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

fn summary(r: &EvalReport) -> String {
    let mut out = String::new();
    let pairing = match r.pairing {
        vo_metrics::Pairing::Index => "by index".to_string(),
        vo_metrics::Pairing::Timestamp { tolerance_s } => format!("by timestamp, ±{tolerance_s} s"),
    };
    out += &format!(
        "pairs        {} ({pairing}; {} ground-truth, {} estimated poses; path {:.1} m)\n",
        r.pairs, r.gt_poses, r.est_poses, r.gt_path_length_m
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
            ..
        } => format!(
            "KITTI        t_rel {t_rel_percent:.3} %  r_rel {r_rel_deg_per_100m:.4} deg/100 m ({segments} segments)\n"
        ),
        KittiErrors::NoSegment { path_length_m } => format!(
            "KITTI        no segment (the ground-truth path is {path_length_m:.1} m, under 100 m)\n"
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

fn write_plots(r: &EvalReport, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let ground = |poses: &[vo_geometry::Pose]| -> Vec<(f64, f64)> {
        poses
            .iter()
            .map(|p| (p.translation.vector.x, p.translation.vector.z))
            .collect()
    };
    let aligned = match r.alignment.mode {
        AlignMode::None => "estimate".to_string(),
        _ => "estimate (aligned)".to_string(),
    };
    let distance = path_distances(&r.gt);
    let charts = [
        (
            "trajectory",
            Chart::new("Trajectory (x-z plane)", "x (m)", "z (m)")
                .line("ground truth", ground(&r.gt))
                .line(aligned, ground(&r.est_aligned))
                .equal_aspect(),
        ),
        (
            "ape",
            Chart::new(
                "APE along the trajectory",
                "ground-truth distance travelled (m)",
                "APE translation (m)",
            )
            .line(
                "APE translation",
                distance
                    .iter()
                    .copied()
                    .zip(r.ape.per_frame_translation_m.iter().copied())
                    .collect(),
            ),
        ),
        (
            "drift",
            Chart::new("Drift D(N) (Budzan et al. 2025)", "frame N", "D(N) (m)").line(
                "D(N)",
                r.drift
                    .paper_drift_m
                    .iter()
                    .enumerate()
                    .map(|(i, &d)| (i as f64, d))
                    .collect(),
            ),
        ),
    ];
    for (stem, chart) in charts {
        chart
            .write_png_svg(&dir.join(stem))
            .with_context(|| format!("plotting into {}", dir.display()))?;
    }
    Ok(())
}
