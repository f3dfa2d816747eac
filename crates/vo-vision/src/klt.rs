//! Sub-pixel refinement of temporal correspondences with Lucas–Kanade (plain Rust).
//!
//! A descriptor match pairs two detections, each localised only as well as its detector does
//! (a pixel for FAST and GFTT, worse at coarse pyramid levels). Aligning the reference image's
//! patch about the reference feature with the current image, started at the matched keypoint,
//! finds where that same image point went, to a fraction of a pixel.
//!
//! This is OpenCV's `calcOpticalFlowPyrLK` at one pyramid level (translational LK with the
//! template's Scharr gradients, its stopping and oscillation rules), written for this use: the
//! gradients are computed only about the points, not over the whole reference image (OpenCV's
//! Scharr pass over a KITTI frame costs 0.5 ms per call), and the window's rows are interpolated
//! in fixed-width vectors. On the carried KITTI 06 frames (6341 GFTT corners started a pixel
//! off) it agrees with OpenCV to a median of 0.0001 px (99 %: 0.003 px) and took 1.6 µs a
//! point against OpenCV's 2.2 µs at one thread (`tests/klt_agreement.rs`).

use nalgebra::Point2;
use vo_dataset::GrayImage;

use crate::VisionError;

/// Lucas–Kanade window (px): large enough for texture, small enough to stay on one surface.
/// 11 instead of 15 halves KLT's cost; on KITTI 06 frames 0–50 the per-frame errors stay
/// within ±0.01 cm / 0.0002° for FAST, GFTT, ORB and BRISK (APE: FAST 0.022 -> 0.021 m, ORB
/// 0.036 -> 0.040 m).
pub const KLT_WINDOW_PX: i32 = 11;
/// A refinement that moves the point further than this (px) from the matched keypoint has
/// locked onto something else; the match is dropped.
pub const KLT_MAX_CORRECTION_PX: f64 = 2.0;

/// Lucas–Kanade stops after this many iterations or when a step is below KLT_CONVERGED_PX.
/// (10 iterations cut KLT's instructions by only 7 % and moved FAST's APE from 0.022 to
/// 0.024 m on KITTI 06: most points converge early, the rest need the iterations.)
pub const KLT_MAX_ITERATIONS: i32 = 20;
pub const KLT_CONVERGED_PX: f64 = 0.01;

/// A window whose gradient matrix has a smaller eigenvalue than this per pixel (grey levels²
/// per px²) has no texture to align: OpenCV's default `minEigThreshold` of 1e-4, which it
/// applies in fixed-point units 1024 times smaller.
pub const KLT_MIN_EIGENVALUE_PER_PIXEL: f32 = 1e-4 * 1024.0;

/// Consecutive steps that nearly cancel (their sum below this, px) mean the estimate swings
/// about the optimum; OpenCV then takes half the last step and stops.
const OSCILLATION_PX: f32 = 0.01;

const SIDE: usize = KLT_WINDOW_PX as usize;
const HALF: f32 = (KLT_WINDOW_PX / 2) as f32;
/// Window rows are padded to this many columns (zero gradients beyond SIDE): fixed-width rows
/// with one accumulator per column let the compiler use vector registers; a plain sum over the
/// window is a chain of dependent additions it may not reorder.
const LANES: usize = 16;
type Row = [f32; LANES];

/// The reference patch: intensities and Scharr gradients (grey levels per px) at the window's
/// pixels, and the inverse of the gradients' 2×2 matrix.
struct Template {
    values: [Row; SIDE],
    gx: [Row; SIDE],
    gy: [Row; SIDE],
    /// Inverse gradient matrix: [[a22, −a12], [−a12, a11]] / det.
    inverse: [f32; 3],
}

/// The sum of a row of per-column accumulators.
#[inline]
fn total(lanes: &Row) -> f32 {
    lanes.iter().sum()
}

