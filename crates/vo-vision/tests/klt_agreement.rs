//! The plain-Rust Lucas–Kanade (`klt::refine_matches`) against OpenCV's `calcOpticalFlowPyrLK`
//! at one pyramid level with the same window, criteria and thresholds, on the real KITTI 06
//! frames the project carries: GFTT corners of frame k, started one pixel off (a detector's
//! quantisation), tracked into frame k + 1.

use nalgebra::Point2;
use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector, CV_8UC1};
use opencv::prelude::*;
use vo_config::{DetectorKind, KltRefinementParams, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, GrayImage, KittiSequence, StereoDataset};
use vo_vision::klt::{
    refine_matches, KLT_CONVERGED_PX, KLT_MAX_CORRECTION_PX, KLT_MAX_ITERATIONS, KLT_WINDOW_PX,
};
use vo_vision::FeatureExtractor;

fn mat(image: &GrayImage) -> Mat {
    let m = Mat::new_rows_cols_with_data(image.height as i32, image.width as i32, &image.data)
        .unwrap()
        .try_clone()
        .unwrap();
    assert_eq!(m.typ(), CV_8UC1);
    m
}

/// OpenCV's pyramidal LK at level 0 with the module's constants (the implementation this
/// project used before the plain-Rust one).
fn opencv_lk(
    reference: &GrayImage,
    current: &GrayImage,
    points: &[Point2<f64>],
    guesses: &[Point2<f64>],
) -> Vec<Option<Point2<f64>>> {
    let prev: Vector<Point2f> = points
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let mut next: Vector<Point2f> = guesses
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    let mut status = Vector::<u8>::new();
    let mut err = Vector::<f32>::new();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        KLT_MAX_ITERATIONS,
        KLT_CONVERGED_PX,
    )
    .unwrap();
    opencv::video::calc_optical_flow_pyr_lk(
        &mat(reference),
        &mat(current),
        &prev,
        &mut next,
        &mut status,
        &mut err,
        Size::new(KLT_WINDOW_PX, KLT_WINDOW_PX),
        0,
        criteria,
        opencv::video::OPTFLOW_USE_INITIAL_FLOW,
        1e-4,
    )
    .unwrap();
    guesses
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let p = next.get(i).unwrap();
            let p = Point2::new(f64::from(p.x), f64::from(p.y));
            (status.get(i).unwrap() != 0 && (p - g).norm() <= KLT_MAX_CORRECTION_PX).then_some(p)
        })
        .collect()
}

struct Case {
    reference: GrayImage,
    current: GrayImage,
    points: Vec<Point2<f64>>,
    guesses: Vec<Point2<f64>>,
}

/// GFTT corners of each carried frame, their positions in the next frame found by OpenCV from
/// the same spot, and guesses one pixel off diagonally from those.
fn cases() -> Vec<Case> {
    let seq = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    let config = OdometryConfig::with_detector(DetectorKind::Gftt);
    let mut gftt = FeatureExtractor::new(
        config.detector,
        config.descriptor(),
        &config.detector_params,
    )
    .unwrap();
    (0..seq.len() - 1)
        .map(|k| {
            let reference = seq.load(k).unwrap().left;
            let current = seq.load(k + 1).unwrap().left;
            let points: Vec<Point2<f64>> = gftt
                .detect(&reference)
                .unwrap()
                .iter()
                .map(|kp| Point2::new(f64::from(kp.x), f64::from(kp.y)))
                .collect();
            let tracked = opencv_lk(&reference, &current, &points, &points);
            let (points, guesses) = points
                .iter()
                .zip(tracked)
                .filter_map(|(p, t)| {
                    t.map(|t| (*p, Point2::new(t.x.round() + 1.0, t.y.round() - 1.0)))
                })
                .unzip();
            Case {
                reference,
                current,
                points,
                guesses,
            }
        })
        .collect()
}

