//! vo-vision's plain-Rust kernels on inputs of KITTI's size: the two-frame adjustment (the
//! final refinement of each frame's motion), the sub-pixel disparity refinement of stereo
//! matches, and the keypoint conversions at the OpenCV boundary. `cargo bench -p vo-vision
//! --bench kernels`; compare two builds with `-- --save-baseline before` and then
//! `-- --baseline before` (the conversions without the in-place read: the second run with
//! `--no-default-features`). Method and figures: docs/performance.md.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Point2, Point3, Vector3};
use vo_dataset::GrayImage;
use vo_geometry::{PinholeCamera, Pose, StereoRig};
use vo_vision::convert::{keypoints_from_cv, keypoints_to_cv};
use vo_vision::refine::{
    refine_two_frame_with, DisparityOffsetPrior, TwoFrameObservation, TwoFrameOptions,
    CONVERGED_STEP, HUBER_THRESHOLD_PX, MAX_ITERATIONS,
};
use vo_vision::subpixel::refine_disparity;
use vo_vision::Keypoint;

/// A xorshift generator: the same inputs on every run and machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [−1, 1).
    fn signed(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn kitti_rig() -> StereoRig {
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
        left_rotation_in_cam0: vo_geometry::IDENTITY_ROWS,
    }
}

/// `n` points 4–60 m ahead seen in two frames 1 m apart, with 0.4 px noise, a tenth of them
/// outliers (6 px), a sixth without a right match in the current frame, and starting points
/// triangulated from the noisy reference pair: a frame of KITTI as the adjustment sees it.
fn frame_pair(rng: &mut Rng, rig: &StereoRig, n: usize, motion: &Pose) -> Vec<TwoFrameObservation> {
    let c = rig.camera;
    (0..n)
        .map(|i| {
            let z = 4.0 + 56.0 * (0.5 + 0.5 * rng.signed()).powi(2);
            let p = Point3::new(rng.signed() * 0.8 * z, rng.signed() * 0.25 * z, z);
            let q = motion * p;
            let noise = if i % 10 == 0 { 6.0 } else { 0.4 };
            let mut column = |x: &Point3<f64>, shift: f64| {
                c.fx * (x.x - shift) / x.z + c.cx + noise * rng.signed()
            };
            let ref_left = Point2::new(column(&p, 0.0), c.fy * p.y / p.z + c.cy);
            let ref_right_x = column(&p, rig.baseline);
            let cur_left = Point2::new(column(&q, 0.0), c.fy * q.y / q.z + c.cy);
            let cur_right_x = (i % 6 != 0).then(|| column(&q, rig.baseline));
            let disparity = ref_left.x - ref_right_x;
            let depth = if disparity > 0.5 {
                c.fx * rig.baseline / disparity
            } else {
                z
            };
            TwoFrameObservation {
                point: Point3::new(
                    (ref_left.x - c.cx) * depth / c.fx,
                    (ref_left.y - c.cy) * depth / c.fy,
                    depth,
                ),
                ref_left,
                ref_right_x,
                cur_left,
                cur_right_x,
            }
        })
        .collect()
}

fn two_frame_adjustment(c: &mut Criterion) {
    let rig = kitti_rig();
    let motion = Pose::new(
        Vector3::new(0.01, -0.005, -1.0),
        Vector3::new(0.001, 0.006, 0.0),
    );
    let observations = frame_pair(&mut Rng(11), &rig, 800, &motion);
    // PnP's answer is a few centimetres off; the adjustment starts there.
    let start = Pose::new(
        motion.translation.vector + Vector3::new(0.02, -0.01, 0.03),
        motion.rotation.scaled_axis(),
    );
    // The options of the odometry's final adjustment: the offset held to its running estimate,
    // then learnt from the frame.
    let options = TwoFrameOptions {
        offset_prior: Some(DisparityOffsetPrior {
            mean_px: 0.0,
            sigma_px: 1e-3,
        }),
        max_iterations: MAX_ITERATIONS,
        learn_offset: Some(DisparityOffsetPrior {
            mean_px: 0.0,
            sigma_px: 0.5,
        }),
        scale_by_residuals: false,
        huber_threshold_px: HUBER_THRESHOLD_PX,
        converged_step: CONVERGED_STEP,
    };
    c.bench_function("refine_two_frame_with, 800 points", |b| {
        b.iter(|| {
            refine_two_frame_with(black_box(&start), black_box(&observations), &rig, &options)
        })
    });
}

fn subpixel_disparity(c: &mut Criterion) {
    let mut rng = Rng(3);
    let (width, height, shift) = (1226u32, 370u32, 20usize);
    let mut left = GrayImage::filled(width, height, 0);
    for v in &mut left.data {
        *v = rng.below(256) as u8;
    }
    let mut right = GrayImage::filled(width, height, 0);
    let w = width as usize;
    for y in 0..height as usize {
        right.data[y * w..(y + 1) * w - shift]
            .copy_from_slice(&left.data[y * w + shift..(y + 1) * w]);
    }
    // Raster order, as the detectors list keypoints, so rows stay in cache as in the pipeline.
    let mut queries: Vec<(f32, f32, f32)> = (0..5000)
        .map(|_| {
            let x =
                40.0 + rng.below(u64::from(width) - 80) as f32 + (rng.signed() as f32 + 1.0) / 2.0;
            let y =
                5.0 + rng.below(u64::from(height) - 10) as f32 + (rng.signed() as f32 + 1.0) / 2.0;
            (x, y, shift as f32 + rng.below(3) as f32 - 1.0)
        })
        .collect();
    queries.sort_by_key(|q| (q.1 as u32, q.0 as u32));
    c.bench_function("refine_disparity, 5000 matches", |b| {
        b.iter(|| {
            queries
                .iter()
                .filter(|&&(x, y, d)| {
                    refine_disparity(black_box(&left), black_box(&right), x, y, d).is_some()
                })
                .count()
        })
    });
}

/// A KITTI frame's FAST corners, about 9000, both ways across the boundary.
fn keypoint_conversions(c: &mut Criterion) {
    let mut rng = Rng(5);
    let plain: Vec<Keypoint> = (0..9000)
        .map(|i| Keypoint {
            x: rng.below(1226) as f32 + 0.5,
            y: rng.below(370) as f32 + 0.5,
            size: 7.0,
            angle: -1.0,
            response: rng.below(100) as f32,
            octave: 0,
            class_id: i,
        })
        .collect();
    let cv = keypoints_to_cv(&plain).expect("OpenCV allocates the keypoints");
    c.bench_function("keypoints_from_cv, 9000 keypoints", |b| {
        b.iter(|| keypoints_from_cv(black_box(&cv)))
    });
    c.bench_function("keypoints_to_cv, 9000 keypoints", |b| {
        b.iter(|| keypoints_to_cv(black_box(&plain)).expect("OpenCV allocates the keypoints"))
    });
}

criterion_group!(
    benches,
    two_frame_adjustment,
    subpixel_disparity,
    keypoint_conversions
);
criterion_main!(benches);
