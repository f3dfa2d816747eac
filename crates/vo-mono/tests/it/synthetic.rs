//! Two-view geometry on exact synthetic correspondences: the bootstrap's essential matrix and
//! `recoverPose` give back the relative motion up to scale.

use nalgebra::{Point3, Translation3, UnitQuaternion};
use vo_geometry::{PinholeCamera, Pose};
use vo_mono::cv::relative_motion;
use vo_mono::geometry::triangulate;

/// A small deterministic generator (no rand dependency).
fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn bootstrap_recovers_the_relative_pose_up_to_scale() {
    let camera = PinholeCamera {
        fx: 718.856,
        fy: 718.856,
        cx: 607.1928,
        cy: 185.2157,
    };
    // Forward motion with a little turn, as a car between frames 0 and 6.
    let c1_from_c0 = Pose::from_parts(
        Translation3::new(0.05, -0.02, -4.0),
        UnitQuaternion::from_euler_angles(0.005, 0.03, -0.002),
    );
    let mut s = 7u64;
    let (mut a, mut b, mut pts) = (Vec::new(), Vec::new(), Vec::new());
    while a.len() < 300 {
        let p = Point3::new(
            -15.0 + 30.0 * lcg(&mut s),
            -3.0 + 5.0 * lcg(&mut s),
            8.0 + 40.0 * lcg(&mut s),
        );
        let (Some(pa), Some(pb)) = (camera.project(&p), camera.project(&(c1_from_c0 * p))) else {
            continue;
        };
        let inside =
            |q: &nalgebra::Point2<f64>| q.x >= 0.0 && q.x < 1241.0 && q.y >= 0.0 && q.y < 376.0;
        if inside(&pa) && inside(&pb) {
            a.push(pa);
            b.push(pb);
            pts.push(p);
        }
    }
    // 10 % gross outliers.
    for i in (0..a.len()).step_by(10) {
        b[i].y += 40.0 + 30.0 * lcg(&mut s);
    }
    let m = relative_motion(&a, &b, &camera, 0.999, 0.5)
        .unwrap()
        .unwrap();
    let dr = (m.c1_from_c0.rotation.inverse() * c1_from_c0.rotation)
        .angle()
        .to_degrees();
    assert!(dr < 0.01, "rotation off by {dr} deg");
    let t_true = c1_from_c0.translation.vector.normalize();
    let dt = m.c1_from_c0.translation.vector.angle(&t_true).to_degrees();
    assert!(dt < 0.1, "translation direction off by {dt} deg");
    assert!(m.inliers.len() >= 260, "{} inliers", m.inliers.len());
    // An outlier moved along its epipolar line is consistent with the geometry; a few may pass.
    let passed = m.inliers.iter().filter(|i| *i % 10 == 0).count();
    assert!(passed <= 5, "{passed} of 30 outliers passed");
    // Triangulated with the recovered unit baseline, the points are the truth scaled.
    let scale = c1_from_c0.translation.vector.norm();
    let i = m.inliers[0];
    let x = triangulate(&camera, &Pose::identity(), &a[i], &m.c1_from_c0, &b[i]).unwrap();
    assert!((x.coords * scale - pts[i].coords).norm() < 1e-3 * pts[i].coords.norm());
}
