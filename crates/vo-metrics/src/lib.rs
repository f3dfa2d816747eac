//! Trajectory metrics, in plain Rust on nalgebra (no OpenCV).
//!
//! - [`align`]: Umeyama's closed form for SE(3), Sim(3) or scale only, on all poses or the first N.
//! - [`ape`], [`rpe`]: absolute and relative pose errors with evo's definitions
//!   (cross-checked against evo in `tests/it/evo_crosscheck.rs`).
//! - [`pair`]: by frame index, line by line or by timestamp, as the evaluation tools pair.
//! - [`kitti_segment_errors`]: the KITTI devkit's t_rel (%) and r_rel (deg/100 m);
//!   [`kitti_segment_errors_at`] for an estimate of some frames only.
//! - [`paper_drift`]: the drift D(N) of Budzan et al. (Sensors 2025) and, separately named,
//!   [`cumulative_position_error`].
//! - [`evaluate`]: all of it at once, as a serialisable [`EvalReport`].
//! - [`comparison`]: which differences between methods benchmarked on the same units are real:
//!   trials averaged within units and the variance split between seed and data, bootstrap
//!   intervals, the Wilcoxon signed-rank test, Holm's correction, a verdict per pair with the
//!   units it would need, and letter displays ([`compare_methods`]; cross-checked against
//!   scipy in `tests/it/scipy_crosscheck.rs`).
//!
//! Poses are `T_w_c` (camera to world), KITTI camera convention: x right, y down, z forward.

#![warn(missing_docs)]

mod accuracy;
mod align;
mod angle;
mod ape;
pub mod comparison;
mod drift;
mod error;
mod kitti;
mod pairing;
mod rpe;
mod stats;

pub use accuracy::RunAccuracy;
pub use align::{align, check_finite, AlignMode, Alignment, SIM3_MIN_POSES};
pub use angle::{angle_deg, angle_rad};
pub use ape::{ape, ApeResult};
pub use comparison::{
    bootstrap_mean_ci, compact_letters, compare_methods, holm, unit_means, units_needed, wilcoxon,
    CellSummary, Comparison, ComparisonError, ComparisonOptions, MethodUnits, PairComparison,
    VarianceComponents, Verdict,
};
pub use drift::{cumulative_position_error, paper_drift};
pub use error::MetricsError;
pub use kitti::{
    kitti_segment_errors, kitti_segment_errors_at, path_distances, KittiErrors, LengthErrors,
    SEGMENT_LENGTHS_M, SEGMENT_START_STEP,
};
pub use pairing::{
    pair_by_frame_index, pair_by_index, pair_by_timestamp, PairedPoses, Pairing,
    DEFAULT_STAMP_TOLERANCE_S,
};
pub use rpe::{delta_pairs, rpe, Delta, RpeResult};
pub use stats::Stats;

use serde::Serialize;
use vo_dataset::Trajectory;
use vo_geometry::Pose;

/// What [`evaluate`] computes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// How the estimate is aligned before APE and drift.
    pub align: AlignMode,
    /// Align on the first N paired poses only.
    pub align_first_n: Option<usize>,
    /// The step of the relative pose error.
    pub delta: Delta,
    /// Pairing tolerance when both trajectories carry timestamps (seconds).
    pub stamp_tolerance_s: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            align: AlignMode::None,
            align_first_n: None,
            delta: Delta::Frames(1),
            stamp_tolerance_s: DEFAULT_STAMP_TOLERANCE_S,
        }
    }
}

/// The drift figures: the paper's D(N) and the cumulative position error C(N), per frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriftResult {
    /// The drift formula as read ([`DRIFT_READING`]).
    pub reading: &'static str,
    /// D(N) at the last frame (m).
    pub final_drift_m: f64,
    /// C(N) at the last frame (m).
    pub final_cumulative_position_error_m: f64,
    /// D(N) for every frame N (m).
    pub paper_drift_m: Vec<f64>,
    /// C(N) for every frame N (m).
    pub cumulative_position_error_m: Vec<f64>,
}

/// The reading of the paper's garbled drift formula, stated in every report.
pub const DRIFT_READING: &str = "D(N) = sum over i=1..N of |(p_i - p_(i-1)) - (g_i - g_(i-1))|, p and g the (x, z) ground-plane positions of the estimate (after the chosen alignment) and the ground truth";

