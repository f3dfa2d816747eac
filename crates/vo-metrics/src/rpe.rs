//! Relative pose error between frames i and i+Δ, as evo_rpe.

use serde::Serialize;
use vo_geometry::{relative_pose, Pose};

use crate::angle::angle_deg;
use crate::{MetricsError, Stats};

/// The step between the two poses of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "unit", content = "value", rename_all = "lowercase")]
pub enum Delta {
    /// A number of frames (≥ 1).
    Frames(usize),
    /// Metres of ground-truth path length (> 0).
    Metres(f64),
}

#[derive(Debug, Clone, PartialEq, Serialize)]
/// Relative pose error statistics and the per-pair errors they summarise.
pub struct RpeResult {
    /// The step between the poses of a pair.
    pub delta: Delta,
    /// The (i, j) index pairs compared.
    pub pairs: Vec<(usize, usize)>,
    /// ‖t_E‖ (m); absent when no pair fits in the trajectory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub translation_m: Option<Stats>,
    /// angle(R_E) (degrees); absent when no pair fits in the trajectory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotation_deg: Option<Stats>,
    /// ‖t_E‖ of each pair (m).
    pub per_pair_translation_m: Vec<f64>,
    /// angle(R_E) of each pair (degrees).
    pub per_pair_rotation_deg: Vec<f64>,
}

/// The index pairs evo uses with `all_pairs` off (its default), on the ground truth's poses (evo
/// `--pairs_from_reference`; evo's own default takes them from the estimate):
/// - frames: (0, Δ), (Δ, 2Δ), … — consecutive, non-overlapping
///   (`filters.filter_pairs_by_index`);
/// - metres: the path length is accumulated from the last pair's end and a pair closes at the
///   first pose where it reaches Δ, after which the accumulator restarts from zero
///   (`filters.filter_pairs_by_path`).
pub fn delta_pairs(gt: &[Pose], delta: Delta) -> Result<Vec<(usize, usize)>, MetricsError> {
    let mut ids = vec![0usize];
    match delta {
        Delta::Frames(0) => {
            return Err(MetricsError::Parameter(
                "the RPE delta must be at least 1 frame".into(),
            ))
        }
        Delta::Frames(d) => ids.extend((d..gt.len()).step_by(d)),
        Delta::Metres(d) => {
            if !(d > 0.0 && d.is_finite()) {
                return Err(MetricsError::Parameter(format!(
                    "the RPE delta must be a positive number of metres, got {d}"
                )));
            }
            let mut path = 0.0;
            for (i, w) in gt.windows(2).enumerate() {
                path += (w[1].translation.vector - w[0].translation.vector).norm();
                if path >= d {
                    ids.push(i + 1);
                    path = 0.0;
                }
            }
        }
    }
    if gt.is_empty() {
        return Ok(Vec::new());
    }
    Ok(ids.windows(2).map(|w| (w[0], w[1])).collect())
}

/// RPE: for each pair (i, j), E = (Q_i⁻¹·Q_j)⁻¹·(P_i⁻¹·P_j) with Q the ground truth and P the
/// estimate; the translation norm and the rotation angle of E.
pub fn rpe(gt: &[Pose], est: &[Pose], delta: Delta) -> Result<RpeResult, MetricsError> {
    if gt.len() != est.len() {
        return Err(MetricsError::CountMismatch {
            gt: gt.len(),
            est: est.len(),
        });
    }
    let pairs = delta_pairs(gt, delta)?;
    let errors: Vec<Pose> = pairs
        .iter()
        .map(|&(i, j)| {
            relative_pose(
                &relative_pose(&gt[i], &gt[j]),
                &relative_pose(&est[i], &est[j]),
            )
        })
        .collect();
    let translation: Vec<f64> = errors.iter().map(|e| e.translation.vector.norm()).collect();
    let rotation: Vec<f64> = errors.iter().map(|e| angle_deg(&e.rotation)).collect();
    Ok(RpeResult {
        delta,
        translation_m: Stats::of(&translation),
        rotation_deg: Stats::of(&rotation),
        pairs,
        per_pair_translation_m: translation,
        per_pair_rotation_deg: rotation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn curve(n: usize) -> Vec<Pose> {
        (0..n)
            .map(|i| {
                let f = i as f64;
                Pose::new(
                    Vector3::new((0.1 * f).sin() * 5.0, 0.0, f),
                    Vector3::new(0.0, 0.05 * f, 0.0),
                )
            })
            .collect()
    }

    #[test]
    fn exact_trajectory_has_zero_rpe_even_when_moved() {
        let gt = curve(30);
        // A rigid change of the world frame cancels in the relative motions.
        let offset = Pose::new(Vector3::new(4.0, -1.0, 2.0), Vector3::new(0.2, 0.3, -0.1));
        let est: Vec<Pose> = gt.iter().map(|p| offset * p).collect();
        for delta in [Delta::Frames(1), Delta::Frames(7), Delta::Metres(3.0)] {
            let r = rpe(&gt, &est, delta).unwrap();
            assert!(!r.pairs.is_empty());
            assert!(r.translation_m.unwrap().max < 1e-12, "{delta:?}");
            assert!(r.rotation_deg.unwrap().max < 1e-10, "{delta:?}");
        }
    }

    #[test]
    fn pairs_follow_evo() {
        let gt = curve(10);
        assert_eq!(
            delta_pairs(&gt, Delta::Frames(3)).unwrap(),
            vec![(0, 3), (3, 6), (6, 9)]
        );
        // A straight line with 1 m steps: every 2.5 m closes at the 3rd step, then restarts.
        let line: Vec<Pose> = (0..8)
            .map(|i| Pose::translation(0.0, 0.0, f64::from(i)))
            .collect();
        assert_eq!(
            delta_pairs(&line, Delta::Metres(2.5)).unwrap(),
            vec![(0, 3), (3, 6)]
        );
        assert!(delta_pairs(&gt, Delta::Frames(0)).is_err());
        assert!(delta_pairs(&gt, Delta::Metres(f64::NAN)).is_err());
        // Longer than the trajectory: no pair, no statistics, no NaN.
        let r = rpe(&gt, &gt, Delta::Frames(50)).unwrap();
        assert!(r.pairs.is_empty() && r.translation_m.is_none());
    }

    #[test]
    fn known_step_error() {
        let gt: Vec<Pose> = (0..5)
            .map(|i| Pose::translation(0.0, 0.0, f64::from(i)))
            .collect();
        let est: Vec<Pose> = (0..5)
            .map(|i| Pose::translation(0.0, 0.0, 1.1 * f64::from(i)))
            .collect();
        let r = rpe(&gt, &est, Delta::Frames(2)).unwrap();
        let t = r.translation_m.unwrap();
        assert!((t.mean - 0.2).abs() < 1e-12 && (t.std).abs() < 1e-12);
    }
}