/// Refines `guesses` (current image) of the points `reference_points` (reference image).
/// `None` where Lucas–Kanade failed (no texture, the window left the image) or moved the point
/// implausibly far.
pub fn refine_matches(
    reference: &GrayImage,
    current: &GrayImage,
    reference_points: &[Point2<f64>],
    guesses: &[Point2<f64>],
) -> Result<Vec<Option<Point2<f64>>>, VisionError> {
    if reference_points.len() != guesses.len() {
        return Err(VisionError::Input(format!(
            "KLT: {} reference points for {} guesses",
            reference_points.len(),
            guesses.len()
        )));
    }
    let sized = |i: &GrayImage| i.data.len() == i.width as usize * i.height as usize;
    if !sized(reference) || !sized(current) {
        return Err(VisionError::Input(
            "KLT: image data does not match its size".into(),
        ));
    }
    Ok(reference_points
        .iter()
        .zip(guesses)
        .map(|(p, g)| {
            let template = template(reference, p.x as f32, p.y as f32)?;
            let refined = track(&template, current, g.x as f32, g.y as f32)?;
            let refined = Point2::new(f64::from(refined.0), f64::from(refined.1));
            (refined.x.is_finite()
                && refined.y.is_finite()
                && (refined - g).norm() <= KLT_MAX_CORRECTION_PX)
                .then_some(refined)
        })
        .collect())
}

/// Bilinear weights of a fractional offset (fx, fy): top-left, top-right, bottom-left,
/// bottom-right.
fn bilinear_weights(fx: f32, fy: f32) -> [f32; 4] {
    [
        (1.0 - fx) * (1.0 - fy),
        fx * (1.0 - fy),
        (1.0 - fx) * fy,
        fx * fy,
    ]
}

/// The template about reference point (x, y); `None` near the border or without texture.
fn template(image: &GrayImage, x: f32, y: f32) -> Option<Template> {
    let (left, top) = (x - HALF, y - HALF);
    if !(left.is_finite() && top.is_finite()) {
        return None;
    }
    let (ix, iy) = (left.floor(), top.floor());
    // Scharr needs one pixel about the (SIDE + 1)² block the bilinear samples read.
    let (w, h) = (image.width as f32, image.height as f32);
    if ix < 1.0 || iy < 1.0 || ix + SIDE as f32 + 2.0 > w || iy + SIDE as f32 + 2.0 > h {
        return None;
    }
    let (ix, iy) = (ix as usize, iy as usize);
    let width = image.width as usize;
    // The block with its one-pixel border, as f32.
    const BORDERED: usize = SIDE + 3;
    let mut pixels = [[0f32; BORDERED]; BORDERED];
    for (r, row) in pixels.iter_mut().enumerate() {
        let src = &image.data[(iy - 1 + r) * width + ix - 1..][..BORDERED];
        for (v, &p) in row.iter_mut().zip(src) {
            *v = f32::from(p);
        }
    }
    // Values and Scharr gradients on the (SIDE + 1)² block, then sampled at the window's
    // positions. Scharr: (3, 10, 3) smoothing across, (−1, 0, 1) along; /32 for grey levels
    // per px.
    const BLOCK: usize = SIDE + 1;
    let mut values = [[0f32; BLOCK]; BLOCK];
    let mut gx = [[0f32; BLOCK]; BLOCK];
    let mut gy = [[0f32; BLOCK]; BLOCK];
    for r in 0..BLOCK {
        let (up, mid, down) = (&pixels[r], &pixels[r + 1], &pixels[r + 2]);
        for c in 0..BLOCK {
            values[r][c] = mid[c + 1];
            gx[r][c] = (3.0 * (up[c + 2] - up[c])
                + 10.0 * (mid[c + 2] - mid[c])
                + 3.0 * (down[c + 2] - down[c]))
                / 32.0;
            gy[r][c] = (3.0 * (down[c] - up[c])
                + 10.0 * (down[c + 1] - up[c + 1])
                + 3.0 * (down[c + 2] - up[c + 2]))
                / 32.0;
        }
    }
    let wts = bilinear_weights(left - ix as f32, top - iy as f32);
    let sample = |b: &[[f32; BLOCK]; BLOCK]| -> [Row; SIDE] {
        std::array::from_fn(|r| {
            std::array::from_fn(|c| {
                if c < SIDE {
                    wts[0] * b[r][c]
                        + wts[1] * b[r][c + 1]
                        + wts[2] * b[r + 1][c]
                        + wts[3] * b[r + 1][c + 1]
                } else {
                    0.0
                }
            })
        })
    };
    let (values, gx, gy) = (sample(&values), sample(&gx), sample(&gy));
    let (mut a11, mut a12, mut a22) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
    for r in 0..SIDE {
        for c in 0..LANES {
            a11[c] += gx[r][c] * gx[r][c];
            a12[c] += gx[r][c] * gy[r][c];
            a22[c] += gy[r][c] * gy[r][c];
        }
    }
    let (a11, a12, a22) = (total(&a11), total(&a12), total(&a22));
    let det = a11 * a22 - a12 * a12;
    let min_eigenvalue = (a11 + a22 - ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt()) / 2.0;
    let pixels = (SIDE * SIDE) as f32;
    // Written so that NaN fails too.
    let textured = min_eigenvalue / pixels >= KLT_MIN_EIGENVALUE_PER_PIXEL && det > f32::EPSILON;
    if !textured {
        return None;
    }
    Some(Template {
        values,
        gx,
        gy,
        inverse: [a22 / det, -a12 / det, a11 / det],
    })
}

