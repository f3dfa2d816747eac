//! The plain-Rust Lucas–Kanade tracker against OpenCV's `calcOpticalFlowPyrLK` at one pyramid
//! level (OpenCV at one thread, as in the odometry), on the cases of the agreement test: the
//! carried KITTI 06 frames, GFTT corners started one pixel off. `cargo bench -p vo-vision
//! --bench klt`. Method and figures: docs/performance.md.

#[path = "../../vo-vision/tests/it/klt_cases/mod.rs"]
mod klt_cases;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use klt_cases::{cases, opencv_lk};
use vo_config::KltRefinementParams;
use vo_vision::klt::refine_matches;

fn klt(c: &mut Criterion) {
    vo_vision::set_threads(1).expect("OpenCV takes a thread count");
    let cases = cases();
    let points: usize = cases.iter().map(|c| c.points.len()).sum();
    let mut group = c.benchmark_group("klt, carried frames");
    group.throughput(Throughput::Elements(points as u64));
    group.bench_function("refine_matches (fixed point)", |b| {
        b.iter(|| {
            for case in &cases {
                black_box(
                    refine_matches(
                        &case.reference,
                        &case.current,
                        &case.points,
                        &case.guesses,
                        &KltRefinementParams::default(),
                    )
                    .expect("the cases' points and guesses pair up"),
                );
            }
        })
    });
    group.bench_function("OpenCV calcOpticalFlowPyrLK, level 0", |b| {
        b.iter(|| {
            for case in &cases {
                black_box(opencv_lk(
                    &case.reference,
                    &case.current,
                    &case.points,
                    &case.guesses,
                ));
            }
        })
    });
    group.finish();
}

criterion_group!(benches, klt);
criterion_main!(benches);
