//! Absolute pose error, as evo_ape: the translation part and the rotation angle.

use serde::Serialize;
use vo_geometry::Pose;

use crate::angle::angle_deg;
use crate::{MetricsError, Stats};

#[derive(Debug, Clone, PartialEq, Serialize)]
/// Absolute pose error statistics and the per-frame errors they summarise.
pub struct ApeResult {
    /// ‖t_est − t_gt‖ (m), evo's `translation_part`.
    pub translation_m: Stats,
    /// The angle of `R_estᵀ·R_gt` (degrees), evo's `angle_deg`.
    pub rotation_deg: Stats,
    /// ‖t_est − t_gt‖ of each pair (m).
    pub per_frame_translation_m: Vec<f64>,
    /// Rotation angle of each pair (degrees).
    pub per_frame_rotation_deg: Vec<f64>,
}

/// APE of an (already aligned) estimate against the ground truth, paired pose by pose.
pub fn ape(gt: &[Pose], est_aligned: &[Pose]) -> Result<ApeResult, MetricsError> {
    if gt.len() != est_aligned.len() {
        return Err(MetricsError::CountMismatch {
            gt: gt.len(),
            est: est_aligned.len(),
        });
    }
    let translation: Vec<f64> = gt
        .iter()
        .zip(est_aligned)
        .map(|(g, p)| (p.translation.vector - g.translation.vector).norm())
        .collect();
    // evo: E = P⁻¹·Q (Kümmerle's convention); its angle is that of R_Pᵀ·R_Q.
    let rotation: Vec<f64> = gt
        .iter()
        .zip(est_aligned)
        .map(|(g, p)| angle_deg(&(p.rotation.inverse() * g.rotation)))
        .collect();
    let (Some(translation_m), Some(rotation_deg)) = (Stats::of(&translation), Stats::of(&rotation))
    else {
        return Err(MetricsError::Empty {
            what: "the set of paired poses (or a pose is not finite)",
        });
    };
    Ok(ApeResult {
        translation_m,
        rotation_deg,
        per_frame_translation_m: translation,
        per_frame_rotation_deg: rotation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn known_offsets_and_rotations() {
        let gt: Vec<Pose> = (0..4)
            .map(|i| Pose::translation(f64::from(i), 0.0, 0.0))
            .collect();
        let est: Vec<Pose> = gt
            .iter()
            .enumerate()
            .map(|(i, g)| {
                Pose::new(
                    g.translation.vector + Vector3::new(0.0, 0.0, 0.5 * i as f64),
                    Vector3::new(0.0, 0.01 * i as f64, 0.0),
                )
            })
            .collect();
        let r = ape(&gt, &est).unwrap();
        assert_eq!(r.per_frame_translation_m, vec![0.0, 0.5, 1.0, 1.5]);
        assert!((r.translation_m.max - 1.5).abs() < 1e-15);
        assert!((r.rotation_deg.max - 0.03f64.to_degrees()).abs() < 1e-12);
        assert!(ape(&gt, &est[..3]).is_err());
    }
}
