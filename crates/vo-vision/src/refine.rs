//! Pose refinement on both images of the current stereo pair (plain Rust, nalgebra).
//!
//! PnP fits the reference frame's triangulated points to the current left image only, so the
//! depth error of those points (growing with Z²) leaks into the translation. Where the current
//! feature is itself stereo-matched, its right-image column constrains depth directly: the
//! refinement minimises the left and right reprojection errors together (the four-image
//! formulation of libviso2), Gauss–Newton with a Huber loss.

use nalgebra::{Matrix6, Point2, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use vo_geometry::{Pose, StereoRig};

/// Residuals beyond this (px) are down-weighted linearly (Huber): inlier feature noise on KITTI
/// is about a pixel.
pub const HUBER_THRESHOLD_PX: f64 = 1.0;
/// Gauss–Newton iterations; the PnP start is close, so a few suffice.
pub const MAX_ITERATIONS: usize = 10;
/// Stop when the update is below this (radians / metres).
const CONVERGED_STEP: f64 = 1e-10;

/// One correspondence: a reference-frame 3D point and where it is seen now.
#[derive(Debug, Clone, Copy)]
pub struct StereoObservation {
    pub point: Point3<f64>,
    pub left: Point2<f64>,
    /// The right-image column of the same feature, when it is stereo-matched in this frame.
    pub right_x: Option<f64>,
}

/// Left and right reprojection residuals of one observation under `pose` (`None` when the
/// point falls behind the camera).
pub fn residuals(
    pose: &Pose,
    obs: &StereoObservation,
    rig: &StereoRig,
) -> Option<(Vector3<f64>, bool)> {
    let y = pose * obs.point;
    if y.z <= 1e-6 {
        return None;
    }
    let c = &rig.camera;
    let u = c.fx * y.x / y.z + c.cx;
    let v = c.fy * y.y / y.z + c.cy;
    let ur = c.fx * (y.x - rig.baseline) / y.z + c.cx;
    let rr = obs.right_x.map(|x| ur - x).unwrap_or(0.0);
    Some((
        Vector3::new(u - obs.left.x, v - obs.left.y, rr),
        obs.right_x.is_some(),
    ))
}

fn huber_weight(r: f64) -> f64 {
    let a = r.abs();
    if a <= HUBER_THRESHOLD_PX {
        1.0
    } else {
        HUBER_THRESHOLD_PX / a
    }
}

/// Refines `initial` (`T_cur_ref`) on `observations`. Returns the initial pose unchanged when
/// the system is degenerate.
pub fn refine_stereo_pose(
    initial: &Pose,
    observations: &[StereoObservation],
    rig: &StereoRig,
) -> Pose {
    let mut pose = *initial;
    let c = &rig.camera;
    for _ in 0..MAX_ITERATIONS {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        let mut used = 0;
        for obs in observations {
            let y = pose * obs.point;
            if y.z <= 1e-6 {
                continue;
            }
            let Some((r, has_right)) = residuals(&pose, obs, rig) else {
                continue;
            };
            let iz = 1.0 / y.z;
            let iz2 = iz * iz;
            // d(Y)/d(δ) for the left-multiplied update exp(δ)·T with δ = (ω, v): [−[Y]× | I].
            let dy = |k: usize| -> Vector3<f64> {
                match k {
                    0 => Vector3::new(0.0, -y.z, y.y),
                    1 => Vector3::new(y.z, 0.0, -y.x),
                    2 => Vector3::new(-y.y, y.x, 0.0),
                    3 => Vector3::new(1.0, 0.0, 0.0),
                    4 => Vector3::new(0.0, 1.0, 0.0),
                    _ => Vector3::new(0.0, 0.0, 1.0),
                }
            };
            let mut ju = Vector6::zeros();
            let mut jv = Vector6::zeros();
            let mut jr = Vector6::zeros();
            for k in 0..6 {
                let d = dy(k);
                ju[k] = c.fx * (d.x * iz - y.x * d.z * iz2);
                jv[k] = c.fy * (d.y * iz - y.y * d.z * iz2);
                jr[k] = c.fx * (d.x * iz - (y.x - rig.baseline) * d.z * iz2);
            }
            let wu = huber_weight(r.x);
            let wv = huber_weight(r.y);
            h += wu * ju * ju.transpose() + wv * jv * jv.transpose();
            g += wu * r.x * ju + wv * r.y * jv;
            if has_right {
                let wr = huber_weight(r.z);
                h += wr * jr * jr.transpose();
                g += wr * r.z * jr;
            }
            used += 1;
        }
        if used < 3 {
            return *initial;
        }
        let Some(step) = h.cholesky().map(|ch| -ch.solve(&g)) else {
            return pose;
        };
        if !step.iter().all(|v| v.is_finite()) {
            return pose;
        }
        let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(step[0], step[1], step[2]));
        let update = Pose::from_parts(Translation3::new(step[3], step[4], step[5]), rotation);
        pose = update * pose;
        if step.norm() < CONVERGED_STEP {
            break;
        }
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;
    use vo_geometry::PinholeCamera;

    fn rig() -> StereoRig {
        StereoRig {
            camera: PinholeCamera {
                fx: 707.0,
                fy: 707.0,
                cx: 600.0,
                cy: 185.0,
            },
            baseline: 0.54,
            width: 1226,
            height: 370,
            left_offset_in_cam0: [0.0; 3],
        }
    }

    #[test]
    fn converges_to_the_true_motion_from_a_perturbed_start() {
        let rig = rig();
        let truth = Pose::new(
            Vector3::new(0.05, -0.02, -1.2),
            Vector3::new(0.002, 0.01, -0.001),
        );
        let mut obs = Vec::new();
        for i in 0..60 {
            let f = f64::from(i);
            let p = Point3::new(
                (f * 0.37).sin() * 8.0,
                (f * 0.53).cos() * 2.0,
                6.0 + (f * 0.71).sin().abs() * 30.0,
            );
            let y = truth * p;
            let left = rig.camera.project(&y).unwrap();
            let right_x = rig.camera.fx * (y.x - rig.baseline) / y.z + rig.camera.cx;
            obs.push(StereoObservation {
                point: p,
                left,
                right_x: (i % 2 == 0).then_some(right_x),
            });
        }
        let start = Pose::new(Vector3::new(0.0, 0.0, -1.0), Vector3::new(0.0, 0.0, 0.0));
        let refined = refine_stereo_pose(&start, &obs, &rig);
        let err = refined.inverse() * truth;
        assert!(
            err.translation.vector.norm() < 1e-8,
            "{}",
            err.translation.vector.norm()
        );
        assert!(err.rotation.angle() < 1e-9);
    }

    #[test]
    fn too_few_observations_keep_the_start() {
        let start = Pose::new(Vector3::new(0.0, 0.0, -1.0), Vector3::zeros());
        let refined = refine_stereo_pose(&start, &[], &rig());
        assert_eq!(refined, start);
    }
}