#[test]
fn agrees_with_opencv_on_real_frames() {
    let mut differences = Vec::new();
    let (mut both, mut only_ours, mut only_opencv) = (0usize, 0usize, 0usize);
    for case in cases() {
        let ours = refine_matches(
            &case.reference,
            &case.current,
            &case.points,
            &case.guesses,
            &KltRefinementParams::default(),
        )
        .unwrap();
        let theirs = opencv_lk(&case.reference, &case.current, &case.points, &case.guesses);
        for (a, b) in ours.iter().zip(&theirs) {
            match (a, b) {
                (Some(a), Some(b)) => {
                    both += 1;
                    differences.push((a - b).norm());
                }
                (Some(_), None) => only_ours += 1,
                (None, Some(_)) => only_opencv += 1,
                (None, None) => {}
            }
        }
    }
    differences.sort_by(f64::total_cmp);
    let quantile = |q: f64| differences[((differences.len() - 1) as f64 * q) as usize];
    eprintln!(
        "{both} tracked by both ({only_ours} only by ours, {only_opencv} only by OpenCV); \
         |ours - OpenCV| median {:.4} px, 90 % {:.4} px, 99 % {:.4} px",
        quantile(0.5),
        quantile(0.9),
        quantile(0.99)
    );
    assert!(both > 5_000, "{both}");
    // The two differ in fixed- versus floating-point arithmetic and in border handling (OpenCV
    // replicates the border; this one refuses windows that leave the image).
    assert!(quantile(0.5) < 0.01, "median {}", quantile(0.5));
    assert!(quantile(0.9) < 0.05, "90 % {}", quantile(0.9));
    let disagree = (only_ours + only_opencv) as f64 / both as f64;
    assert!(disagree < 0.02, "{only_ours} + {only_opencv} of {both}");
}

/// CPU time of the calling thread (s), robust against the other processes of a shared
/// machine, unlike wall time.
fn thread_cpu_seconds() -> f64 {
    vo_vision::timing::thread_cpu_ns().unwrap_or(0) as f64 * 1e-9
}

#[test]
fn time_against_opencv() {
    // Not an assertion on speed (that is `vobench bench`'s job): prints the per-point CPU time
    // of this implementation, of the previous f32 one and of OpenCV on the same points,
    // interleaved in rounds, for the closing notes. OpenCV at one thread, as in the odometry.
    vo_vision::set_threads(1).unwrap();
    let cases = cases();
    let points: usize = cases.iter().map(|c| c.points.len()).sum();
    // KLT_TIMING_ROUNDS=1 for a run under callgrind, whose instruction counts need no repeats.
    let rounds: usize = std::env::var("KLT_TIMING_ROUNDS")
        .map(|r| r.parse().expect("KLT_TIMING_ROUNDS: a count"))
        .unwrap_or(8);
    const PASSES: usize = 8;
    let mut cpu = [0f64; 3];
    for _ in 0..rounds {
        for (which, total) in cpu.iter_mut().enumerate() {
            let start = thread_cpu_seconds();
            for _ in 0..PASSES {
                for c in &cases {
                    match which {
                        0 => drop(std::hint::black_box(
                            refine_matches(
                                &c.reference,
                                &c.current,
                                &c.points,
                                &c.guesses,
                                &KltRefinementParams::default(),
                            )
                            .unwrap(),
                        )),
                        1 => drop(std::hint::black_box(
                            f32_reference::refine_matches(
                                &c.reference,
                                &c.current,
                                &c.points,
                                &c.guesses,
                            )
                            .unwrap(),
                        )),
                        _ => drop(std::hint::black_box(opencv_lk(
                            &c.reference,
                            &c.current,
                            &c.points,
                            &c.guesses,
                        ))),
                    }
                }
            }
            *total += thread_cpu_seconds() - start;
        }
    }
    let per_point = |s: f64| s * 1e6 / (rounds * PASSES * points) as f64;
    eprintln!(
        "{points} points, CPU time per point: ours {:.3} µs, previous f32 version {:.3} µs \
         ({:.2}× faster), OpenCV {:.3} µs",
        per_point(cpu[0]),
        per_point(cpu[1]),
        cpu[1] / cpu[0],
        per_point(cpu[2]),
    );
}

/// The previous implementation (f32 arithmetic, the window's rows in 16 f32 lanes), kept
/// verbatim as the reference `time_against_opencv` measures the fixed-point one against.
mod f32_reference {
    use nalgebra::Point2;
    use vo_dataset::GrayImage;
    use vo_vision::klt::{
        KLT_CONVERGED_PX, KLT_MAX_CORRECTION_PX, KLT_MAX_ITERATIONS, KLT_MIN_EIGENVALUE_PER_PIXEL,
        KLT_WINDOW_PX,
    };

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
    ) -> Result<Vec<Option<Point2<f64>>>, String> {
        if reference_points.len() != guesses.len() {
            return Err(format!(
                "KLT: {} reference points for {} guesses",
                reference_points.len(),
                guesses.len()
            ));
        }
        let sized = |i: &GrayImage| i.data.len() == i.width as usize * i.height as usize;
        if !sized(reference) || !sized(current) {
            return Err("KLT: image data does not match its size".to_string());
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
        let min_eigenvalue =
            (a11 + a22 - ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt()) / 2.0;
        let pixels = (SIDE * SIDE) as f32;
        // Written so that NaN fails too.
        let textured =
            min_eigenvalue / pixels >= KLT_MIN_EIGENVALUE_PER_PIXEL && det > f32::EPSILON;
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
}
