//! Stage timings for the regression check, and the reference workload they are divided by.

use std::time::Instant;

use opencv::core::{Mat, Size, BORDER_DEFAULT};
use opencv::imgproc;
use vo_config::OdometryConfig;
use vo_dataset::{GrayImage, StereoFrame};
use vo_geometry::StereoRig;

use crate::convert::gray_as_mat;
use crate::runner::median;
use crate::{StereoOdometry, VisionError};

/// CPU time of the calling thread so far (ns; `CLOCK_THREAD_CPUTIME_ID`): unlike wall time,
/// not inflated by other processes on a shared machine. `None` where the clock is missing. For
/// measurements comparing two implementations in one run (tests marked ignored, examples).
/// (Linux's `/proc/thread-self/schedstat` counts in scheduler ticks on some kernels: 4 ms
/// steps, too coarse for a call of a millisecond.)
pub fn thread_cpu_ns() -> Option<u64> {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for the call to write.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) } == 0;
    ok.then(|| t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64)
}

/// Gaussian blurs per reference sample: about as long as one FAST detection on KITTI.
const REFERENCE_BLURS: usize = 8;
/// Plain-Rust passes per reference sample.
const REFERENCE_RUST_PASSES: usize = 4;

/// A fixed image for the reference workload: deterministic texture at KITTI size.
fn reference_image() -> GrayImage {
    let (w, h) = (1226u32, 370u32);
    let mut img = GrayImage::filled(w, h, 0);
    let mut state: u32 = 0x1234_5678;
    for v in img.data.iter_mut() {
        // xorshift32: the same bytes on every machine.
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        *v = (state >> 24) as u8;
    }
    img
}

/// One sample of the reference workload (ms): a fixed OpenCV kernel (7×7 Gaussian blur) and a
/// fixed plain-Rust loop (3×3 box sums), the two kinds of work the pipeline does.
pub fn reference_workload_ms() -> Result<f64, VisionError> {
    let img = reference_image();
    let src = gray_as_mat(&img)?;
    let mut dst = Mat::default();
    let t = Instant::now();
    for _ in 0..REFERENCE_BLURS {
        imgproc::gaussian_blur(&src, &mut dst, Size::new(7, 7), 1.5, 1.5, BORDER_DEFAULT)?;
    }
    let w = img.width as usize;
    let mut acc = 0u64;
    for pass in 0..REFERENCE_RUST_PASSES {
        for y in 1..img.height as usize - 1 {
            for x in 1..w - 1 {
                let mut s = 0u32;
                for dy in 0..3 {
                    for dx in 0..3 {
                        s += u32::from(img.data[(y + dy - 1) * w + x + dx - 1]);
                    }
                }
                acc = acc.wrapping_add(u64::from(s) ^ pass as u64);
            }
        }
    }
    std::hint::black_box(acc);
    Ok(t.elapsed().as_secs_f64() * 1e3)
}

/// Per-repeat medians (over frames) of each stage, milliseconds.
#[derive(Debug, Clone, Default)]
pub struct StageSamples {
    /// Detection (all frames).
    pub detect: Vec<f64>,
    /// Empty for detectors that describe in the same call (native descriptors).
    pub describe: Vec<f64>,
    /// Stereo matching (all frames).
    pub stereo_match: Vec<f64>,
    /// Temporal matching (the first frame left out).
    pub temporal_match: Vec<f64>,
    /// Motion estimation (the first frame left out).
    pub pnp: Vec<f64>,
    /// Whole frame after loading.
    pub vo_frame: Vec<f64>,
    /// The sliding window's stage (the first frame left out; empty without a window).
    pub window: Vec<f64>,
}

/// Runs the odometry over `frames` `repeats` times (a fresh state each time) and records the
/// median stage times of each repeat. The first frame has no tracking and is left out of the
/// temporal, PnP and frame figures.
pub fn measure_stages(
    frames: &[StereoFrame],
    rig: &StereoRig,
    config: &OdometryConfig,
    repeats: usize,
) -> Result<StageSamples, VisionError> {
    let mut out = StageSamples::default();
    for _ in 0..repeats {
        let mut odometry = StereoOdometry::new(config.clone(), *rig)?;
        let mut records = Vec::with_capacity(frames.len());
        for f in frames {
            records.push(odometry.process(f).1);
            if let Some(fatal) = odometry.take_fatal_error() {
                return Err(fatal);
            }
        }
        let all = |f: fn(&crate::StageTimings) -> f64| {
            median(records.iter().map(|r| f(&r.timings)).collect())
        };
        let tracked = |f: fn(&crate::StageTimings) -> f64| {
            median(records.iter().skip(1).map(|r| f(&r.timings)).collect())
        };
        out.detect.push(all(|t| t.detect_ms));
        if !odometry_is_native(config) {
            out.describe.push(all(|t| t.describe_ms));
        }
        out.stereo_match.push(all(|t| t.stereo_match_ms));
        out.temporal_match.push(tracked(|t| t.temporal_match_ms));
        out.pnp.push(tracked(|t| t.pnp_ms));
        out.vo_frame.push(tracked(|t| t.total_ms));
        if config.backend.window().is_some() {
            out.window
                .push(tracked(|t| t.window_ms.unwrap_or_default()));
        }
    }
    Ok(out)
}

/// The vector kernels of ours a stage's time depends on, for timing baselines: `opencv` for
/// detection and description (OpenCV's own dispatch), `rust` for PnP and the sliding window
/// (no vector kernels), and `name=kernel` pairs joined by `+` for the matching stages and the
/// whole frame.
pub fn stage_kernels(config: &OdometryConfig, stage: &str) -> String {
    let k = crate::simd::Kernels::active();
    let matcher = k.matcher(config.descriptor().is_binary());
    match stage {
        "detect" | "describe" => "opencv".into(),
        "pnp" | "window" => "rust".into(),
        "stereo_match" => format!("match={matcher}+subpixel={}", k.subpixel()),
        "temporal_match" => format!("match={matcher}+klt={}", k.klt()),
        _ => format!("match={matcher}+subpixel={}+klt={}", k.subpixel(), k.klt()),
    }
}

fn odometry_is_native(config: &OdometryConfig) -> bool {
    config.detector.name() == config.descriptor().name()
}
