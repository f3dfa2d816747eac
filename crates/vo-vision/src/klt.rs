//! Sub-pixel refinement of temporal correspondences with pyramidal Lucas–Kanade (OpenCV).
//!
//! A descriptor match pairs two detections, each localised only as well as its detector does
//! (a pixel for FAST and GFTT, worse at coarse pyramid levels). Aligning the reference image's
//! patch about the reference feature with the current image, started at the matched keypoint,
//! finds where that same image point went, to a fraction of a pixel.

use nalgebra::Point2;
use opencv::core::{Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::video;
use vo_dataset::GrayImage;

use crate::convert::gray_as_mat;
use crate::VisionError;

/// Lucas–Kanade window (px): large enough for texture, small enough to stay on one surface.
/// 11 instead of 15 halves KLT's cost (705 M -> 349 M instructions on the 11 carried frames,
/// FAST); on KITTI 06 frames 0–50 the per-frame errors stay within ±0.01 cm / 0.0002° for
/// FAST, GFTT, ORB and BRISK (APE: FAST 0.022 -> 0.021 m, ORB 0.036 -> 0.040 m).
pub const KLT_WINDOW_PX: i32 = 11;
/// A refinement that moves the point further than this (px) from the matched keypoint has
/// locked onto something else; the match is dropped.
pub const KLT_MAX_CORRECTION_PX: f64 = 2.0;

/// Lucas–Kanade stops after this many iterations or when a step is below KLT_CONVERGED_PX.
/// (10 iterations cut KLT's instructions by only 7 % and moved FAST's APE from 0.022 to
/// 0.024 m on KITTI 06: most points converge early, the rest need the iterations.)
pub const KLT_MAX_ITERATIONS: i32 = 20;
pub const KLT_CONVERGED_PX: f64 = 0.01;

/// Refines `guesses` (current image) of the points `reference_points` (reference image).
/// `None` where Lucas–Kanade failed or moved the point implausibly far.
pub fn refine_matches(
    reference: &GrayImage,
    current: &GrayImage,
    reference_points: &[Point2<f64>],
    guesses: &[Point2<f64>],
) -> Result<Vec<Option<Point2<f64>>>, VisionError> {
    if reference_points.is_empty() {
        return Ok(Vec::new());
    }
    let prev = gray_as_mat(reference)?;
    let next = gray_as_mat(current)?;
    let prev_pts: Vector<Point2f> = reference_points
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let mut next_pts: Vector<Point2f> = guesses
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let mut status = Vector::<u8>::new();
    let mut err = Vector::<f32>::new();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        KLT_MAX_ITERATIONS,
        KLT_CONVERGED_PX,
    )?;
    video::calc_optical_flow_pyr_lk(
        &prev,
        &next,
        &prev_pts,
        &mut next_pts,
        &mut status,
        &mut err,
        Size::new(KLT_WINDOW_PX, KLT_WINDOW_PX),
        0,
        criteria,
        video::OPTFLOW_USE_INITIAL_FLOW,
        1e-4,
    )?;
    Ok(guesses
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let ok = status.get(i).ok()? != 0;
            let p = next_pts.get(i).ok()?;
            let refined = Point2::new(f64::from(p.x), f64::from(p.y));
            (ok && refined.x.is_finite()
                && refined.y.is_finite()
                && (refined - g).norm() <= KLT_MAX_CORRECTION_PX)
                .then_some(refined)
        })
        .collect())
}