/// Aligns the template with `image` from the guess (x, y); the aligned position, or `None`
/// when the window leaves the image.
fn track(t: &Template, image: &GrayImage, x: f32, y: f32) -> Option<(f32, f32)> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, the only feature `track_avx2` is compiled for.
        return unsafe { track_avx2(t, image, x, y) };
    }
    track_body(t, image, x, y)
}

/// [`track_body`] compiled for AVX2: the window's rows are two 8-lane registers instead of
/// four 4-lane ones. Lane-wise arithmetic in the same order (no FMA contraction), so the result
/// is bit-identical to the portable build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn track_avx2(t: &Template, image: &GrayImage, x: f32, y: f32) -> Option<(f32, f32)> {
    track_body(t, image, x, y)
}

#[inline(always)]
fn track_body(t: &Template, image: &GrayImage, x: f32, y: f32) -> Option<(f32, f32)> {
    let (mut left, mut top) = (x - HALF, y - HALF);
    let width = image.width as usize;
    let (w, h) = (image.width as f32, image.height as f32);
    let mut previous = (0f32, 0f32);
    let eps2 = (KLT_CONVERGED_PX * KLT_CONVERGED_PX) as f32;
    for iteration in 0..KLT_MAX_ITERATIONS {
        if !(left.is_finite() && top.is_finite()) {
            return None;
        }
        let (ix, iy) = (left.floor(), top.floor());
        if ix < 0.0 || iy < 0.0 || ix + SIDE as f32 + 1.0 > w || iy + SIDE as f32 + 1.0 > h {
            return None;
        }
        let (fx, fy) = (left - ix, top - iy);
        let (ix, iy) = (ix as usize, iy as usize);
        let (mut b1, mut b2) = ([0f32; LANES], [0f32; LANES]);
        // Bilinear interpolation done separably: along each image row once, then between
        // consecutive rows.
        let mut upper = interpolated_row(image, width, ix, iy, fx);
        for r in 0..SIDE {
            let lower = interpolated_row(image, width, ix, iy + r + 1, fx);
            for c in 0..LANES {
                let j = (1.0 - fy) * upper[c] + fy * lower[c];
                let diff = j - t.values[r][c];
                b1[c] += diff * t.gx[r][c];
                b2[c] += diff * t.gy[r][c];
            }
            upper = lower;
        }
        let (b1, b2) = (total(&b1), total(&b2));
        let step = (
            -(t.inverse[0] * b1 + t.inverse[1] * b2),
            -(t.inverse[1] * b1 + t.inverse[2] * b2),
        );
        left += step.0;
        top += step.1;
        if step.0 * step.0 + step.1 * step.1 <= eps2 {
            break;
        }
        if iteration > 0
            && (step.0 + previous.0).abs() < OSCILLATION_PX
            && (step.1 + previous.1).abs() < OSCILLATION_PX
        {
            left -= step.0 * 0.5;
            top -= step.1 * 0.5;
            break;
        }
        previous = step;
    }
    Some((left + HALF, top + HALF))
}

