//! Sub-pixel refinement of temporal correspondences with Lucas–Kanade (plain Rust).
//!
//! A descriptor match pairs two detections, each localised only as well as its detector does
//! (a pixel for FAST and GFTT, worse at coarse pyramid levels). Aligning the reference image's
//! patch about the reference feature with the current image, started at the matched keypoint,
//! finds where that same image point went, to a fraction of a pixel.
//!
//! This is OpenCV's `calcOpticalFlowPyrLK` at one pyramid level (translational LK with the
//! template's Scharr gradients, its stopping and oscillation rules, and its fixed-point
//! arithmetic: i16 intensities and gradients, 14-bit bilinear weights, integer sums), written
//! for this use: the gradients are computed only about the points, not over the whole reference
//! image as OpenCV's Scharr pass does, and with AVX2 (detected at run time; a portable build
//! gives the same integers) a window row is one register of 16 i16 lanes. It agrees with
//! OpenCV exactly on the carried KITTI 06 frames (`tests/it/klt_agreement.rs`); its agreement and
//! speed against OpenCV and the f32 version it replaced are in docs/performance.md.

use nalgebra::Point2;
use vo_dataset::GrayImage;

use vo_config::KltRefinementParams;

use crate::VisionError;

/// Lucas–Kanade window (px): large enough for texture, small enough to stay on one surface;
/// 11 rather than 15 costs about half as much for the same accuracy (docs/performance.md).
///
/// A compile-time constant, not a configuration key: it sizes the template's arrays
/// (`[Row; SIDE]`), and each window row is one AVX2 register of `LANES` (16) i16 lanes in the
/// `LANE_COLUMN` interleaving, with ROW_BYTES read per row. Another width needs another lane
/// layout (more than 16 columns do not fit a register), so a run-time window would mean
/// either a kernel instantiated per allowed width or loops that give up the register layout,
/// and agreement with OpenCV retested for each.
pub const KLT_WINDOW_PX: i32 = 11;
/// The default of the odometry's `klt.max_correction_px`: a refinement that moves the point
/// further than this (px) from the matched keypoint has locked onto something else; the match
/// is dropped.
pub const KLT_MAX_CORRECTION_PX: f64 = vo_config::DEFAULT_KLT_MAX_CORRECTION_PX;

/// The default of the odometry's `klt.max_iterations`: Lucas–Kanade stops after this many
/// iterations or when a step is below `klt.converged_px` ([`KLT_CONVERGED_PX`]). Most points
/// converge early and the rest need the iterations, so a lower cap saves little and costs
/// accuracy (docs/performance.md).
pub const KLT_MAX_ITERATIONS: i32 = vo_config::DEFAULT_KLT_MAX_ITERATIONS as i32;
/// The default of the odometry's `klt.converged_px`: a step below this (px) ends the
/// iterations.
pub const KLT_CONVERGED_PX: f64 = vo_config::DEFAULT_KLT_CONVERGED_PX;

/// A window whose gradient matrix has a smaller eigenvalue than this per pixel (grey levels²
/// per px²) has no texture to align: OpenCV's default `minEigThreshold` of 1e-4, which it
/// applies in fixed-point units 1024 times smaller.
pub const KLT_MIN_EIGENVALUE_PER_PIXEL: f32 = 1e-4 * 1024.0;

/// Consecutive steps that nearly cancel (their sum below this, px) mean the estimate swings
/// about the optimum; OpenCV then takes half the last step and stops.
const OSCILLATION_PX: f32 = 0.01;

const SIDE: usize = KLT_WINDOW_PX as usize;
const HALF: f32 = (KLT_WINDOW_PX / 2) as f32;

// OpenCV's fixed-point scheme (`LKTrackerInvoker` in modules/video/src/lkpyramid.cpp), so that
// the arithmetic is exact integer arithmetic up to the 2×2 solve: intensities are scaled by
// 2^5 and stored as i16, Scharr derivatives are the raw filter responses (32 × grey levels per
// px) as i16, and bilinear weights are 14-bit integers.
/// Bilinear weights sum to 2^WEIGHT_BITS (OpenCV's `W_BITS`).
const WEIGHT_BITS: i32 = 14;
/// Interpolated intensities keep 5 fractional bits: shifted right by WEIGHT_BITS − 5.
const VALUE_SHIFT: i32 = WEIGHT_BITS - 5;
/// Products of two of the above (32 × 32 times OpenCV's units) to grey levels² / 1024, the
/// units OpenCV compares `minEigThreshold` and `FLT_EPSILON` in (OpenCV's `FLT_SCALE`).
const PRODUCT_SCALE: f32 = 1.0 / (1u32 << 20) as f32;
/// KLT_MIN_EIGENVALUE_PER_PIXEL in PRODUCT_SCALE units.
const MIN_EIGENVALUE_PER_PIXEL_FIXED: f32 = KLT_MIN_EIGENVALUE_PER_PIXEL / 1024.0;

/// The window's rows are held in 16 lanes of i16 (one AVX2 register), 11 of them used.
const LANES: usize = 16;
/// A window row, aligned for whole-register loads.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct Row([i16; LANES]);
/// The image column (within the window) each lane holds. The AVX2 kernels interpolate the
/// even and the odd columns of a row in 32-bit lanes (16 zero-extended bytes from a column
/// are 8 pairs (p[c], p[c + 1]) for `_mm256_madd_epi16`, so no shuffles) and pack both to
/// 16-bit with `_mm256_packs_epi32`, which interleaves 128-bit halves: lanes 0–3 hold columns
/// 0, 2, 4, 6, lanes 4–7 columns 1, 3, 5, 7, and so on. The template is stored in that order
/// so the kernel never shuffles it back. Lanes of columns SIDE and beyond are padding with zero
/// gradients.
const LANE_COLUMN: [usize; LANES] = [0, 2, 4, 6, 1, 3, 5, 7, 8, 10, 12, 14, 9, 11, 13, 15];

