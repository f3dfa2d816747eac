//! Renders single frames to PNG for a look: `cargo run --release -p vo-synth --example preview
//! -- OUT_DIR [FRAME …]` (left images; moving objects on; times each render).

use std::path::PathBuf;
use std::time::Instant;

use vo_synth::{render_frame, Route, Scene, SynthConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or("usage: preview OUT_DIR [FRAME …]")?);
    let route: Route = std::env::var("ROUTE")
        .unwrap_or_else(|_| "loop".into())
        .parse()?;
    let supersampling = std::env::var("SS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let frames: Vec<usize> = args.map(|a| a.parse()).collect::<Result<_, _>>()?;
    let config = SynthConfig {
        route,
        supersampling,
        moving_objects: true,
        ..SynthConfig::default()
    };
    let scene = Scene::new(&config)?;
    std::fs::create_dir_all(&out)?;
    for k in frames {
        let t0 = Instant::now();
        let pair = render_frame(&scene, k);
        let dt = t0.elapsed().as_secs_f64();
        vo_dataset::save_gray_png(&out.join(format!("left_{k:06}.png")), &pair.left)?;
        vo_dataset::save_gray_png(&out.join(format!("right_{k:06}.png")), &pair.right)?;
        println!("frame {k}: {:.1} ms per pair", dt * 1e3);
    }
    Ok(())
}
