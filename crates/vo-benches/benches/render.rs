//! Rendering cost of one stereo pair at KITTI's size (1241×376, one sample per pixel): the
//! town loop and the highway, frame 40 of each (the camera well inside the world).
//! `cargo bench -p vo-benches --bench render`; compare two builds with
//! `-- --save-baseline before` and then `-- --baseline before`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use vo_synth::{render_frame, Route, Scene, SynthConfig};

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render_frame");
    // A pair takes about a tenth of a second: ten samples keep the run under a minute.
    group.sample_size(10);
    for route in [Route::Loop, Route::Highway] {
        let scene = Scene::new(&SynthConfig {
            route,
            frames: Some(41),
            ..SynthConfig::default()
        })
        .expect("the default configuration is valid");
        group.bench_function(format!("{}, frame 40", route.name()), |b| {
            b.iter(|| render_frame(black_box(&scene), 40))
        });
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