/// The reference patch in OpenCV's fixed-point units, lanes in LANE_COLUMN order: intensities
/// × 32 and raw Scharr gradients at the window's pixels (zero in the padding lanes), and the
/// gradients' 2×2 matrix in PRODUCT_SCALE units.
struct Template {
    values: [Row; SIDE],
    gx: [Row; SIDE],
    gy: [Row; SIDE],
    a11: f32,
    a12: f32,
    a22: f32,
    /// 1 / det of [[a11, a12], [a12, a22]].
    inverse_det: f32,
}

impl Template {
    /// All zeros, as `fill_template` needs its padding lanes.
    fn zeroed() -> Template {
        Template {
            values: [Row([0; LANES]); SIDE],
            gx: [Row([0; LANES]); SIDE],
            gy: [Row([0; LANES]); SIDE],
            a11: 0.0,
            a12: 0.0,
            a22: 0.0,
            inverse_det: 0.0,
        }
    }
}

/// Which implementation of the inner loops runs (the results are identical).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kernel {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl Kernel {
    /// The kernel of the process's level ([`crate::simd::active`]).
    fn detect() -> Kernel {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::active() >= crate::simd::Level::Avx2 {
            return Kernel::Avx2;
        }
        Kernel::Portable
    }
}

/// The iteration bounds of `KltRefinementParams` in the kernels' units.
#[derive(Clone, Copy, Debug)]
struct Limits {
    max_correction_px: f64,
    max_iterations: i32,
    /// The convergence step, squared (px²).
    converged2: f32,
}

impl Limits {
    fn of(params: &KltRefinementParams) -> Self {
        Self {
            max_correction_px: params.max_correction_px,
            max_iterations: i32::try_from(params.max_iterations).unwrap_or(i32::MAX),
            converged2: (params.converged_px * params.converged_px) as f32,
        }
    }
}

/// Refines `guesses` (current image) of the points `reference_points` (reference image).
/// `None` where Lucas–Kanade failed (no texture, the window left the image) or moved the point
/// further than `params.max_correction_px`.
pub fn refine_matches(
    reference: &GrayImage,
    current: &GrayImage,
    reference_points: &[Point2<f64>],
    guesses: &[Point2<f64>],
    params: &KltRefinementParams,
) -> Result<Vec<Option<Point2<f64>>>, VisionError> {
    refine_matches_with(
        Kernel::detect(),
        reference,
        current,
        reference_points,
        guesses,
        Limits::of(params),
    )
}

fn refine_matches_with(
    kernel: Kernel,
    reference: &GrayImage,
    current: &GrayImage,
    reference_points: &[Point2<f64>],
    guesses: &[Point2<f64>],
    limits: Limits,
) -> Result<Vec<Option<Point2<f64>>>, VisionError> {
    if reference_points.len() != guesses.len() {
        return Err(VisionError::KltPoints {
            points: reference_points.len(),
            guesses: guesses.len(),
        });
    }
    let sized = |i: &GrayImage| i.data.len() == i.width as usize * i.height as usize;
    if !sized(reference) || !sized(current) {
        return Err(VisionError::KltImageData);
    }
    let mut refined = Vec::with_capacity(guesses.len());
    match kernel {
        Kernel::Portable => refine_all::<false>(
            reference,
            current,
            reference_points,
            guesses,
            limits,
            &mut refined,
        ),
        // SAFETY: Kernel::Avx2 is only chosen (Kernel::detect through the process's probe,
        // and tests that check the same) when the CPU has AVX2, the only feature
        // `refine_all_avx2` is compiled for.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => unsafe {
            refine_all_avx2(
                reference,
                current,
                reference_points,
                guesses,
                limits,
                &mut refined,
            )
        },
    }
    Ok(refined)
}

/// [`refine_all`] compiled for AVX2, with its inner loops in AVX2 intrinsics.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn refine_all_avx2(
    reference: &GrayImage,
    current: &GrayImage,
    reference_points: &[Point2<f64>],
    guesses: &[Point2<f64>],
    limits: Limits,
    refined: &mut Vec<Option<Point2<f64>>>,
) {
    refine_all::<true>(
        reference,
        current,
        reference_points,
        guesses,
        limits,
        refined,
    )
}

/// The per-point loop; `AVX2` selects the kernel and may only be true when the CPU has AVX2.
#[inline(always)]
fn refine_all<const AVX2: bool>(
    reference: &GrayImage,
    current: &GrayImage,
    reference_points: &[Point2<f64>],
    guesses: &[Point2<f64>],
    limits: Limits,
    refined: &mut Vec<Option<Point2<f64>>>,
) {
    // One template for all points, overwritten in place: a Template is 1 KB, which returning
    // by value would copy per point.
    let mut template = Template::zeroed();
    refined.extend(reference_points.iter().zip(guesses).map(|(p, g)| {
        if !fill_template::<AVX2>(&mut template, reference, p.x as f32, p.y as f32) {
            return None;
        }
        let (x, y) = track::<AVX2>(&template, current, g.x as f32, g.y as f32, &limits)?;
        let refined = Point2::new(f64::from(x), f64::from(y));
        (refined.x.is_finite()
            && refined.y.is_finite()
            && (refined - g).norm() <= limits.max_correction_px)
            .then_some(refined)
    }));
}

