//! Motion from 3D–2D correspondences: OpenCV's `solvePnPRansac` or, with
//! `PnpMethod::RustP3p`, the plain-Rust `vo_geometry::ransac`; and OpenCV's `solvePnPRefineLM`.

use nalgebra::{Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use opencv::calib3d;
use opencv::core::{Mat, Point2d, Point3d, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;
use vo_config::{PnpMethod, PnpParams};
use vo_geometry::ransac::{pnp_ransac, PnpRansacOptions};
use vo_geometry::{PinholeCamera, Pose};

use crate::VisionError;

/// Fewer correspondences than this and no PnP solver is run (EPnP needs 4, RANSAC samples 5).
pub const MIN_PNP_CORRESPONDENCES: usize = 6;

/// The motion `T_cur_ref` that maps reference-frame points into the current camera, and the
/// indices of the correspondences RANSAC kept.
#[derive(Debug, Clone)]
pub struct PnpSolution {
    /// `T_cur_ref`.
    pub pose: Pose,
    /// Indices of the inlier correspondences, into the points and pixels given.
    pub inliers: Vec<usize>,
}

/// OpenCV's `SOLVEPNP_*` flag, `None` for the solver that is not OpenCV's.
fn opencv_flag(method: PnpMethod) -> Option<i32> {
    match method {
        PnpMethod::Iterative => Some(calib3d::SOLVEPNP_ITERATIVE),
        PnpMethod::Epnp => Some(calib3d::SOLVEPNP_EPNP),
        PnpMethod::P3p => Some(calib3d::SOLVEPNP_P3P),
        PnpMethod::Ap3p => Some(calib3d::SOLVEPNP_AP3P),
        PnpMethod::Sqpnp => Some(calib3d::SOLVEPNP_SQPNP),
        PnpMethod::RustP3p => None,
    }
}

/// The pinhole matrix K of `camera` as a 3×3 `f64` `Mat`, for OpenCV's solvers.
pub fn camera_matrix(camera: &PinholeCamera) -> Result<Mat, VisionError> {
    Ok(Mat::from_slice_2d(&[
        [camera.fx, 0.0, camera.cx],
        [0.0, camera.fy, camera.cy],
        [0.0, 0.0, 1.0],
    ])?)
}

fn pose_to_rvec_tvec(pose: &Pose) -> Result<(Mat, Mat), VisionError> {
    let r = pose.rotation.scaled_axis();
    let t = pose.translation.vector;
    Ok((
        Mat::from_slice_2d(&[[r.x], [r.y], [r.z]])?,
        Mat::from_slice_2d(&[[t.x], [t.y], [t.z]])?,
    ))
}

fn rvec_tvec_to_pose(rvec: &Mat, tvec: &Mat) -> Result<Option<Pose>, VisionError> {
    let r = Vector3::new(
        *rvec.at::<f64>(0)?,
        *rvec.at::<f64>(1)?,
        *rvec.at::<f64>(2)?,
    );
    let t = Vector3::new(
        *tvec.at::<f64>(0)?,
        *tvec.at::<f64>(1)?,
        *tvec.at::<f64>(2)?,
    );
    if !(r.iter().chain(t.iter()).all(|v| v.is_finite())) {
        return Ok(None);
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::new(r));
    Ok(Some(Pose::from_parts(Translation3::from(t), rotation)))
}

/// RANSAC PnP from `points` (reference camera frame) to `pixels` (current image), optionally
/// started from `guess`. `Ok(None)` when there are too few correspondences or no solution.
pub fn solve_pnp_ransac(
    points: &[Point3<f64>],
    pixels: &[Point2<f64>],
    camera: &PinholeCamera,
    params: &PnpParams,
    guess: Option<&Pose>,
) -> Result<Option<PnpSolution>, VisionError> {
    if points.len() != pixels.len() {
        return Err(VisionError::PnpPoints {
            points: points.len(),
            pixels: pixels.len(),
        });
    }
    if points.len() < MIN_PNP_CORRESPONDENCES {
        return Ok(None);
    }
    let Some(flag) = opencv_flag(params.method) else {
        return solve_pnp_ransac_rust(points, pixels, camera, params, guess);
    };
    let object: Vector<Point3d> = points.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let image: Vector<Point2d> = pixels.iter().map(|p| Point2d::new(p.x, p.y)).collect();
    let k = camera_matrix(camera)?;
    let (mut rvec, mut tvec) = pose_to_rvec_tvec(&guess.copied().unwrap_or_else(Pose::identity))?;
    let mut inliers = Vector::<i32>::new();
    let found = calib3d::solve_pnp_ransac(
        &object,
        &image,
        &k,
        &Mat::default(),
        &mut rvec,
        &mut tvec,
        guess.is_some(),
        params.iterations,
        params.reprojection_threshold_px as f32,
        params.confidence,
        &mut inliers,
        flag,
    )?;
    if !found || inliers.len() < 4 {
        return Ok(None);
    }
    let Some(pose) = rvec_tvec_to_pose(&rvec, &tvec)? else {
        return Ok(None);
    };
    let inliers = inliers
        .iter()
        .filter_map(|i| usize::try_from(i).ok())
        .filter(|&i| i < points.len())
        .collect();
    Ok(Some(PnpSolution { pose, inliers }))
}

/// `vo_geometry::ransac` with the configured iterations, threshold, confidence and seed (the
/// same frame and seed always give the same motion).
fn solve_pnp_ransac_rust(
    points: &[Point3<f64>],
    pixels: &[Point2<f64>],
    camera: &PinholeCamera,
    params: &PnpParams,
    guess: Option<&Pose>,
) -> Result<Option<PnpSolution>, VisionError> {
    let options = PnpRansacOptions {
        max_iterations: usize::try_from(params.iterations.max(1)).unwrap_or(1),
        threshold_px: params.reprojection_threshold_px,
        confidence: params.confidence,
        seed: params.seed,
    };
    let solution = pnp_ransac(points, pixels, camera, &options, guess)?;
    Ok(solution.map(|s| PnpSolution {
        pose: s.pose,
        inliers: s.inliers,
    }))
}

/// OpenCV's Levenberg–Marquardt refinement of a pose on the given correspondences.
pub fn refine_lm(
    points: &[Point3<f64>],
    pixels: &[Point2<f64>],
    camera: &PinholeCamera,
    initial: &Pose,
) -> Result<Option<Pose>, VisionError> {
    if points.len() < MIN_PNP_CORRESPONDENCES {
        return Ok(Some(*initial));
    }
    let object: Vector<Point3d> = points.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let image: Vector<Point2d> = pixels.iter().map(|p| Point2d::new(p.x, p.y)).collect();
    let (mut rvec, mut tvec) = pose_to_rvec_tvec(initial)?;
    // OpenCV's default criteria for solvePnPRefineLM: 20 iterations or ε = DBL_EPSILON.
    let criteria = TermCriteria::new(
        TermCriteria_Type::EPS as i32 + TermCriteria_Type::COUNT as i32,
        20,
        f64::EPSILON,
    )?;
    calib3d::solve_pnp_refine_lm(
        &object,
        &image,
        &camera_matrix(camera)?,
        &Mat::default(),
        &mut rvec,
        &mut tvec,
        criteria,
    )?;
    rvec_tvec_to_pose(&rvec, &tvec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_without_a_seed_runs_with_the_ransacs_own_default() {
        // Runs made before `pnp.seed` existed used vo_geometry's default: the same numbers.
        assert_eq!(
            vo_config::DEFAULT_PNP_SEED,
            vo_geometry::ransac::DEFAULT_RANSAC_SEED
        );
        assert_eq!(PnpParams::default().seed, vo_config::DEFAULT_PNP_SEED);
    }

    const CAMERA: PinholeCamera = PinholeCamera {
        fx: 718.856,
        fy: 718.856,
        cx: 607.1928,
        cy: 185.2157,
    };

    /// 300 points 4–40 m ahead, every third pixel moved 30 px (an outlier), the rest exact.
    fn correspondences(truth: &Pose) -> (Vec<Point3<f64>>, Vec<Point2<f64>>) {
        let mut points = Vec::new();
        let mut pixels = Vec::new();
        for k in 0..300 {
            let (a, b) = ((k * 37 % 101) as f64 / 101.0, (k * 59 % 97) as f64 / 97.0);
            let depth = 4.0 + 36.0 * ((k * 13 % 89) as f64 / 89.0);
            let p = Point3::from(CAMERA.unproject(&Point2::new(a * 1226.0, b * 370.0)) * depth);
            let mut px = CAMERA.project(&(truth * p)).unwrap();
            if k % 3 == 0 {
                px.x += 30.0;
            }
            points.push(p);
            pixels.push(px);
        }
        (points, pixels)
    }

    #[test]
    fn rust_p3p_and_opencv_agree_on_pose_and_inliers() {
        let truth = Pose::new(
            Vector3::new(0.03, -0.01, -0.9),
            Vector3::new(0.005, 0.02, -0.002),
        );
        let (points, pixels) = correspondences(&truth);
        let expected: Vec<usize> = (0..300).filter(|k| k % 3 != 0).collect();
        for method in [PnpMethod::RustP3p, PnpMethod::Sqpnp] {
            let params = PnpParams {
                method,
                ..PnpParams::default()
            };
            let s = solve_pnp_ransac(&points, &pixels, &CAMERA, &params, None)
                .unwrap()
                .expect("a solution");
            let e = s.pose.inverse() * truth;
            assert!(
                e.rotation.angle() < 1e-6 && e.translation.vector.norm() < 1e-5,
                "{method:?}: {e:?}"
            );
            assert_eq!(s.inliers, expected, "{method:?}");
        }
    }

    #[test]
    fn rust_p3p_reports_mismatched_input_and_survives_nan() {
        let params = PnpParams {
            method: PnpMethod::RustP3p,
            ..PnpParams::default()
        };
        let truth = Pose::identity();
        let (mut points, pixels) = correspondences(&truth);
        let err = solve_pnp_ransac(&points, &pixels[..10], &CAMERA, &params, None).unwrap_err();
        assert!(err.to_string().contains("points for 10 pixels"), "{err}");
        points[1].x = f64::NAN;
        let s = solve_pnp_ransac(&points, &pixels, &CAMERA, &params, None)
            .unwrap()
            .unwrap();
        assert!(
            !s.inliers.contains(&1) && s.inliers.len() == 199,
            "{}",
            s.inliers.len()
        );
    }
}
