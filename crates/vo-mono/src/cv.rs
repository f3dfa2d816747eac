//! The OpenCV calls of the monocular pipeline, converted at the edge: the 5-point essential
//! matrix with RANSAC, `recoverPose`, brute-force kNN matching and pyramidal KLT.

use nalgebra::{Matrix3, Point2, Rotation3, Translation3, UnitQuaternion, Vector3};
use opencv::boxed_ref::BoxedRef;
use opencv::calib3d;
use opencv::core::{DMatch, Mat, Point2d, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::features2d::BFMatcher;
use opencv::prelude::*;
use opencv::video;
use vo_config::KltParams;
use vo_dataset::GrayImage;
use vo_geometry::{nearest_rotation, PinholeCamera, Pose};
use vo_vision::convert::gray_as_mat;
use vo_vision::pnp::camera_matrix;
use vo_vision::{Descriptors, VisionError};

/// The relative motion of two views: `c1_from_c0` with a unit translation, and the indices of
/// the correspondences that passed RANSAC and the cheirality check.
#[derive(Debug, Clone)]
pub struct RelativeMotion {
    /// The second view's pose in the first's frame, the translation of unit length.
    pub c1_from_c0: Pose,
    /// Indices into the correspondences of those that passed RANSAC and cheirality.
    pub inliers: Vec<usize>,
}

/// The 5-point essential matrix in RANSAC, then `recoverPose` (cheirality), §2.1.2.
/// `Ok(None)` when OpenCV finds no essential matrix.
pub fn relative_motion(
    pts0: &[Point2<f64>],
    pts1: &[Point2<f64>],
    camera: &PinholeCamera,
    confidence: f64,
    threshold_px: f64,
) -> Result<Option<RelativeMotion>, VisionError> {
    // The 5-point solver needs 5 points; RANSAC needs more to tell inliers.
    const MIN_POINTS: usize = 8;
    if pts0.len() != pts1.len() || pts0.len() < MIN_POINTS {
        return Ok(None);
    }
    let a: Vector<Point2d> = pts0.iter().map(|p| Point2d::new(p.x, p.y)).collect();
    let b: Vector<Point2d> = pts1.iter().map(|p| Point2d::new(p.x, p.y)).collect();
    let k = camera_matrix(camera)?;
    let mut mask = Mat::default();
    // OpenCV's default iteration cap for findEssentialMat.
    const ESSENTIAL_MAX_ITERS: i32 = 1000;
    let e = calib3d::find_essential_mat(
        &a,
        &b,
        &k,
        calib3d::RANSAC,
        confidence,
        threshold_px,
        ESSENTIAL_MAX_ITERS,
        &mut mask,
    )?;
    // Several solutions come stacked (3k × 3); a degenerate sample gives none.
    if e.rows() < 3 || e.cols() != 3 {
        return Ok(None);
    }
    let e = e.row_range(&opencv::core::Range::new(0, 3)?)?.try_clone()?;
    let mut r = Mat::default();
    let mut t = Mat::default();
    let _good = calib3d::recover_pose_estimated(&e, &a, &b, &k, &mut r, &mut t, &mut mask)?;
    let mut rm = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            rm[(i, j)] = *r.at_2d::<f64>(i as i32, j as i32)?;
        }
    }
    let tv = Vector3::new(*t.at::<f64>(0)?, *t.at::<f64>(1)?, *t.at::<f64>(2)?);
    let Some(rot) = nearest_rotation(&rm) else {
        return Ok(None);
    };
    if !tv.iter().all(|v| v.is_finite()) || tv.norm() == 0.0 {
        return Ok(None);
    }
    let mut inliers = Vec::new();
    for i in 0..pts0.len() {
        if *mask.at::<u8>(i as i32)? != 0 {
            inliers.push(i);
        }
    }
    Ok(Some(RelativeMotion {
        c1_from_c0: Pose::from_parts(
            Translation3::from(tv.normalize()),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*rot.matrix())),
        ),
        inliers,
    }))
}