/// OpenCV's 14-bit bilinear weights of a fractional offset (fx, fy): top-left, top-right,
/// bottom-left, bottom-right, rounded to nearest (even, as `cvRound`), summing to exactly
/// 2^WEIGHT_BITS.
#[inline(always)]
fn fixed_weights(fx: f32, fy: f32) -> [i32; 4] {
    let one = (1 << WEIGHT_BITS) as f32;
    let w00 = ((1.0 - fx) * (1.0 - fy) * one).round_ties_even() as i32;
    let w01 = (fx * (1.0 - fy) * one).round_ties_even() as i32;
    let w10 = ((1.0 - fx) * fy * one).round_ties_even() as i32;
    [w00, w01, w10, (1 << WEIGHT_BITS) - w00 - w01 - w10]
}

/// Bilinear interpolation of four neighbours with fixed-point weights, rounded and shifted
/// right by `shift` (OpenCV's `CV_DESCALE`).
#[inline(always)]
fn interpolate(
    w: &[i32; 4],
    top_left: i32,
    top_right: i32,
    bottom_left: i32,
    bottom_right: i32,
    shift: i32,
) -> i32 {
    (top_left * w[0]
        + top_right * w[1]
        + bottom_left * w[2]
        + bottom_right * w[3]
        + (1 << (shift - 1)))
        >> shift
}

/// Rows of the reference image a template reads: the window's SIDE + 1 rows and one above and
/// one below them (Scharr's support).
const TEMPLATE_ROWS: usize = SIDE + 3;
/// Bytes a template reads from each, from the column left of the window: the AVX2 kernel loads
/// 16 bytes at each of 4 successive columns.
const TEMPLATE_ROW_BYTES: usize = LANES + 3;

/// Makes `t` the template about reference point (x, y); false (and `t` unspecified) near the
/// border or without texture. `AVX2` may only be true when the CPU has AVX2. The lanes beyond
/// the window's columns must be zero in `t` and stay so.
///
/// Bilinear interpolation and Scharr's filter are both linear with integer coefficients, so
/// OpenCV's interpolated Scharr response, Σ w · Scharr(I), equals Scharr of the unrounded
/// interpolated image Σ w · I: the window is interpolated once (on its 13 × 13 pixels with
/// Scharr's border), not once for the values and twice more for the gradients; the results are
/// the same integers.
#[inline(always)]
fn fill_template<const AVX2: bool>(t: &mut Template, image: &GrayImage, x: f32, y: f32) -> bool {
    let (left, top) = (x - HALF, y - HALF);
    if !(left.is_finite() && top.is_finite()) {
        return false;
    }
    let (ix, iy) = (left.floor(), top.floor());
    // Scharr needs one pixel about the (SIDE + 1)² block the bilinear samples read.
    let (w, h) = (image.width as f32, image.height as f32);
    if ix < 1.0 || iy < 1.0 || ix + SIDE as f32 + 2.0 > w || iy + SIDE as f32 + 2.0 > h {
        return false;
    }
    let weights = fixed_weights(left - ix, top - iy);
    // Through i32 (in range: the bounds are checked): f32 → usize is a longer saturating
    // sequence on x86.
    let (ix, iy) = (ix as i32 as usize, iy as i32 as usize);
    let width = image.width as usize;
    let start = (iy - 1) * width + ix - 1;
    let padded: [u8; TEMPLATE_ROWS * TEMPLATE_ROW_BYTES];
    let (rows, stride) =
        if start + (TEMPLATE_ROWS - 1) * width + TEMPLATE_ROW_BYTES <= image.data.len() {
            (&image.data[start..], width)
        } else {
            padded = padded_patch::<TEMPLATE_ROW_BYTES, { TEMPLATE_ROWS * TEMPLATE_ROW_BYTES }>(
                &image.data,
                start,
                width,
            );
            (&padded[..], TEMPLATE_ROW_BYTES)
        };
    let sums = if AVX2 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: AVX2 is only true when the CPU has AVX2 (refine_all's contract); `rows`
        // holds TEMPLATE_ROW_BYTES from each of TEMPLATE_ROWS rows at `stride` (checked above).
        unsafe {
            template_avx2(t, rows, stride, &weights)
        }
        #[cfg(not(target_arch = "x86_64"))]
        template_portable(t, rows, stride, &weights)
    } else {
        template_portable(t, rows, stride, &weights)
    };
    let [a11, a12, a22] = sums.map(|s| s as f32 * PRODUCT_SCALE);
    let det = a11 * a22 - a12 * a12;
    let min_eigenvalue = (a22 + a11 - ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt())
        / (2 * SIDE * SIDE) as f32;
    // Written so that NaN fails too.
    let textured = min_eigenvalue >= MIN_EIGENVALUE_PER_PIXEL_FIXED && det >= f32::EPSILON;
    if !textured {
        return false;
    }
    t.a11 = a11;
    t.a12 = a12;
    t.a22 = a22;
    t.inverse_det = 1.0 / det;
    true
}

/// N / `BYTES` rows of `BYTES` bytes of `data` from `start`, `width` apart, copied and
/// zero-padded where they run past the end of `data`.
#[inline]
fn padded_patch<const BYTES: usize, const N: usize>(
    data: &[u8],
    start: usize,
    width: usize,
) -> [u8; N] {
    let mut patch = [0u8; N];
    for (r, row) in patch.chunks_exact_mut(BYTES).enumerate() {
        let available = data.get(start + r * width..).unwrap_or(&[]);
        let n = available.len().min(BYTES);
        row[..n].copy_from_slice(&available[..n]);
    }
    patch
}

