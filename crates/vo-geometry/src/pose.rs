use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A rigid transform in 3D (rotation + translation), double precision.
pub type Pose = Isometry3<f64>;

/// Builds a pose from 12 numbers, a row-major 3×4 matrix `[R | t]` (the KITTI pose format).
///
/// The rotation block is projected onto SO(3) (nearest rotation in the Frobenius sense), since
/// text files carry rounded numbers. Returns `None` when the numbers are non-finite or the block
/// is far from a rotation (|det − 1| > 1e-2 or orthogonality error > 1e-2).
pub fn pose_from_row_major_3x4(m: &[f64; 12]) -> Option<Pose> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let t = Vector3::new(m[3], m[7], m[11]);
    const ROTATION_TOLERANCE: f64 = 1e-2;
    let orthogonality_error = (r.transpose() * r - Matrix3::identity()).norm();
    if orthogonality_error > ROTATION_TOLERANCE
        || (r.determinant() - 1.0).abs() > ROTATION_TOLERANCE
    {
        return None;
    }
    let rotation = nearest_rotation(&r)?;
    Some(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// The rotation nearest to `m` in the Frobenius norm: `U·diag(1, 1, det(U·Vᵀ))·Vᵀ` from the SVD.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    d[(2, 2)] = (u * v_t).determinant().signum();
    Some(Rotation3::from_matrix_unchecked(u * d * v_t))
}

/// The 12 numbers of a pose as a row-major 3×4 matrix `[R | t]`.
pub fn pose_to_row_major_3x4(pose: &Pose) -> [f64; 12] {
    let r = pose.rotation.to_rotation_matrix();
    let r = r.matrix();
    let t = pose.translation.vector;
    [
        r[(0, 0)],
        r[(0, 1)],
        r[(0, 2)],
        t.x,
        r[(1, 0)],
        r[(1, 1)],
        r[(1, 2)],
        t.y,
        r[(2, 0)],
        r[(2, 1)],
        r[(2, 2)],
        t.z,
    ]
}

/// `a⁻¹ · b`: the motion from pose `a` to pose `b`, expressed in frame `a`.
pub fn relative_pose(a: &Pose, b: &Pose) -> Pose {
    a.inverse() * b
}

/// The rotation angle of a pose in radians, in [0, π].
pub fn rotation_angle(pose: &Pose) -> f64 {
    pose.rotation.angle()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_major_round_trip() {
        let pose = Isometry3::new(Vector3::new(1.0, -2.0, 3.5), Vector3::new(0.1, -0.3, 0.2));
        let m = pose_to_row_major_3x4(&pose);
        let back = pose_from_row_major_3x4(&m).unwrap();
        assert!((back.to_homogeneous() - pose.to_homogeneous()).norm() < 1e-12);
        // The layout is [r00 r01 r02 tx r10 ...]: translation sits at indices 3, 7, 11.
        assert_eq!([m[3], m[7], m[11]], [1.0, -2.0, 3.5]);
    }

    #[test]
    fn rejects_non_rotation_and_non_finite() {
        let mut m = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        assert!(pose_from_row_major_3x4(&m).is_some());
        m[0] = 2.0;
        assert!(pose_from_row_major_3x4(&m).is_none());
        m[0] = f64::NAN;
        assert!(pose_from_row_major_3x4(&m).is_none());
    }

    #[test]
    fn relative_pose_composes_back() {
        let a = Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 0.5, 0.0));
        let b = Isometry3::new(Vector3::new(0.0, 2.0, 1.0), Vector3::new(0.2, 0.0, 0.1));
        let rel = relative_pose(&a, &b);
        assert!(((a * rel).to_homogeneous() - b.to_homogeneous()).norm() < 1e-12);
        assert!(
            (rotation_angle(&Isometry3::rotation(Vector3::new(0.0, 0.3, 0.0))) - 0.3).abs() < 1e-12
        );
    }
}