/// Every metric of one estimate against its ground truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// How the poses were paired.
    pub pairing: Pairing,
    /// How the poses were paired, in words: "by frame index, 1589 of 1591 ground-truth frames
    /// (ground truth: line numbers; estimate: 13-column indices)".
    pub pairing_statement: String,
    /// Poses in the ground-truth file.
    pub gt_poses: usize,
    /// Poses in the estimate file.
    pub est_poses: usize,
    /// Pairs evaluated.
    pub pairs: usize,
    /// Length of the paired ground-truth path (m).
    pub gt_path_length_m: f64,
    /// The alignment applied to the estimate.
    pub alignment: Alignment,
    /// Absolute pose error.
    pub ape: ApeResult,
    /// Relative pose error.
    pub rpe: RpeResult,
    /// KITTI devkit segment errors.
    pub kitti: KittiErrors,
    /// The drift figures.
    pub drift: DriftResult,
    /// Fallbacks and notes: degenerate alignment, unpaired poses, no RPE pair.
    pub warnings: Vec<String>,
    /// The paired ground truth and the aligned estimate (for plots; not serialised).
    #[serde(skip)]
    pub gt: Vec<Pose>,
    #[serde(skip)]
    /// The estimate after alignment, paired with `gt` (for plots; not serialised).
    pub est_aligned: Vec<Pose>,
}

/// Pairs as the evaluation tools do: by timestamp when both trajectories have stamps (TUM, or
/// KITTI given its `times.txt`); else by frame index when either has frame indices (13-column
/// KITTI; a file without them counts its lines as frames); else line by line, which needs equal
/// counts.
pub fn pair(
    gt: &Trajectory,
    est: &Trajectory,
    stamp_tolerance_s: f64,
) -> Result<PairedPoses, MetricsError> {
    if gt.stamps.is_some() && est.stamps.is_some() {
        pair_by_timestamp(gt, est, stamp_tolerance_s)
    } else if gt.frame_indices.is_some() || est.frame_indices.is_some() {
        pair_by_frame_index(gt, est)
    } else {
        pair_by_index(gt, est)
    }
}

/// Where a trajectory's frame numbers come from, for the pairing statement.
fn frame_source(traj: &Trajectory) -> &'static str {
    if traj.frame_indices.is_some() {
        "13-column indices"
    } else {
        "line numbers"
    }
}

fn pairing_statement(paired: &PairedPoses, gt: &Trajectory, est: &Trajectory) -> String {
    let (n, gt_n) = (paired.len(), gt.len());
    match paired.pairing {
        Pairing::Index => format!("line by line, {n} of {gt_n} ground-truth poses"),
        Pairing::FrameIndex => format!(
            "by frame index, {n} of {gt_n} ground-truth frames (ground truth: {}; estimate: {})",
            frame_source(gt),
            frame_source(est)
        ),
        Pairing::Timestamp { tolerance_s } => format!(
            "by timestamp within {tolerance_s} s, {n} of {gt_n} ground-truth poses and {n} of {} estimated",
            est.len()
        ),
    }
}