/// Fills the template's values and gradients from `rows` (TEMPLATE_ROWS rows `stride` apart,
/// from the pixel above and left of the window's top-left one); the sums Σ gx², Σ gx·gy, Σ gy².
fn template_portable(t: &mut Template, rows: &[u8], stride: usize, weights: &[i32; 4]) -> [i64; 3] {
    // The interpolated image, unrounded (2^WEIGHT_BITS × grey levels), on the window and a
    // one-pixel border: v[r + 1][c + 1] is window pixel (r, c).
    const GRID: usize = SIDE + 2;
    let mut v = [[0i32; GRID]; GRID];
    for (r, row) in v.iter_mut().enumerate() {
        let (upper, lower) = (&rows[r * stride..], &rows[(r + 1) * stride..]);
        for (c, value) in row.iter_mut().enumerate() {
            *value = i32::from(upper[c]) * weights[0]
                + i32::from(upper[c + 1]) * weights[1]
                + i32::from(lower[c]) * weights[2]
                + i32::from(lower[c + 1]) * weights[3];
        }
    }
    let descale = |value: i32, shift: i32| (value + (1 << (shift - 1))) >> shift;
    let (mut a11, mut a12, mut a22) = (0i64, 0i64, 0i64);
    for r in 0..SIDE {
        for (lane, &c) in LANE_COLUMN.iter().enumerate() {
            if c >= SIDE {
                continue;
            }
            let at = |dr: usize, dc: usize| v[r + dr][c + dc];
            // Raw Scharr responses, as OpenCV's `calcScharrDeriv`: (3, 10, 3) smoothing across,
            // (−1, 0, 1) along.
            let sx = 3 * (at(0, 2) + at(2, 2)) + 10 * at(1, 2)
                - 3 * (at(0, 0) + at(2, 0))
                - 10 * at(1, 0);
            let sy = 3 * (at(2, 0) - at(0, 0) + at(2, 2) - at(0, 2)) + 10 * (at(2, 1) - at(0, 1));
            let (dx, dy) = (descale(sx, WEIGHT_BITS), descale(sy, WEIGHT_BITS));
            // In range of i16: 255 × 32 and 16 × 255 at most.
            t.values[r].0[lane] = descale(at(1, 1), VALUE_SHIFT) as i16;
            t.gx[r].0[lane] = dx as i16;
            t.gy[r].0[lane] = dy as i16;
            a11 += i64::from(dx * dx);
            a12 += i64::from(dx * dy);
            a22 += i64::from(dy * dy);
        }
    }
    [a11, a12, a22]
}

/// A lane mask of the window's columns (all ones where LANE_COLUMN < SIDE).
const VALID_LANES: Row = {
    let mut mask = [0i16; LANES];
    let mut lane = 0;
    while lane < LANES {
        if LANE_COLUMN[lane] < SIDE {
            mask[lane] = -1;
        }
        lane += 1;
    }
    Row(mask)
};

/// [`template_portable`] in AVX2 (identical integers).
///
/// # Safety
/// The CPU must have AVX2, and `rows` must hold TEMPLATE_ROW_BYTES bytes at r · `stride` for r
/// in 0..TEMPLATE_ROWS.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn template_avx2(
    t: &mut Template,
    rows: &[u8],
    stride: usize,
    weights: &[i32; 4],
) -> [i64; 3] {
    use std::arch::x86_64::*;
    debug_assert!(rows.len() >= (TEMPLATE_ROWS - 1) * stride + TEMPLATE_ROW_BYTES);
    let pair = |a: i32, b: i32| (b << 16) | (a & 0xffff);
    let top_weights = _mm256_set1_epi32(pair(weights[0], weights[1]));
    let bottom_weights = _mm256_set1_epi32(pair(weights[2], weights[3]));
    // Image row r's pixel pairs from the column left of the window, and from 1, 2 and 3
    // columns further: interpolated, the image at columns 2k − 1, 2k, 2k + 1 and 2k + 2.
    let pairs_of_row = |r: usize| -> [__m256i; 4] {
        // SAFETY: row r < TEMPLATE_ROWS has TEMPLATE_ROW_BYTES = 3 + 16 bytes (the caller's
        // contract); AVX2 is enabled here.
        let at = |offset: usize| unsafe { zero_extended(rows.as_ptr().add(r * stride + offset)) };
        [at(0), at(1), at(2), at(3)]
    };
    // A row of the unrounded interpolated image from two image rows' pixel pairs, as what
    // Scharr needs of it, for the even and the odd columns (in 32-bit lanes): the difference
    // of the right and left neighbours, their sum, and the centre.
    let scharr_inputs = |upper: &[__m256i; 4], lower: &[__m256i; 4]| {
        let v: [__m256i; 4] = [0, 1, 2, 3]
            .map(|o| interpolate_unrounded(upper[o], lower[o], top_weights, bottom_weights));
        let inputs = |left: __m256i, centre: __m256i, right: __m256i| {
            [
                _mm256_sub_epi32(right, left),
                _mm256_add_epi32(right, left),
                centre,
            ]
        };
        [inputs(v[0], v[1], v[2]), inputs(v[1], v[2], v[3])]
    };
    const DIFFERENCE: usize = 0;
    const SUM: usize = 1;
    const CENTRE: usize = 2;
    let times = |x: __m256i, k: i32| _mm256_mullo_epi32(x, _mm256_set1_epi32(k));
    let value_rounding = _mm256_set1_epi32(1 << (VALUE_SHIFT - 1));
    let gradient_rounding = _mm256_set1_epi32(1 << (WEIGHT_BITS - 1));
    let valid = load_row(&VALID_LANES);
    let (mut a11, mut a12, mut a22) = (
        _mm256_setzero_si256(),
        _mm256_setzero_si256(),
        _mm256_setzero_si256(),
    );
    let (mut upper, mut lower) = (pairs_of_row(0), pairs_of_row(1));
    let above_first = scharr_inputs(&upper, &lower);
    upper = lower;
    lower = pairs_of_row(2);
    let (mut above, mut here) = (above_first, scharr_inputs(&upper, &lower));
    for r in 0..SIDE {
        upper = lower;
        lower = pairs_of_row(r + 3);
        let below = scharr_inputs(&upper, &lower);
        // Raw Scharr responses, as OpenCV's `calcScharrDeriv`: (3, 10, 3) smoothing across,
        // (−1, 0, 1) along.
        let half = |h: usize| {
            let (a, m, b) = (&above[h], &here[h], &below[h]);
            let value =
                _mm256_srai_epi32::<VALUE_SHIFT>(_mm256_add_epi32(m[CENTRE], value_rounding));
            let sx = _mm256_add_epi32(
                times(_mm256_add_epi32(a[DIFFERENCE], b[DIFFERENCE]), 3),
                times(m[DIFFERENCE], 10),
            );
            let sy = _mm256_add_epi32(
                times(_mm256_sub_epi32(b[SUM], a[SUM]), 3),
                times(_mm256_sub_epi32(b[CENTRE], a[CENTRE]), 10),
            );
            let descale = |s: __m256i| {
                _mm256_srai_epi32::<WEIGHT_BITS>(_mm256_add_epi32(s, gradient_rounding))
            };
            (value, descale(sx), descale(sy))
        };
        let (lo, hi) = (half(0), half(1));
        // Values ≤ 255 × 32 and gradients ≤ 16 × 255: packing to i16 never saturates. Lanes
        // come out in LANE_COLUMN order; the padding lanes are cleared.
        let values = _mm256_and_si256(_mm256_packs_epi32(lo.0, hi.0), valid);
        let gx = _mm256_and_si256(_mm256_packs_epi32(lo.1, hi.1), valid);
        let gy = _mm256_and_si256(_mm256_packs_epi32(lo.2, hi.2), valid);
        store_row(&mut t.values[r], values);
        store_row(&mut t.gx[r], gx);
        store_row(&mut t.gy[r], gy);
        // Two products of at most 4080² per lane and row: no overflow in SIDE rows.
        a11 = _mm256_add_epi32(a11, _mm256_madd_epi16(gx, gx));
        a12 = _mm256_add_epi32(a12, _mm256_madd_epi16(gx, gy));
        a22 = _mm256_add_epi32(a22, _mm256_madd_epi16(gy, gy));
        above = here;
        here = below;
    }
    [lane_sum(a11), lane_sum(a12), lane_sum(a22)]
}