fn float_mat(d: &Descriptors) -> Result<Option<Mat>, VisionError> {
    match d {
        Descriptors::Float { data, dims } if !data.is_empty() && *dims > 0 => {
            let rows = (data.len() / dims) as i32;
            let m = Mat::new_rows_cols_with_data(rows, *dims as i32, data)?;
            Ok(Some(m.try_clone()?))
        }
        Descriptors::Binary {
            data,
            bytes_per_row,
        } if !data.is_empty() && *bytes_per_row > 0 => {
            let rows = (data.len() / bytes_per_row) as i32;
            let m = Mat::new_rows_cols_with_data(rows, *bytes_per_row as i32, data)?;
            Ok(Some(m.try_clone()?))
        }
        _ => Ok(None),
    }
}

/// Brute-force k = 2 matching of `query` against `train` with Lowe's ratio test, each train
/// row kept by its best query only. Returns (query, train) pairs.
pub fn ratio_match(
    query: &Descriptors,
    train: &Descriptors,
    ratio: f64,
) -> Result<Vec<(usize, usize)>, VisionError> {
    let (Some(q), Some(t)) = (float_mat(query)?, float_mat(train)?) else {
        return Ok(Vec::new());
    };
    let norm = if matches!(query, Descriptors::Binary { .. }) {
        opencv::core::NORM_HAMMING
    } else {
        opencv::core::NORM_L2
    };
    let matcher = BFMatcher::new(norm, false)?;
    let mut knn = Vector::<Vector<DMatch>>::new();
    matcher.knn_train_match(&q, &t, &mut knn, 2, &opencv::core::no_array(), false)?;
    let mut best_for_train: Vec<Option<(f32, usize)>> = vec![None; train.len()];
    for m in knn.iter() {
        if m.is_empty() {
            continue;
        }
        let first = m.get(0)?;
        let passes = m.len() < 2 || {
            let second = m.get(1)?;
            f64::from(first.distance) < ratio * f64::from(second.distance)
        };
        let (qi, ti) = (first.query_idx as usize, first.train_idx as usize);
        if !passes || ti >= train.len() || qi >= query.len() {
            continue;
        }
        let slot = &mut best_for_train[ti];
        if slot.is_none_or(|(d, _)| first.distance < d) {
            *slot = Some((first.distance, qi));
        }
    }
    let mut out: Vec<(usize, usize)> = best_for_train
        .iter()
        .enumerate()
        .filter_map(|(t, s)| s.map(|(_, q)| (q, t)))
        .collect();
    out.sort();
    Ok(out)
}

/// Pyramidal Lucas–Kanade from `prev` to `next` with a forward–backward check; `None` where a
/// point was lost, left the image, or did not come back to where it started.
pub fn track(
    prev: &GrayImage,
    next: &GrayImage,
    points: &[Point2<f64>],
    params: &KltParams,
) -> Result<Vec<Option<Point2<f64>>>, VisionError> {
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let a = gray_as_mat(prev)?;
    let b = gray_as_mat(next)?;
    let p0: Vector<Point2f> = points
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        30,
        0.01,
    )?;
    let window = Size::new(params.window_px, params.window_px);
    let flow = |from: &BoxedRef<'_, Mat>,
                to: &BoxedRef<'_, Mat>,
                src: &Vector<Point2f>|
     -> Result<_, VisionError> {
        let mut dst = Vector::<Point2f>::new();
        let mut status = Vector::<u8>::new();
        let mut err = Vector::<f32>::new();
        video::calc_optical_flow_pyr_lk(
            from,
            to,
            src,
            &mut dst,
            &mut status,
            &mut err,
            window,
            params.max_level,
            criteria,
            0,
            1e-4,
        )?;
        Ok((dst, status))
    };
    let (p1, s1) = flow(&a, &b, &p0)?;
    let (back, s2) = flow(&b, &a, &p1)?;
    let (w, h) = (f64::from(next.width), f64::from(next.height));
    let mut out = Vec::with_capacity(points.len());
    for (i, &p) in points.iter().enumerate() {
        let ok = s1.get(i)? != 0 && s2.get(i)? != 0;
        let q = p1.get(i)?;
        let r = back.get(i)?;
        let q = Point2::new(f64::from(q.x), f64::from(q.y));
        let fb = (Point2::new(f64::from(r.x), f64::from(r.y)) - p).norm();
        let inside = q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0;
        out.push((ok && inside && fb <= params.max_forward_backward_px).then_some(q));
    }
    Ok(out)
}
