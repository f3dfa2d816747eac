//! One observation's residuals and their Jacobians in the camera pose and the landmark.

use nalgebra::{Matrix3, Point3, SMatrix, Vector3};

use super::problem::WindowObservation;
use crate::{Pose, StereoRig};

/// Points closer than this (m) in front of the camera are not linearised: the projection's
/// Jacobian grows as 1/Z² and the observation says nothing reliable there.
pub(super) const MIN_DEPTH_M: f64 = 1e-3;

/// An observation linearised at a pose and a landmark: residuals (px; the third is the
/// right-image column's, 0 when the observation has none) and their Jacobians.
#[derive(Debug, Clone, Copy)]
pub(super) struct Linearized {
    pub(super) residual: Vector3<f64>,
    /// Whether the third row (the right image) counts.
    pub(super) stereo: bool,
    /// d residual / d ξ, with the pose updated as `T ← Exp(ξ)·T`, ξ = (ω, v): the camera-frame
    /// point moves by ω × Y + v.
    pub(super) d_pose: SMatrix<f64, 3, 6>,
    /// d residual / d X (the landmark in world coordinates).
    pub(super) d_point: Matrix3<f64>,
}

/// The residuals of `obs` under `t_cam_world` and `landmark`: left (u, v) and, when observed,
/// the right column, whose observation is corrected by `disparity_offset_px`
/// (observed = true + offset). `None` when the landmark is not in front of the camera.
pub(super) fn residuals(
    t_cam_world: &Pose,
    landmark: &Point3<f64>,
    obs: &WindowObservation,
    rig: &StereoRig,
    disparity_offset_px: f64,
) -> Option<(Vector3<f64>, bool)> {
    let y = t_cam_world * landmark;
    // NaN fails the comparison too.
    if y.z.is_nan() || y.z <= MIN_DEPTH_M {
        return None;
    }
    let c = &rig.camera;
    let u = c.fx * y.x / y.z + c.cx;
    let v = c.fy * y.y / y.z + c.cy;
    let right = obs.right_x.map(|xr| {
        let ur = c.fx * (y.x - rig.baseline) / y.z + c.cx;
        ur - (xr - disparity_offset_px)
    });
    Some((
        Vector3::new(u - obs.left.x, v - obs.left.y, right.unwrap_or(0.0)),
        right.is_some(),
    ))
}

/// [`residuals`] with their Jacobians (hand-derived; checked against central differences in
/// the tests below).
pub(super) fn linearize(
    t_cam_world: &Pose,
    landmark: &Point3<f64>,
    obs: &WindowObservation,
    rig: &StereoRig,
    disparity_offset_px: f64,
) -> Option<Linearized> {
    let (residual, stereo) = residuals(t_cam_world, landmark, obs, rig, disparity_offset_px)?;
    let y = t_cam_world * landmark;
    let c = &rig.camera;
    let iz = 1.0 / y.z;
    // d(u, v, u_right)/dY: the right camera sees Y − (b, 0, 0).
    let mut d_y = Matrix3::new(
        c.fx * iz,
        0.0,
        -c.fx * y.x * iz * iz,
        0.0,
        c.fy * iz,
        -c.fy * y.y * iz * iz,
        c.fx * iz,
        0.0,
        -c.fx * (y.x - rig.baseline) * iz * iz,
    );
    if !stereo {
        d_y.row_mut(2).fill(0.0);
    }
    // dY/dξ = [−[Y]× | I]; dY/dX = R.
    let mut d_y_d_xi = SMatrix::<f64, 3, 6>::zeros();
    d_y_d_xi
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-y.coords.cross_matrix()));
    d_y_d_xi
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&Matrix3::identity());
    let rotation = t_cam_world.rotation.to_rotation_matrix();
    Some(Linearized {
        residual,
        stereo,
        d_pose: d_y * d_y_d_xi,
        d_point: d_y * rotation.matrix(),
    })
}