/// Eight unrounded interpolated values (2^WEIGHT_BITS × grey levels, in 32-bit lanes) from
/// the pixel pairs of two rows.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn interpolate_unrounded(
    upper: std::arch::x86_64::__m256i,
    lower: std::arch::x86_64::__m256i,
    top_weights: std::arch::x86_64::__m256i,
    bottom_weights: std::arch::x86_64::__m256i,
) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    _mm256_add_epi32(
        _mm256_madd_epi16(upper, top_weights),
        _mm256_madd_epi16(lower, bottom_weights),
    )
}

/// Stores a register into a template row.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn store_row(row: &mut Row, v: std::arch::x86_64::__m256i) {
    use std::arch::x86_64::*;
    // A Row is 16 i16, 32 bytes aligned to 32: one aligned store writes exactly it.
    _mm256_store_si256(row.0.as_mut_ptr() as *mut __m256i, v);
}

/// Aligns the template with `image` from the guess (x, y); the aligned position, or `None`
/// when the window leaves the image; at most `limits.max_iterations` steps. `AVX2` may only be
/// true when the CPU has AVX2.
#[inline(always)]
fn track<const AVX2: bool>(
    t: &Template,
    image: &GrayImage,
    x: f32,
    y: f32,
    limits: &Limits,
) -> Option<(f32, f32)> {
    let (mut left, mut top) = (x - HALF, y - HALF);
    let mut result = (x, y);
    let width = image.width as usize;
    let (w, h) = (image.width as f32, image.height as f32);
    let mut previous = (0f32, 0f32);
    let eps2 = limits.converged2;
    for iteration in 0..limits.max_iterations {
        if !(left.is_finite() && top.is_finite()) {
            return None;
        }
        let (ix, iy) = (left.floor(), top.floor());
        if ix < 0.0 || iy < 0.0 || ix + SIDE as f32 + 1.0 > w || iy + SIDE as f32 + 1.0 > h {
            return None;
        }
        let weights = fixed_weights(left - ix, top - iy);
        // Through i32 (in range: the bounds are checked), as in fill_template.
        let (ix, iy) = (ix as i32 as usize, iy as i32 as usize);
        // The kernels read ROW_BYTES from each of the window's SIDE + 1 rows; past the image's
        // last byte they read a zero-padded copy instead.
        let start = iy * width + ix;
        let padded: [u8; PATCH_BYTES];
        let (rows, stride) = if start + SIDE * width + ROW_BYTES <= image.data.len() {
            (&image.data[start..], width)
        } else {
            padded = padded_patch::<ROW_BYTES, PATCH_BYTES>(&image.data, start, width);
            (&padded[..], ROW_BYTES)
        };
        let (b1, b2) = if AVX2 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: AVX2 is only true when the CPU has AVX2 (refine_all's contract); `rows`
            // holds ROW_BYTES from each of the SIDE + 1 rows at `stride` (checked above).
            unsafe {
                mismatch_avx2(t, rows, stride, &weights)
            }
            #[cfg(not(target_arch = "x86_64"))]
            mismatch_portable(t, rows, stride, &weights)
        } else {
            mismatch_portable(t, rows, stride, &weights)
        };
        let (b1, b2) = (b1 as f32 * PRODUCT_SCALE, b2 as f32 * PRODUCT_SCALE);
        // OpenCV's expression of −A⁻¹ b.
        let step = (
            (t.a12 * b2 - t.a22 * b1) * t.inverse_det,
            (t.a12 * b1 - t.a11 * b2) * t.inverse_det,
        );
        left += step.0;
        top += step.1;
        result = (left + HALF, top + HALF);
        if step.0 * step.0 + step.1 * step.1 <= eps2 {
            break;
        }
        if iteration > 0
            && (step.0 + previous.0).abs() < OSCILLATION_PX
            && (step.1 + previous.1).abs() < OSCILLATION_PX
        {
            result.0 -= step.0 * 0.5;
            result.1 -= step.1 * 0.5;
            break;
        }
        previous = step;
    }
    Some(result)
}

