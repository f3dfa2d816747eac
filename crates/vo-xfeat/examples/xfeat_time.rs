//! Times `XFeat::detect_and_compute` per image: `xfeat_time --threads N --repeats R IMAGE...`.
//! Prints `{"median_ms": …, "keypoints": […]}`; scripts/xfeat-reference.py compares it with torch.

use std::path::PathBuf;
use std::time::Instant;

use vo_xfeat::{weights_path, DetectParams, XFeat};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The allocator settings `vobench` runs with (crates/vobench/src/allocator.rs): large
    // blocks stay in the heap instead of being faulted in again on every image.
    // SAFETY: mallopt only sets allocator parameters; no other thread runs yet.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 64 << 20);
    }
    let mut threads = 1usize;
    let mut repeats = 10usize;
    let mut images = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => threads = args.next().ok_or("--threads needs a value")?.parse()?,
            "--repeats" => repeats = args.next().ok_or("--repeats needs a value")?.parse()?,
            _ => images.push(PathBuf::from(a)),
        }
    }
    if images.is_empty() {
        return Err("usage: xfeat_time [--threads N] [--repeats R] IMAGE...".into());
    }
    let xfeat = XFeat::load(&weights_path(None), threads)?;
    let frames = images
        .iter()
        .map(|p| vo_dataset::load_gray_png(p))
        .collect::<Result<Vec<_>, _>>()?;
    let params = DetectParams::default();
    let mut counts = Vec::new();
    for f in &frames {
        counts.push(xfeat.detect_and_compute(f, &params)?.keypoints.len()); // warm-up
    }
    let mut samples = Vec::new();
    for _ in 0..repeats {
        for f in &frames {
            let start = Instant::now();
            let out = xfeat.detect_and_compute(f, &params)?;
            samples.push(start.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(out);
        }
    }
    samples.sort_by(f64::total_cmp);
    let n = samples.len();
    let median = if n % 2 == 1 {
        samples[n / 2]
    } else {
        0.5 * (samples[n / 2 - 1] + samples[n / 2])
    };
    println!("{{\"median_ms\": {median:.3}, \"keypoints\": {counts:?}}}");
    Ok(())
}