/// `Exp(ξ)·T`: the pose after the update ξ = (ω, v) (the convention of [`Linearized::d_pose`]).
pub(super) fn apply_pose_step(t_cam_world: &Pose, step: &SMatrix<f64, 6, 1>) -> Pose {
    let omega = Vector3::new(step[0], step[1], step[2]);
    let v = Vector3::new(step[3], step[4], step[5]);
    Pose::new(v, omega) * t_cam_world
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PinholeCamera;
    use nalgebra::{Point2, Translation3, UnitQuaternion};

    fn rig() -> StereoRig {
        StereoRig {
            camera: PinholeCamera {
                fx: 718.856,
                fy: 718.856,
                cx: 607.1928,
                cy: 185.2157,
            },
            baseline: 0.5372,
            width: 1241,
            height: 376,
            left_offset_in_cam0: [0.0; 3],
            left_rotation_in_cam0: crate::IDENTITY_ROWS,
        }
    }

    fn pose() -> Pose {
        Pose::from_parts(
            Translation3::new(0.3, -0.2, 1.1),
            UnitQuaternion::from_euler_angles(0.05, -0.12, 0.3),
        )
    }

    /// Every hand-derived Jacobian against central differences of [`residuals`] (Basalt's
    /// test_utils habit): pose columns by `apply_pose_step`, point columns by moving X.
    #[test]
    fn jacobians_match_central_differences() {
        let rig = rig();
        let t = pose();
        let x = Point3::new(1.5, 0.7, 9.0);
        for right_x in [Some(402.5), None] {
            let obs = WindowObservation {
                pose: 0,
                landmark: 0,
                left: Point2::new(700.0, 200.0),
                right_x,
            };
            let offset = 0.37;
            let lin = linearize(&t, &x, &obs, &rig, offset).expect("in front");
            let h = 1e-6;
            for k in 0..6 {
                let mut step = SMatrix::<f64, 6, 1>::zeros();
                step[k] = h;
                let plus = residuals(&apply_pose_step(&t, &step), &x, &obs, &rig, offset).unwrap();
                step[k] = -h;
                let minus = residuals(&apply_pose_step(&t, &step), &x, &obs, &rig, offset).unwrap();
                let numeric = (plus.0 - minus.0) / (2.0 * h);
                let analytic = lin.d_pose.column(k);
                assert!(
                    (numeric - analytic).norm() < 1e-4 * (1.0 + numeric.norm()),
                    "pose column {k} ({right_x:?}): numeric {numeric} analytic {analytic}"
                );
            }
            for k in 0..3 {
                let mut plus = x;
                plus[k] += h;
                let mut minus = x;
                minus[k] -= h;
                let numeric = (residuals(&t, &plus, &obs, &rig, offset).unwrap().0
                    - residuals(&t, &minus, &obs, &rig, offset).unwrap().0)
                    / (2.0 * h);
                let analytic = lin.d_point.column(k);
                assert!(
                    (numeric - analytic).norm() < 1e-4 * (1.0 + numeric.norm()),
                    "point column {k} ({right_x:?}): numeric {numeric} analytic {analytic}"
                );
            }
            if right_x.is_none() {
                assert_eq!(lin.d_pose.row(2).norm() + lin.d_point.row(2).norm(), 0.0);
            }
        }
    }

    #[test]
    fn the_right_column_is_corrected_by_the_offset_and_points_behind_are_refused() {
        let rig = rig();
        let t = Pose::identity();
        let x = Point3::new(0.0, 0.0, 10.0);
        let c = rig.camera;
        let true_right = c.cx - c.fx * rig.baseline / 10.0;
        let obs = WindowObservation {
            pose: 0,
            landmark: 0,
            left: Point2::new(c.cx, c.cy),
            right_x: Some(true_right + 0.5),
        };
        let (r, stereo) = residuals(&t, &x, &obs, &rig, 0.5).unwrap();
        assert!(stereo && r.norm() < 1e-9, "{r}");
        let (r, _) = residuals(&t, &x, &obs, &rig, 0.0).unwrap();
        assert!((r.z + 0.5).abs() < 1e-9, "{r}");
        assert!(residuals(&t, &Point3::new(0.0, 0.0, -1.0), &obs, &rig, 0.0).is_none());
        assert!(residuals(&t, &Point3::new(0.0, 0.0, f64::NAN), &obs, &rig, 0.0).is_none());
    }
}