/// Bytes the kernels read from each image row: the window's SIDE + 1 columns, rounded up to
/// what the AVX2 kernel loads (16 columns and their right neighbours).
const ROW_BYTES: usize = LANES + 1;
const PATCH_BYTES: usize = (SIDE + 1) * ROW_BYTES;

/// The mismatch vector Σ (J − I)·∇I over the window (raw integers, times PRODUCT_SCALE in
/// OpenCV's units), J interpolated from `rows` (the window's top-left pixel first, rows
/// `stride` apart) with `weights`.
fn mismatch_portable(t: &Template, rows: &[u8], stride: usize, weights: &[i32; 4]) -> (i64, i64) {
    let (mut b1, mut b2) = (0i64, 0i64);
    for r in 0..SIDE {
        let (upper, lower) = (&rows[r * stride..], &rows[(r + 1) * stride..]);
        for (lane, &c) in LANE_COLUMN.iter().enumerate() {
            if c >= SIDE {
                continue;
            }
            let j = interpolate(
                weights,
                i32::from(upper[c]),
                i32::from(upper[c + 1]),
                i32::from(lower[c]),
                i32::from(lower[c + 1]),
                VALUE_SHIFT,
            );
            let diff = j - i32::from(t.values[r].0[lane]);
            b1 += i64::from(diff * i32::from(t.gx[r].0[lane]));
            b2 += i64::from(diff * i32::from(t.gy[r].0[lane]));
        }
    }
    (b1, b2)
}

/// [`mismatch_portable`] in AVX2 (identical integers): a window row's even and odd columns are
/// two `_mm256_madd_epi16` each (upper and lower image row), and the differences
/// multiply-accumulate against the gradients with `_mm256_madd_epi16` too.
///
/// # Safety
/// The CPU must have AVX2, and `rows` must hold ROW_BYTES bytes at r · `stride` for r in
/// 0..=SIDE.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn mismatch_avx2(
    t: &Template,
    rows: &[u8],
    stride: usize,
    weights: &[i32; 4],
) -> (i64, i64) {
    use std::arch::x86_64::*;
    debug_assert!(rows.len() >= SIDE * stride + ROW_BYTES);
    // Weight pairs (top-left, top-right) and (bottom-left, bottom-right) in each 32-bit lane,
    // matching pixel pairs (p[c], p[c + 1]); each weight, in −1..=2^14, fits i16.
    let pair = |a: i32, b: i32| (b << 16) | (a & 0xffff);
    let top_weights = _mm256_set1_epi32(pair(weights[0], weights[1]));
    let bottom_weights = _mm256_set1_epi32(pair(weights[2], weights[3]));
    let rounding = _mm256_set1_epi32(1 << (VALUE_SHIFT - 1));
    let (mut b1, mut b2) = (_mm256_setzero_si256(), _mm256_setzero_si256());
    // SAFETY (all `pixel_pairs` calls): rows 0..=SIDE at `stride` have ROW_BYTES bytes each
    // (the caller's contract).
    let mut upper = pixel_pairs(rows.as_ptr());
    for r in 0..SIDE {
        let lower = pixel_pairs(rows.as_ptr().add((r + 1) * stride));
        // Interpolated values ≤ 255 × 32: packing to i16 never saturates. Lanes come out in
        // LANE_COLUMN order.
        let j = _mm256_packs_epi32(
            interpolate_half(upper.0, lower.0, top_weights, bottom_weights, rounding),
            interpolate_half(upper.1, lower.1, top_weights, bottom_weights, rounding),
        );
        let diff = _mm256_sub_epi16(j, load_row(&t.values[r]));
        // Each 32-bit lane adds two products per row, |diff · g| ≤ 8160 × 4080: after SIDE
        // rows still below 2^31.
        b1 = _mm256_add_epi32(b1, _mm256_madd_epi16(diff, load_row(&t.gx[r])));
        b2 = _mm256_add_epi32(b2, _mm256_madd_epi16(diff, load_row(&t.gy[r])));
        upper = lower;
    }
    (lane_sum(b1), lane_sum(b2))
}

/// An image row's first 17 bytes as pixel pairs (p[c], p[c + 1]) of i16 in 32-bit lanes, for
/// the even columns c = 0, 2, …, 14 and the odd ones c = 1, 3, …, 15.
///
/// # Safety
/// AVX2, and 17 readable bytes at `p`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pixel_pairs(p: *const u8) -> (std::arch::x86_64::__m256i, std::arch::x86_64::__m256i) {
    (zero_extended(p), zero_extended(p.add(1)))
}

/// 16 bytes at `p`, zero-extended to i16: seen as 32-bit lanes, the pairs (p[2k], p[2k + 1]).
///
/// # Safety
/// AVX2, and 16 readable bytes at `p`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn zero_extended(p: *const u8) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    _mm256_cvtepu8_epi16(_mm_loadu_si128(p as *const __m128i))
}

/// Eight interpolated values (× 32, in 32-bit lanes) from the pixel pairs of two rows.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn interpolate_half(
    upper: std::arch::x86_64::__m256i,
    lower: std::arch::x86_64::__m256i,
    top_weights: std::arch::x86_64::__m256i,
    bottom_weights: std::arch::x86_64::__m256i,
    rounding: std::arch::x86_64::__m256i,
) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    let sum = interpolate_unrounded(upper, lower, top_weights, bottom_weights);
    _mm256_srai_epi32::<VALUE_SHIFT>(_mm256_add_epi32(sum, rounding))
}

