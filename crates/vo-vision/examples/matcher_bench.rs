//! CPU time per call of the binary matchers at every kernel level this CPU runs (scalar, AVX2,
//! AVX-512), on real KITTI frames, in one process, the levels alternating so that other load
//! on the machine hits them alike. CPU time is the thread's own (`/proc/thread-self/schedstat`).
//! Each level's result is checked equal to the scalar one before it is timed.
//!
//! `cargo run --release -p vo-vision --example matcher_bench [KITTI_ROOT] [rounds]`
//! (defaults: the carried KITTI 06 excerpt, 30 rounds over its first 6 frames).

use vo_config::{DescriptorKind, DetectorKind, DetectorParams, StereoMatchParams};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_vision::matching::{radius_match_at, stereo_match_at, KeypointGrid};
use vo_vision::simd::{self, Level};
use vo_vision::timing::thread_cpu_ns;
use vo_vision::{Descriptors, FeatureExtractor, Keypoint};

/// The temporal search radius with a motion prior (the paper's configuration, vo_config).
const RADIUS_PX: f32 = 20.0;
const FRAMES: usize = 6;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut args = std::env::args().skip(1);
    let root = args
        .next()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(carried_kitti_root);
    let rounds: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(30);
    let seq = KittiSequence::open(
        &root,
        "06",
        CameraPair::Gray,
        FrameSelection {
            first: 0,
            last: Some(FRAMES - 1),
            step: 1,
        },
    )
    .expect("a KITTI 06 sequence");
    let frames: Vec<_> = (0..seq.len()).map(|i| seq.load(i).unwrap()).collect();
    let levels = simd::runnable();
    let (width, height) = (seq.rig().width, seq.rig().height);
    println!(
        "CPU runs up to {}; levels timed: {}",
        simd::cpu_level(),
        levels
            .iter()
            .map(|l| l.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "{:<12} {:<8} {:>14} {:>14} {:>10}",
        "detector", "level", "stereo µs/call", "radius µs/call", "vs scalar"
    );
    let params = StereoMatchParams::default();
    for (detector, descriptor) in [
        (DetectorKind::Fast, DescriptorKind::Orb),
        (DetectorKind::Gftt, DescriptorKind::Orb),
        (DetectorKind::Orb, DescriptorKind::Orb),
        (DetectorKind::Brisk, DescriptorKind::Brisk),
    ] {
        let mut x =
            FeatureExtractor::new(detector, descriptor, &DetectorParams::default()).unwrap();
        let features: Vec<[(Vec<Keypoint>, Descriptors); 2]> = frames
            .iter()
            .map(|f| {
                [
                    x.detect_and_describe(&f.left).unwrap(),
                    x.detect_and_describe(&f.right).unwrap(),
                ]
            })
            .collect();
        // Per frame pair: stereo in frame i, frame i's left at its own positions into frame
        // i + 1's left (a zero-motion prediction).
        let stereo = |level: Level, i: usize| {
            let [(l, ld), (r, rd)] = &features[i];
            stereo_match_at(l, ld, r, rd, &params, level)
        };
        let grids: Vec<KeypointGrid> = features
            .iter()
            .map(|[(l, _), _]| {
                let p: Vec<(f32, f32)> = l.iter().map(|k| (k.x, k.y)).collect();
                KeypointGrid::new(&p, width, height, RADIUS_PX)
            })
            .collect();
        let radius = |level: Level, i: usize| {
            let [(q, qd), _] = &features[i];
            let [(t, td), _] = &features[i + 1];
            let predicted: Vec<_> = q.iter().map(|k| Some((k.x, k.y))).collect();
            radius_match_at(level, &predicted, qd, t, td, &grids[i + 1], RADIUS_PX, 0.9)
        };
        for i in 0..features.len() - 1 {
            for &level in &levels {
                assert!(
                    stereo(level, i) == stereo(Level::Scalar, i),
                    "{detector} stereo {level}"
                );
                assert!(
                    radius(level, i) == radius(Level::Scalar, i),
                    "{detector} radius {level}"
                );
            }
        }
        let mut times = vec![(Vec::new(), Vec::new()); levels.len()];
        for _ in 0..rounds {
            for (li, &level) in levels.iter().enumerate() {
                for i in 0..features.len() - 1 {
                    let t = thread_cpu_ns().unwrap();
                    std::hint::black_box(stereo(level, i));
                    let u = thread_cpu_ns().unwrap();
                    std::hint::black_box(radius(level, i));
                    let v = thread_cpu_ns().unwrap();
                    times[li].0.push((u - t) as f64 / 1e3);
                    times[li].1.push((v - u) as f64 / 1e3);
                }
            }
        }
        let medians: Vec<(f64, f64)> = times
            .into_iter()
            .map(|(s, r)| (median(s), median(r)))
            .collect();
        for (li, level) in levels.iter().enumerate() {
            println!(
                "{:<12} {:<8} {:>14.1} {:>14.1} {:>10}",
                format!("{detector}/{descriptor}"),
                level.name(),
                medians[li].0,
                medians[li].1,
                format!(
                    "{:.2} / {:.2}",
                    medians[li].0 / medians[0].0,
                    medians[li].1 / medians[0].1
                )
            );
        }
    }
}
