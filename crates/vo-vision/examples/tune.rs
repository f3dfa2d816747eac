//! Prints the accuracy of every paper detector on a KITTI sequence for a config given as JSON
//! (`TUNE_CONFIG='{"pnp": {...}}'`): a development aid for choosing defaults.
//!
//! `cargo run --release -p vo-vision --example tune -- KITTI_ROOT` (or `TUNE_KITTI=KITTI_ROOT`),
//! sequence 06; e.g. `../shared/data/kitti` beside the checkout. `TUNE_DETECTORS=fast,gftt`
//! picks detectors, `TUNE_VERBOSE=1` prints every frame.

use vo_config::{from_json_str, DetectorKind, OdometryConfig};
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_vision::runner::{run_sequence, RunSummary};

fn main() {
    let Some(root) = std::env::args()
        .nth(1)
        .or_else(|| std::env::var("TUNE_KITTI").ok())
    else {
        eprintln!(
            "usage: tune KITTI_ROOT (or TUNE_KITTI=KITTI_ROOT): a KITTI odometry root holding \
             sequences/06 and poses/06.txt, e.g. ../shared/data/kitti"
        );
        std::process::exit(2);
    };
    let json = std::env::var("TUNE_CONFIG").unwrap_or_else(|_| "{}".into());
    let seq = KittiSequence::open(
        std::path::Path::new(&root),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap_or_else(|e| {
        eprintln!("tune: {root}: {e}");
        std::process::exit(3);
    });
    let Some(gt) = seq.ground_truth().map(<[_]>::to_vec) else {
        eprintln!("tune: {root}: sequence 06 has no ground truth (poses/06.txt)");
        std::process::exit(3);
    };
    let detectors: Vec<DetectorKind> = match std::env::var("TUNE_DETECTORS") {
        Ok(list) => list.split(',').map(|s| s.parse().unwrap()).collect(),
        Err(_) => DetectorKind::PAPER.to_vec(),
    };
    for d in detectors {
        let mut cfg: OdometryConfig = from_json_str(&json, "TUNE_CONFIG").unwrap();
        cfg.detector = d;
        let out = run_sequence(&seq, &cfg, |_, _| {}).unwrap();
        let est = &out.poses_cam0;
        let n = gt.len() - 1;
        let (mut ts, mut rs) = (0.0, 0.0);
        for i in 0..n {
            let e = (gt[i].inverse() * gt[i + 1]).inverse() * (est[i].inverse() * est[i + 1]);
            ts += e.translation.vector.norm();
            rs += e.rotation.angle().to_degrees();
        }
        let len: f64 = gt
            .windows(2)
            .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
            .sum();
        let end = (gt[n].translation.vector - est[n].translation.vector).norm();
        let est_len: f64 = est
            .windows(2)
            .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
            .sum();
        let s = RunSummary::from_records(&out.records);
        let ape_m = vo_metrics::RunAccuracy::compute(&gt, est)
            .map(|a| a.ape_se3_rmse_m)
            .unwrap_or(f64::NAN);
        if std::env::var("TUNE_VERBOSE").is_ok() {
            for i in 0..n {
                let g = gt[i].inverse() * gt[i + 1];
                let p = est[i].inverse() * est[i + 1];
                let e = g.inverse() * p;
                println!(
                    "  {i:>3} gt {:.4} est {:.4} err {:+.4} {:+.4} {:+.4} rot {:.4}",
                    g.translation.vector.norm(),
                    p.translation.vector.norm(),
                    e.translation.x,
                    e.translation.y,
                    e.translation.z,
                    e.rotation.angle().to_degrees()
                );
            }
        }
        let mut bias = nalgebra::Vector3::zeros();
        for i in 0..n {
            let e = (gt[i].inverse() * gt[i + 1]).inverse() * (est[i].inverse() * est[i + 1]);
            bias += e.translation.vector / n as f64;
        }
        println!(
            "  path est/gt = {:.4}  mean error vector (cm) {:+.2} {:+.2} {:+.2}",
            est_len / len,
            bias.x * 100.0,
            bias.y * 100.0,
            bias.z * 100.0
        );
        println!(
            "{d:>5}: rel t {:.2} cm  rel r {:.4} deg  end {:.2} %  APE {:.3} m  lost {}  kp {:.0} stereo {:.0} temporal {:.0} inl {:.0}  {:.1} ms",
            100.0 * ts / n as f64, rs / n as f64, 100.0 * end / len, ape_m, s.lost_frames, s.mean_keypoints_left, s.mean_stereo_matches, s.mean_temporal_matches, s.mean_pnp_inliers, s.median_frame_ms
        );
    }
}
