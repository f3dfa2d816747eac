//! The external-detector protocol's own cost per stereo pair: a detector with a fixed answer
//! (2000 keypoints, 32-byte descriptors) through the protocol on a carried KITTI pair, the
//! round trip minus the detector's own reported time. Three detectors: a Rust one that copies
//! prepared bytes (examples/fixed_detector.rs: the protocol's own cost, harness and pipes), the
//! Python package's `serve` (python/benchmarks/fixed_detector.py: the path a Python user
//! takes) and a standard-library Python one (tests/detectors/fake_detector.py, 1 748 keypoints).
//!
//!     cargo build --release -p vo-vision --examples
//!     target/release/examples/external_cost [PAIRS] [OUT.json]
//!
//! Needs `.venv-py` (scripts/python-setup.sh) for the second.

use std::path::{Path, PathBuf};

use vo_config::{register, DetectorKind, DetectorParams, ExternalDetector};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_vision::FeatureExtractor;

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let pairs: usize = args.first().map(|a| a.parse()).transpose()?.unwrap_or(300);
    let out = args.get(1).map(PathBuf::from);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = root.join(".venv-py/bin/python");
    let seq = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )?;
    let frame = seq.load(0)?;
    let sibling = std::env::current_exe()?.with_file_name("fixed_detector");
    let detectors = [
        ("rust", vec![sibling.display().to_string()], "fixed-rust"),
        (
            "serve",
            vec![
                python.display().to_string(),
                root.join("python/benchmarks/fixed_detector.py")
                    .display()
                    .to_string(),
            ],
            "fixed",
        ),
        (
            "stdlib",
            vec![
                "python3".to_string(),
                root.join("crates/vo-vision/tests/detectors/fake_detector.py")
                    .display()
                    .to_string(),
                "ok".into(),
                "0".into(),
                "fake".into(),
            ],
            "fake",
        ),
    ];
    let mut results = Vec::new();
    for (label, command, name) in detectors {
        let kind = DetectorKind::External(register(ExternalDetector::with_command(name, command))?);
        let mut fx =
            FeatureExtractor::new(kind, kind.default_descriptor(), &DetectorParams::default())?;
        let (mut transport, mut round_trip, mut keypoints) = (Vec::new(), Vec::new(), 0);
        for i in 0..pairs + 20 {
            let l = fx.extract(&frame.left)?;
            let r = fx.extract(&frame.right)?;
            let own = l.external_detector_ms.unwrap_or(0.0) + r.external_detector_ms.unwrap_or(0.0);
            let total = l.detect_ms + r.detect_ms;
            keypoints = l.keypoints.len();
            if i >= 20 {
                round_trip.push(total);
                transport.push(total - own);
            }
        }
        let row = serde_json::json!({
            "detector": label,
            "keypoints_per_image": keypoints,
            "image": format!("{}x{}", frame.left.width, frame.left.height),
            "pairs": pairs,
            "transport_ms_per_pair_median": quantile(transport.clone(), 0.5),
            "transport_ms_per_pair_p90": quantile(transport, 0.9),
            "round_trip_ms_per_pair_median": quantile(round_trip, 0.5),
        });
        println!("{row}");
        results.push(row);
    }
    if let Some(out) = out {
        std::fs::write(&out, serde_json::to_string_pretty(&results)? + "\n")?;
    }
    Ok(())
}
