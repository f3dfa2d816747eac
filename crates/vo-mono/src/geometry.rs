//! Two-view geometry in plain Rust: linear triangulation, bearing angles, reprojection.

use nalgebra::{Matrix4, Point2, Point3, Vector3};
use vo_geometry::{PinholeCamera, Pose};

/// Linear (DLT) triangulation from two views, as OpenCV's `triangulatePoints`: `c_from_w_a`
/// and `c_from_w_b` map world points into each camera; pixels are in the same camera.
/// `None` when the system is degenerate or the point is at infinity.
pub fn triangulate(
    camera: &PinholeCamera,
    c_from_w_a: &Pose,
    pixel_a: &Point2<f64>,
    c_from_w_b: &Pose,
    pixel_b: &Point2<f64>,
) -> Option<Point3<f64>> {
    let mut a = Matrix4::zeros();
    for (row, (pose, px)) in [(c_from_w_a, pixel_a), (c_from_w_b, pixel_b)]
        .into_iter()
        .enumerate()
    {
        let n = camera.unproject(px);
        let p = pose.to_homogeneous();
        for c in 0..4 {
            a[(2 * row, c)] = n.x * p[(2, c)] - p[(0, c)];
            a[(2 * row + 1, c)] = n.y * p[(2, c)] - p[(1, c)];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = v_t.row(k);
    // A homogeneous coordinate this close to 0 is a point at infinity (no parallax).
    const MIN_HOMOGENEOUS_W: f64 = 1e-12;
    if h[3].abs() < MIN_HOMOGENEOUS_W {
        return None;
    }
    let p = Point3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
    p.coords.iter().all(|v| v.is_finite()).then_some(p)
}

/// The unit bearing of a pixel in the world frame, for a camera at `w_from_c`.
pub fn world_bearing(camera: &PinholeCamera, w_from_c: &Pose, pixel: &Point2<f64>) -> Vector3<f64> {
    (w_from_c.rotation * camera.unproject(pixel)).normalize()
}

/// Reprojection error (px) of a world point in a camera `c_from_w`; `None` behind the camera.
pub fn reprojection_error(
    camera: &PinholeCamera,
    c_from_w: &Pose,
    point: &Point3<f64>,
    pixel: &Point2<f64>,
) -> Option<f64> {
    camera
        .project(&(c_from_w * point))
        .map(|p| (p - pixel).norm())
}

/// Interpolates between two poses: linear in translation, spherical in rotation.
pub fn interpolate(a: &Pose, b: &Pose, s: f64) -> Pose {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    let r = a.rotation.slerp(&b.rotation, s);
    Pose::from_parts(t.into(), r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn triangulates_an_exact_point() {
        let cam = PinholeCamera {
            fx: 700.0,
            fy: 700.0,
            cx: 600.0,
            cy: 180.0,
        };
        let a = Pose::identity();
        let b = Pose::from_parts(
            Translation3::new(-0.5, 0.1, -1.0),
            UnitQuaternion::from_euler_angles(0.01, 0.05, -0.02),
        );
        let x = Point3::new(2.0, -1.0, 15.0);
        let pa = cam.project(&(a * x)).unwrap();
        let pb = cam.project(&(b * x)).unwrap();
        let y = triangulate(&cam, &a, &pa, &b, &pb).unwrap();
        assert!((y - x).norm() < 1e-6, "{y}");
        assert!(reprojection_error(&cam, &b, &y, &pb).unwrap() < 1e-6);
        let mid = interpolate(&a, &b, 0.5);
        assert!((mid.translation.vector - b.translation.vector * 0.5).norm() < 1e-12);
    }
}