/// Row `y` of `image` interpolated at columns x + fx, x + 1 + fx, … (LANES of them; the window
/// needs the first SIDE, the caller checked that they and their right neighbours are inside
/// the image). Columns beyond are whatever the image holds there (the template's zero
/// gradients ignore them), or 0 past the end of the image.
#[inline(always)]
fn interpolated_row(image: &GrayImage, width: usize, x: usize, y: usize, fx: f32) -> Row {
    let start = y * width + x;
    let mut padded = [0u8; LANES + 1];
    let pixels: &[u8] = match image.data.get(start..start + LANES + 1) {
        Some(pixels) => pixels,
        None => {
            let available = &image.data[start..];
            let n = available.len().min(LANES + 1);
            padded[..n].copy_from_slice(&available[..n]);
            &padded
        }
    };
    let (here, next) = (&pixels[..LANES], &pixels[1..LANES + 1]);
    std::array::from_fn(|c| (1.0 - fx) * f32::from(here[c]) + fx * f32::from(next[c]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth texture and the same texture moved by (dx, dy), sampled analytically.
    fn shifted_pair(dx: f32, dy: f32) -> (GrayImage, GrayImage) {
        let (w, h) = (160u32, 90u32);
        let f = |x: f32, y: f32| {
            128.0 + 60.0 * (0.21 * x).sin() * (0.17 * y).cos() + 30.0 * (0.13 * x + 0.29 * y).sin()
        };
        let mut a = GrayImage::filled(w, h, 0);
        let mut b = GrayImage::filled(w, h, 0);
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                a.data[i] = f(x as f32, y as f32).round() as u8;
                b.data[i] = f(x as f32 - dx, y as f32 - dy).round() as u8;
            }
        }
        (a, b)
    }

    #[test]
    fn recovers_a_subpixel_motion_from_a_pixel_off_guess() {
        let (a, b) = shifted_pair(3.3, -1.6);
        let points: Vec<Point2<f64>> = [(40.0, 30.0), (80.0, 45.0), (120.0, 60.0)]
            .iter()
            .map(|&(x, y)| Point2::new(x, y))
            .collect();
        let guesses: Vec<Point2<f64>> = points
            .iter()
            .map(|p| Point2::new(p.x + 4.0, p.y - 1.0))
            .collect();
        let refined = refine_matches(&a, &b, &points, &guesses).unwrap();
        for (p, r) in points.iter().zip(&refined) {
            let r = r.expect("tracked");
            assert!(
                (r.x - p.x - 3.3).abs() < 0.05 && (r.y - p.y + 1.6).abs() < 0.05,
                "{p} -> {r}"
            );
        }
    }

    #[test]
    fn flat_patches_borders_and_far_corrections_are_refused() {
        let flat = GrayImage::filled(100, 60, 90);
        let p = [Point2::new(50.0, 30.0)];
        assert_eq!(refine_matches(&flat, &flat, &p, &p).unwrap(), vec![None]);
        let (a, b) = shifted_pair(0.0, 0.0);
        // Windows (with the gradient's border) leaving the image, and non-finite input.
        let edge = [
            Point2::new(3.0, 30.0),
            Point2::new(80.0, 88.0),
            Point2::new(f64::NAN, 5.0),
        ];
        assert_eq!(
            refine_matches(&a, &b, &edge, &edge).unwrap(),
            vec![None, None, None]
        );
        // The texture moved 3 px but the guess says 0: KLT finds it, beyond the allowed
        // correction from the matched keypoint.
        let (a, b) = shifted_pair(3.0, 0.0);
        let p = [Point2::new(80.0, 45.0)];
        let moved = refine_matches(&a, &b, &p, &[Point2::new(82.0, 45.0)]).unwrap();
        assert!(moved[0].is_some());
        let far = refine_matches(&a, &b, &p, &[Point2::new(79.0, 45.0)]).unwrap();
        assert_eq!(far, vec![None]);
        assert!(refine_matches(&a, &b, &p, &[]).is_err());
    }
}
