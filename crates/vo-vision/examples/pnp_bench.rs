//! CPU time per call of the two PnP RANSACs on KITTI-sized synthetic correspondences:
//! OpenCV's `solvePnPRansac` (`pnp.method: sqpnp`, the default before: EPnP samples, SQPnP
//! final fit) against `vo_geometry::ransac` (`rust_p3p`, the default), in one process, alternating so that other
//! load on the machine hits both alike. CPU time is the thread's own run time
//! (`/proc/thread-self/schedstat`), so waiting for a shared core does not count.
//!
//! `cargo run --release -p vo-vision --example pnp_bench [points] [inlier_ratio] [calls]`
//! (defaults 830 points, 0.65, 400 calls per method per frame set).

use nalgebra::{Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use vo_config::{PnpMethod, PnpParams};
use vo_geometry::{PinholeCamera, Pose};
use vo_vision::pnp::solve_pnp_ransac;

/// KITTI 06's rectified grayscale camera.
const CAMERA: PinholeCamera = PinholeCamera {
    fx: 718.856,
    fy: 718.856,
    cx: 607.1928,
    cy: 185.2157,
};
const WIDTH: f64 = 1226.0;
const HEIGHT: f64 = 370.0;
/// Distinct synthetic frames cycled through (different motions, outliers and noise).
const FRAMES: usize = 20;

struct Frame {
    points: Vec<Point3<f64>>,
    pixels: Vec<Point2<f64>>,
    truth: Pose,
}

/// splitmix64 as a uniform [0, 1) source.
fn uniform(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// Points 3–60 m ahead (denser near, as on KITTI), a forward motion of ~0.9 m with a small
/// rotation, inliers with ~0.5 px noise, outliers anywhere in the image.
fn frame(n: usize, inlier_ratio: f64, seed: u64) -> Frame {
    let mut s = seed;
    let mut u = move || uniform(&mut s);
    let truth = Pose::from_parts(
        Translation3::new(0.05 * (u() - 0.5), 0.02 * (u() - 0.5), -0.8 - 0.2 * u()),
        UnitQuaternion::from_scaled_axis(Vector3::new(
            0.01 * (u() - 0.5),
            0.04 * (u() - 0.5),
            0.01 * (u() - 0.5),
        )),
    );
    let (mut points, mut pixels) = (Vec::with_capacity(n), Vec::with_capacity(n));
    while points.len() < n {
        let depth = 3.0 + 57.0 * u() * u();
        let point = Point3::from(CAMERA.unproject(&Point2::new(u() * WIDTH, u() * HEIGHT)) * depth);
        let Some(seen) = CAMERA.project(&(truth * point)) else {
            continue;
        };
        let pixel = if u() < inlier_ratio {
            seen + Vector2::new(u() + u() + u() - 1.5, u() + u() + u() - 1.5)
        } else {
            Point2::new(u() * WIDTH, u() * HEIGHT)
        };
        points.push(point);
        pixels.push(pixel);
    }
    Frame {
        points,
        pixels,
        truth,
    }
}

fn thread_cpu_ns() -> u64 {
    vo_vision::timing::thread_cpu_ns().unwrap_or(0)
}

#[derive(Default)]
struct Tally {
    cpu_ns: u64,
    wall_ns: u128,
    calls: u64,
    inliers: u64,
    rot_err_deg: f64,
    trans_err_m: f64,
}

fn run(frames: &[Frame], params: &PnpParams, tally: &mut Tally) {
    let (cpu0, wall0) = (thread_cpu_ns(), std::time::Instant::now());
    let mut results = Vec::with_capacity(frames.len());
    for f in frames {
        results.push(solve_pnp_ransac(
            &f.points, &f.pixels, &CAMERA, params, None,
        ));
    }
    tally.cpu_ns += thread_cpu_ns() - cpu0;
    tally.wall_ns += wall0.elapsed().as_nanos();
    for (f, r) in frames.iter().zip(results) {
        let s = r.expect("PnP ran").expect("a solution");
        let e = s.pose.inverse() * f.truth;
        tally.calls += 1;
        tally.inliers += s.inliers.len() as u64;
        tally.rot_err_deg += e.rotation.angle().to_degrees();
        tally.trans_err_m += e.translation.vector.norm();
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(830);
    let ratio: f64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(0.65);
    let calls: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(400);
    opencv::core::set_num_threads(1).expect("OpenCV threads");
    let frames: Vec<Frame> = (0..FRAMES as u64)
        .map(|k| frame(n, ratio, 1000 + k))
        .collect();
    let opencv = PnpParams {
        method: PnpMethod::Sqpnp,
        ..PnpParams::default()
    };
    let rust = PnpParams {
        method: PnpMethod::RustP3p,
        ..PnpParams::default()
    };
    let (mut a, mut b) = (Tally::default(), Tally::default());
    // Warm-up, then alternate in blocks of one pass over the frames.
    run(&frames, &opencv, &mut Tally::default());
    run(&frames, &rust, &mut Tally::default());
    for _ in 0..calls.div_ceil(FRAMES) {
        run(&frames, &opencv, &mut a);
        run(&frames, &rust, &mut b);
    }
    println!(
        "{n} correspondences, {:.0} % inliers, {} calls each, OpenCV at 1 thread",
        100.0 * ratio,
        a.calls
    );
    for (name, t) in [("opencv sqpnp", &a), ("rust_p3p", &b)] {
        let c = t.calls as f64;
        println!(
            "{name:>12}: {:.1} µs CPU/call ({:.1} µs wall)  inliers {:.1}  error {:.4} deg {:.2} mm",
            t.cpu_ns as f64 / c / 1e3,
            t.wall_ns as f64 / c / 1e3,
            t.inliers as f64 / c,
            t.rot_err_deg / c,
            1e3 * t.trans_err_m / c
        );
    }
    println!(
        "CPU ratio opencv / rust: {:.2}",
        a.cpu_ns as f64 / b.cpu_ns as f64
    );
}