/// A template row in one register.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load_row(row: &Row) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    // A Row is 16 i16, 32 bytes aligned to 32: one aligned load reads exactly it.
    _mm256_load_si256(row.0.as_ptr() as *const __m256i)
}

/// The sum of the eight 32-bit lanes, without overflow.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn lane_sum(v: std::arch::x86_64::__m256i) -> i64 {
    use std::arch::x86_64::*;
    let mut lanes = [0i32; 8];
    _mm256_storeu_si256(lanes.as_mut_ptr() as *mut __m256i, v);
    lanes.iter().map(|&x| i64::from(x)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn defaults() -> Limits {
        Limits::of(&KltRefinementParams::default())
    }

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
        // The kernel this CPU runs, and the portable one.
        for refined in [
            refine_matches(&a, &b, &points, &guesses, &KltRefinementParams::default()).unwrap(),
            refine_matches_with(Kernel::Portable, &a, &b, &points, &guesses, defaults()).unwrap(),
        ] {
            for (p, r) in points.iter().zip(&refined) {
                let r = r.expect("tracked");
                assert!(
                    (r.x - p.x - 3.3).abs() < 0.05 && (r.y - p.y + 1.6).abs() < 0.05,
                    "{p} -> {r}"
                );
            }
        }
    }

    #[test]
    fn flat_patches_borders_and_far_corrections_are_refused() {
        let flat = GrayImage::filled(100, 60, 90);
        let p = [Point2::new(50.0, 30.0)];
        assert_eq!(
            refine_matches(&flat, &flat, &p, &p, &KltRefinementParams::default()).unwrap(),
            vec![None]
        );
        let (a, b) = shifted_pair(0.0, 0.0);
        // Windows (with the gradient's border) leaving the image, and non-finite input.
        let edge = [
            Point2::new(3.0, 30.0),
            Point2::new(80.0, 88.0),
            Point2::new(f64::NAN, 5.0),
        ];
        assert_eq!(
            refine_matches(&a, &b, &edge, &edge, &KltRefinementParams::default()).unwrap(),
            vec![None, None, None]
        );
        // The texture moved 3 px but the guess says 0: KLT finds it, beyond the allowed
        // correction from the matched keypoint.
        let (a, b) = shifted_pair(3.0, 0.0);
        let p = [Point2::new(80.0, 45.0)];
        let moved = refine_matches(
            &a,
            &b,
            &p,
            &[Point2::new(82.0, 45.0)],
            &KltRefinementParams::default(),
        )
        .unwrap();
        assert!(moved[0].is_some());
        let far = refine_matches(
            &a,
            &b,
            &p,
            &[Point2::new(79.0, 45.0)],
            &KltRefinementParams::default(),
        )
        .unwrap();
        assert_eq!(far, vec![None]);
        assert!(refine_matches(&a, &b, &p, &[], &KltRefinementParams::default()).is_err());
    }

    /// Deterministic pseudo-random numbers (a 64-bit LCG, Knuth's MMIX constants).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0 >> 33
        }
        /// Uniform in [0, 1).
        fn unit(&mut self) -> f64 {
            self.next() as f64 / (1u64 << 31) as f64
        }
    }

    /// Image pairs that stress the fixed-point ranges: uniform noise, 0/255 noise (differences
    /// and Scharr responses near their bounds, 8160 and 4080), a 0/255 checkerboard of 4 px
    /// cells (the largest Scharr responses along its edges) and the smooth texture.
    fn test_images() -> Vec<(&'static str, GrayImage, GrayImage)> {
        let (w, h) = (97u32, 61u32);
        let image = |f: &mut dyn FnMut(u32, u32) -> u8| {
            let mut i = GrayImage::filled(w, h, 0);
            for y in 0..h {
                for x in 0..w {
                    i.data[(y * w + x) as usize] = f(x, y);
                }
            }
            i
        };
        let mut rng = Lcg(7);
        let mut noise = |_: u32, _: u32| rng.next() as u8;
        let (noise_a, noise_b) = (image(&mut noise), image(&mut noise));
        let mut rng = Lcg(8);
        let mut binary = |_: u32, _: u32| if rng.next().is_multiple_of(2) { 0 } else { 255 };
        let (binary_a, binary_b) = (image(&mut binary), image(&mut binary));
        let checker = image(&mut |x, y| if (x / 4 + y / 4) % 2 == 0 { 255 } else { 0 });
        let (smooth_a, smooth_b) = shifted_pair(1.7, -0.6);
        vec![
            ("noise", noise_a, noise_b),
            ("binary noise", binary_a, binary_b),
            ("checkerboard", checker.clone(), checker),
            ("smooth", smooth_a, smooth_b),
        ]
    }

    /// Points over the whole image, up to and beyond its edges (so that the padded copies near
    /// the end of the data are exercised), and guesses up to 3 px from them.
    fn test_points(image: &GrayImage, rng: &mut Lcg) -> (Vec<Point2<f64>>, Vec<Point2<f64>>) {
        let (w, h) = (f64::from(image.width), f64::from(image.height));
        (0..3000)
            .map(|_| {
                let p = Point2::new(rng.unit() * (w + 4.0) - 2.0, rng.unit() * (h + 4.0) - 2.0);
                let g = Point2::new(p.x + 6.0 * rng.unit() - 3.0, p.y + 6.0 * rng.unit() - 3.0);
                (p, g)
            })
            .unzip()
    }

    /// OpenCV's template arithmetic written out as it does it: the raw Scharr image over the
    /// block, then the intensities and both derivatives each interpolated and rounded. Window
    /// pixels by (row, column): [value, gx, gy]; `None` where the template needs pixels outside
    /// the image.
    fn opencv_style_template(
        image: &GrayImage,
        x: f32,
        y: f32,
    ) -> Option<[[[i32; 3]; SIDE]; SIDE]> {
        let (left, top) = (x - HALF, y - HALF);
        let (ix, iy) = (left.floor(), top.floor());
        let (w, h) = (image.width as f32, image.height as f32);
        if ix < 1.0 || iy < 1.0 || ix + SIDE as f32 + 2.0 > w || iy + SIDE as f32 + 2.0 > h {
            return None;
        }
        let wts = fixed_weights(left - ix, top - iy);
        let (ix, iy) = (ix as i64, iy as i64);
        let pixel = |r: i64, c: i64| {
            i32::from(image.data[((iy + r) * i64::from(image.width) + ix + c) as usize])
        };
        let scharr_x = |r: i64, c: i64| {
            let s = |c: i64| 3 * (pixel(r - 1, c) + pixel(r + 1, c)) + 10 * pixel(r, c);
            s(c + 1) - s(c - 1)
        };
        let scharr_y = |r: i64, c: i64| {
            let d = |c: i64| pixel(r + 1, c) - pixel(r - 1, c);
            3 * (d(c - 1) + d(c + 1)) + 10 * d(c)
        };
        let sample = |f: &dyn Fn(i64, i64) -> i32, r: i64, c: i64, shift: i32| {
            interpolate(
                &wts,
                f(r, c),
                f(r, c + 1),
                f(r + 1, c),
                f(r + 1, c + 1),
                shift,
            )
        };
        Some(std::array::from_fn(|r| {
            std::array::from_fn(|c| {
                let (r, c) = (r as i64, c as i64);
                [
                    sample(&pixel, r, c, VALUE_SHIFT),
                    sample(&scharr_x, r, c, WEIGHT_BITS),
                    sample(&scharr_y, r, c, WEIGHT_BITS),
                ]
            })
        }))
    }

    #[test]
    fn the_template_is_opencvs_interpolated_scharr_response() {
        let mut rng = Lcg(5);
        for (name, a, _) in test_images() {
            let (points, _) = test_points(&a, &mut rng);
            let mut t = Template::zeroed();
            let mut compared = 0;
            for p in &points {
                let (x, y) = (p.x as f32, p.y as f32);
                let Some(expected) = opencv_style_template(&a, x, y) else {
                    assert!(!fill_template::<false>(&mut t, &a, x, y), "{name} {p}");
                    continue;
                };
                if !fill_template::<false>(&mut t, &a, x, y) {
                    continue; // untextured
                }
                compared += 1;
                for (r, expected_row) in expected.iter().enumerate() {
                    for (lane, &c) in LANE_COLUMN.iter().enumerate() {
                        let got = [t.values[r].0[lane], t.gx[r].0[lane], t.gy[r].0[lane]];
                        if c < SIDE {
                            let want = expected_row[c].map(|v| v as i16);
                            assert_eq!(got, want, "{name} {p} ({r}, {c})");
                        } else {
                            assert_eq!(got, [0; 3], "{name} {p}: padding lane {lane}");
                        }
                    }
                }
            }
            assert!(compared > 1000, "{name}: {compared}");
        }
    }

    /// [`fill_template`]'s AVX2 build, for comparing with the portable one.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn fill_template_avx2(t: &mut Template, image: &GrayImage, x: f32, y: f32) -> bool {
        fill_template::<true>(t, image, x, y)
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_and_portable_kernels_give_identical_results() {
        if !crate::simd::Level::Avx2.supported() {
            eprintln!(
                "NOTE: avx2_and_portable_kernels_give_identical_results: this CPU has no AVX2; \
                 only the portable KLT kernel runs here, the AVX2 kernel was NOT tested"
            );
            return;
        }
        let mut rng = Lcg(11);
        for (name, a, b) in test_images() {
            let (points, guesses) = test_points(&a, &mut rng);
            let portable =
                refine_matches_with(Kernel::Portable, &a, &b, &points, &guesses, defaults())
                    .unwrap();
            let avx2 =
                refine_matches_with(Kernel::Avx2, &a, &b, &points, &guesses, defaults()).unwrap();
            assert_eq!(portable, avx2, "{name}");
            let tracked = portable.iter().flatten().count();
            assert!(
                tracked > 100,
                "{name}: {tracked} of {} tracked",
                points.len()
            );
            // The templates themselves, those refused for lack of texture too.
            let (mut tp, mut ta) = (Template::zeroed(), Template::zeroed());
            for p in &points {
                let (x, y) = (p.x as f32, p.y as f32);
                let accepted = fill_template::<false>(&mut tp, &a, x, y);
                // SAFETY: the CPU has AVX2 (checked above).
                let accepted_avx2 = unsafe { fill_template_avx2(&mut ta, &a, x, y) };
                assert_eq!(accepted, accepted_avx2, "{name} {p}");
                for r in 0..SIDE {
                    assert_eq!(tp.values[r].0, ta.values[r].0, "{name} {p} row {r}");
                    assert_eq!(tp.gx[r].0, ta.gx[r].0, "{name} {p} row {r}");
                    assert_eq!(tp.gy[r].0, ta.gy[r].0, "{name} {p} row {r}");
                }
                if accepted {
                    assert_eq!(
                        [tp.a11, tp.a12, tp.a22, tp.inverse_det],
                        [ta.a11, ta.a12, ta.a22, ta.inverse_det],
                        "{name} {p}"
                    );
                }
            }
        }
        eprintln!("avx2_and_portable_kernels_give_identical_results: kernels exercised: scalar (portable), avx2");
    }
}
