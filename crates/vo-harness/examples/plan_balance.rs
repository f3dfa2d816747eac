//! The shard balance of two plans at 8, 64 and 512 shards: `bench-configs/paper.json` (opened
//! for real) and a full-KITTI study (the eleven sequences with ground truth, the five
//! detectors, VO on each sequence, and per-image jobs on six scenes per sequence at every
//! Table 4 resolution under every Table 5 degradation), planned from frame counts alone since
//! the images need not be here.
//!
//! `cargo run --release -p vo-harness --example plan_balance [-- --costs records.jsonl]`

use std::path::{Path, PathBuf};

use vo_config::BenchConfig;
use vo_harness::run_folder::plan_file;
use vo_harness::shard::CostModel;
use vo_harness::sweep::{plan_config, plan_jobs, DatasetShape};

/// Frames of KITTI odometry sequences 00–10 (the ones with ground truth; Geiger et al., CVPR
/// 2012): 23 201 in all. Read from the ground-truth files when they are beside the checkout.
const KITTI_FRAMES: [usize; 11] = [
    4541, 1101, 4661, 801, 271, 2761, 1101, 1101, 4071, 1591, 1201,
];
/// KITTI's gray images are 1241×376 (00–02), 1242×375 (03) and 1226×370 (04–10).
fn kitti_size(sequence: usize) -> (u32, u32) {
    match sequence {
        0..=2 => (1241, 376),
        3 => (1242, 375),
        _ => (1226, 370),
    }
}
/// Scenes per sequence, as `reproduce --kitti` takes them.
const SCENES: usize = 6;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn kitti_frames(sequence: usize) -> usize {
    let gt = root().join(format!(
        "../shared/data/kitti-gt-poses/poses/{sequence:02}.txt"
    ));
    std::fs::read_to_string(gt)
        .map(|t| t.lines().filter(|l| !l.trim().is_empty()).count())
        .unwrap_or(KITTI_FRAMES[sequence])
}

fn full_kitti() -> (BenchConfig, Vec<DatasetShape>) {
    let datasets: Vec<serde_json::Value> = (0..11)
        .map(|s| {
            let n = kitti_frames(s);
            let scenes: Vec<serde_json::Value> = (0..SCENES)
                .map(|k| {
                    let f = k * (n - 1) / (SCENES - 1);
                    serde_json::json!({ "label": format!("frame {f:06}"), "frames": [f] })
                })
                .collect();
            serde_json::json!({ "name": format!("kitti{s:02}"), "kitti_root": "kitti",
                                "sequence": format!("{s:02}"), "scenes": scenes })
        })
        .collect();
    let detectors: Vec<serde_json::Value> = ["fast", "gftt", "orb", "brisk", "kaze"]
        .iter()
        .map(|d| serde_json::json!({ "detector": d }))
        .collect();
    let config = serde_json::json!({
        "name": "kitti-full",
        "datasets": datasets,
        "detectors": detectors,
        "resolutions": ["native", "3840x2160", "2560x1440", "1920x1080", "1280x720", "800x600", "640x480"],
        "degradations": [
            { "kind": "none" }, { "kind": "salt_pepper", "fraction": 0.30 }, { "kind": "blur", "sigma": 3.0 },
            { "kind": "barrel", "k1": 0.2, "k2": 0.05 }, { "kind": "contrast_up", "gain": 1.5 },
            { "kind": "contrast_down", "gain": 0.5 }
        ],
        "vo": { "enabled": true, "resolutions": ["native"] }
    });
    let config: BenchConfig = vo_config::from_json_str(&config.to_string(), "kitti-full").unwrap();
    let shapes = (0..11)
        .map(|s| {
            let frames: Vec<usize> = (0..kitti_frames(s)).collect();
            DatasetShape {
                name: format!("kitti{s:02}"),
                native_size: kitti_size(s),
                all_frames: frames.clone(),
                range_frames: frames,
            }
        })
        .collect();
    (config, shapes)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let costs = args
        .iter()
        .position(|a| a == "--costs")
        .and_then(|i| args.get(i + 1))
        .map(PathBuf::from);
    let model = match &costs {
        Some(p) => CostModel::from_records_file(p)?,
        None => CostModel::built_in(),
    };
    println!("costs: {}", model.source);

    let paper_path = root().join("bench-configs/paper.json");
    let paper: BenchConfig =
        vo_config::from_json_str(&std::fs::read_to_string(&paper_path)?, "paper.json")?;
    let paper_plan = plan_config(
        &paper,
        &root().join("bench-configs"),
        costs.as_deref(),
        None,
        true,
    )?;
    let (kitti, shapes) = full_kitti();
    let kitti_jobs = plan_jobs(&kitti, &shapes, &[])?;
    let kitti_plan = plan_file(
        &kitti,
        Path::new("."),
        &kitti_jobs,
        &model,
        None,
        &vec![None; kitti_jobs.len()],
    );
    println!(
        "{:<12} {:>7} {:>12} {:>12} {:>7} {:>10} {:>10} {:>9} {:>9}",
        "plan", "jobs", "sum_s", "largest_s", "shards", "makespan_s", "ideal_s", "/ideal", "/bound"
    );
    for (name, plan) in [("paper.json", &paper_plan), ("kitti-full", &kitti_plan)] {
        for shards in [8, 64, 512] {
            let b = plan.balance(shards);
            println!(
                "{name:<12} {:>7} {:>12.0} {:>12.0} {shards:>7} {:>10.0} {:>10.0} {:>9.3} {:>9.3}",
                plan.jobs.len(),
                b.total_s,
                b.largest_job_s,
                b.makespan_s,
                b.ideal_s,
                b.ratio_to_ideal(),
                b.ratio_to_bound()
            );
        }
    }
    Ok(())
}