/// Pairs, aligns and computes APE, RPE, the KITTI segment errors and the drift. Every metric is
/// computed on the aligned estimate (with `AlignMode::None`, the estimate as given). Paired by
/// frame (index or line), the KITTI segments are the ground truth's and count where the estimate
/// has both end frames; paired by timestamp, they run over the paired poses.
pub fn evaluate(
    gt: &Trajectory,
    est: &Trajectory,
    options: &EvalOptions,
) -> Result<EvalReport, MetricsError> {
    check_finite(&gt.poses, "the ground truth")?;
    check_finite(&est.poses, "the estimate")?;
    let paired = pair(gt, est, options.stamp_tolerance_s)?;
    let mut warnings = Vec::new();
    if gt.stamps.is_some() != est.stamps.is_some() {
        warnings.push(format!(
            "only the {} has timestamps: poses paired {}",
            if gt.stamps.is_some() {
                "ground truth"
            } else {
                "estimate"
            },
            match paired.pairing {
                Pairing::FrameIndex => {
                    "by frame index instead (a file without 13-column indices counts its lines as frames)"
                }
                _ => "line by line",
            }
        ));
    }
    let unpaired_est = est.len() - paired.len();
    match paired.pairing {
        Pairing::Timestamp { .. } if paired.len() < gt.len().max(est.len()) => {
            warnings.push(format!(
                "{} of {} ground-truth and {} estimated poses paired by timestamp",
                paired.len(),
                gt.len(),
                est.len()
            ));
        }
        Pairing::FrameIndex if unpaired_est > 0 => {
            let est_frames = est.frame_numbers();
            let first_unpaired = (0..est.len())
                .find(|j| paired.est_indices.binary_search(j).is_err())
                .map_or(0, |j| est_frames[j]);
            warnings.push(format!(
                "{unpaired_est} estimated poses are of frames the ground truth lacks (the first: frame {first_unpaired}); they are left out"
            ));
        }
        _ => {}
    }
    let alignment = align(
        &paired.est,
        &paired.gt,
        options.align,
        options.align_first_n,
    )?;
    warnings.extend(alignment.warnings.iter().cloned());
    let est_aligned = alignment.apply(&paired.est);
    let ape = ape(&paired.gt, &est_aligned)?;
    let rpe = rpe(&paired.gt, &est_aligned, options.delta)?;
    if rpe.pairs.is_empty() {
        warnings.push(format!(
            "RPE: no pair of poses {:?} apart in the ground truth",
            options.delta
        ));
    }
    let kitti = match paired.pairing {
        Pairing::Index | Pairing::FrameIndex => {
            kitti_segment_errors_at(&gt.poses, &paired.gt_indices, &est_aligned)?
        }
        Pairing::Timestamp { .. } => kitti_segment_errors(&paired.gt, &est_aligned)?,
    };
    let paper_drift_m = paper_drift(&paired.gt, &est_aligned)?;
    let cumulative_position_error_m = cumulative_position_error(&paired.gt, &est_aligned)?;
    Ok(EvalReport {
        pairing: paired.pairing,
        pairing_statement: pairing_statement(&paired, gt, est),
        gt_poses: gt.len(),
        est_poses: est.len(),
        pairs: paired.len(),
        gt_path_length_m: path_distances(&paired.gt).last().copied().unwrap_or(0.0),
        alignment,
        ape,
        rpe,
        kitti,
        drift: DriftResult {
            reading: DRIFT_READING,
            final_drift_m: paper_drift_m.last().copied().unwrap_or(0.0),
            final_cumulative_position_error_m: cumulative_position_error_m
                .last()
                .copied()
                .unwrap_or(0.0),
            paper_drift_m,
            cumulative_position_error_m,
        },
        warnings,
        gt: paired.gt,
        est_aligned,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn square_route(n: usize) -> Vec<Pose> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.05;
                Pose::new(
                    Vector3::new(60.0 * t.sin(), 0.5 * t, 60.0 * (1.0 - t.cos())),
                    Vector3::new(0.0, t, 0.0),
                )
            })
            .collect()
    }

    #[test]
    fn evaluate_bundles_everything_without_nan() {
        let gt = Trajectory::new(square_route(200));
        let est = Trajectory::new(
            gt.poses
                .iter()
                .map(|p| {
                    let mut q = *p;
                    q.translation.vector *= 1.02;
                    q
                })
                .collect(),
        );
        for mode in [
            AlignMode::None,
            AlignMode::Se3,
            AlignMode::Sim3,
            AlignMode::Scale,
        ] {
            let options = EvalOptions {
                align: mode,
                ..EvalOptions::default()
            };
            let r = evaluate(&gt, &est, &options).unwrap();
            assert_eq!(r.pairs, 200);
            assert!(r.kitti.t_rel_percent().is_some());
            let json = serde_json::to_string(&r).unwrap();
            assert!(!json.contains("NaN") && !json.contains("null"), "{mode:?}");
            if matches!(mode, AlignMode::Sim3 | AlignMode::Scale) {
                assert!((r.alignment.scale - 1.0 / 1.02).abs() < 1e-9);
                assert!(r.ape.translation_m.max < 1e-9);
            }
        }
    }

    #[test]
    fn degenerate_and_short_trajectories_give_stated_fallbacks() {
        let constant = Trajectory::new(vec![Pose::translation(1.0, 2.0, 3.0); 5]);
        let r = evaluate(
            &constant,
            &constant,
            &EvalOptions {
                align: AlignMode::Sim3,
                delta: Delta::Metres(10.0),
                ..EvalOptions::default()
            },
        )
        .unwrap();
        assert!(matches!(r.kitti, KittiErrors::NoSegment { .. }));
        assert!(r.rpe.translation_m.is_none());
        assert_eq!(r.warnings.len(), 2, "{:?}", r.warnings);
        let json = serde_json::to_string(&r).unwrap();
        assert!(!json.contains("NaN") && !json.contains("null"), "{json}");

        let two = Trajectory::new(square_route(2));
        let err = evaluate(
            &two,
            &two,
            &EvalOptions {
                align: AlignMode::Sim3,
                ..EvalOptions::default()
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("at least 3 poses"), "{err}");
        let err = evaluate(
            &two,
            &Trajectory::new(square_route(3)),
            &EvalOptions::default(),
        );
        assert!(matches!(
            err,
            Err(MetricsError::CountMismatch { gt: 2, est: 3 })
        ));
    }

    #[test]
    fn a_13_column_estimate_is_paired_by_frame_index_against_line_numbers() {
        // 200 frames, about 600 m. The estimate is 2 % too large, lacks frames 0–2 and every 7th
        // frame, and has two frames past the ground truth's end.
        let gt = Trajectory::new(square_route(200));
        let frames: Vec<usize> = (3..202).filter(|f| f % 7 != 0).collect();
        let route = square_route(202);
        let scaled = |f: usize| {
            let mut p = route[f];
            p.translation.vector *= 1.02;
            p
        };
        let est = Trajectory {
            frame_indices: Some(frames.clone()),
            ..Trajectory::new(frames.iter().map(|&f| scaled(f)).collect())
        };
        let r = evaluate(&gt, &est, &EvalOptions::default()).unwrap();
        let paired: Vec<usize> = frames.iter().copied().filter(|&f| f < 200).collect();
        assert_eq!(r.pairing, Pairing::FrameIndex);
        assert_eq!(r.pairs, paired.len());
        assert_eq!(
            r.pairing_statement,
            format!(
                "by frame index, {} of 200 ground-truth frames (ground truth: line numbers; estimate: 13-column indices)",
                paired.len()
            )
        );
        assert_eq!(
            r.warnings,
            vec![
                "2 estimated poses are of frames the ground truth lacks (the first: frame 200); they are left out"
                    .to_string()
            ]
        );
        // Paired with the right frames, each error is 2 % of that frame's position.
        let expected_rmse = (paired
            .iter()
            .map(|&f| (0.02 * gt.poses[f].translation.vector.norm()).powi(2))
            .sum::<f64>()
            / paired.len() as f64)
            .sqrt();
        assert!(
            (r.ape.translation_m.rmse - expected_rmse).abs() < 1e-12,
            "{} vs {expected_rmse}",
            r.ape.translation_m.rmse
        );
        // The segments are the ground truth's: those of the complete estimate, less those
        // whose first or last frame is missing.
        let complete =
            kitti_segment_errors(&gt.poses, &(0..200).map(scaled).collect::<Vec<_>>()).unwrap();
        let (
            KittiErrors::Segments {
                segments: all_segments,
                segments_missing_frames: 0,
                ..
            },
            KittiErrors::Segments {
                segments,
                segments_missing_frames,
                ..
            },
        ) = (&complete, &r.kitti)
        else {
            panic!("{complete:?} / {:?}", r.kitti);
        };
        assert!(*segments_missing_frames > 0);
        assert_eq!(segments + segments_missing_frames, *all_segments);
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["pairing"]["method"], "frame_index");
        assert_eq!(json["pairing_statement"], r.pairing_statement.as_str());
        assert_eq!(
            json["kitti"]["segments_missing_frames"],
            *segments_missing_frames
        );
    }

    #[test]
    fn two_13_column_files_pair_on_their_common_frames() {
        let route = square_route(60);
        let pick = |frames: &[usize]| Trajectory {
            frame_indices: Some(frames.to_vec()),
            ..Trajectory::new(frames.iter().map(|&f| route[f]).collect())
        };
        let gt = pick(&(0..60).step_by(2).collect::<Vec<_>>());
        let est = pick(&(0..60).step_by(3).collect::<Vec<_>>());
        let r = evaluate(&gt, &est, &EvalOptions::default()).unwrap();
        // Frames 0, 6, …, 54: both have them, and the poses are equal.
        assert_eq!(r.pairs, 10);
        assert!(r.ape.translation_m.max < 1e-12);
        // Frames 3, 9, …, 57 are the estimate's only.
        assert_eq!(
            r.warnings,
            vec!["10 estimated poses are of frames the ground truth lacks (the first: frame 3); they are left out".to_string()]
        );
        assert!(r.pairing_statement.starts_with("by frame index, 10 of 30 ground-truth frames (ground truth: 13-column indices; estimate: 13-column indices)"), "{}", r.pairing_statement);
    }

    #[test]
    fn a_13_column_estimate_against_tum_pairs_by_frame_and_says_so() {
        let route = square_route(20);
        let gt = Trajectory::with_stamps(route.clone(), (0..20).map(|i| 0.1 * i as f64).collect());
        let est = Trajectory {
            frame_indices: Some((5..20).collect()),
            ..Trajectory::new(route[5..].to_vec())
        };
        let r = evaluate(&gt, &est, &EvalOptions::default()).unwrap();
        assert_eq!(r.pairing, Pairing::FrameIndex);
        assert_eq!(r.pairs, 15);
        assert!(r.ape.translation_m.max < 1e-12);
        assert_eq!(
            r.warnings,
            vec!["only the ground truth has timestamps: poses paired by frame index instead (a file without 13-column indices counts its lines as frames)".to_string()]
        );
    }
}
