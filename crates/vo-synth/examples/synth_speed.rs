//! Renders and PNG-encodes a spread of frames along the default loop and reports the time per
//! stereo pair: a fixed, representative workload for profiling the renderer
//! (`valgrind --tool=callgrind`) and for CPU-time comparisons (`RAYON_NUM_THREADS=1`).
//!
//! Usage: `synth_speed [FRAMES] [STRIDE] [OUT_DIR]` (defaults: 20 frames, every 227th, a temp
//! folder under the system's).

use std::time::Instant;

use vo_dataset::save_gray_png;
use vo_synth::{render_frame, Scene, SynthConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let frames: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(20);
    let stride: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(227);
    let out = args
        .next()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("synth_speed"));
    std::fs::create_dir_all(&out)?;
    let scene = Scene::new(&SynthConfig::default())?;
    let started = Instant::now();
    for i in 0..frames {
        let k = (i * stride) % scene.frames();
        let pair = render_frame(&scene, k);
        save_gray_png(&out.join(format!("{k:06}_0.png")), &pair.left)?;
        save_gray_png(&out.join(format!("{k:06}_1.png")), &pair.right)?;
    }
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "{frames} pairs in {seconds:.2} s wall: {:.1} ms per pair",
        1000.0 * seconds / frames as f64
    );
    Ok(())
}
