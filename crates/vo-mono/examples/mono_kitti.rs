//! Runs the monocular pipeline on a KITTI sequence and prints the accuracy per detection
//! interval: `cargo run --release -p vo-mono --example mono_kitti -- ROOT [SEQ] [CONFIG.json]`.

use vo_config::MonoConfig;
use vo_dataset::{FrameSelection, LeftCamera};
use vo_metrics::{align, ape, rpe, AlignMode, Delta};
use vo_mono::{run_mono, MonoSequence, MonoSummary};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let root = args
        .get(1)
        .ok_or("usage: mono_kitti ROOT [SEQ] [CONFIG.json]")?;
    let seq_name = args.get(2).map_or("06", String::as_str);
    let base: MonoConfig = match args.get(3) {
        Some(p) => vo_config::from_json_str(&std::fs::read_to_string(p)?, p)?,
        None => MonoConfig::default(),
    };
    vo_vision::set_threads(1)?;
    let seq = MonoSequence::kitti(
        root.as_ref(),
        seq_name,
        LeftCamera::Gray,
        FrameSelection::default(),
    )?;
    let gt = seq.ground_truth().ok_or("no ground truth")?;
    for gt_scale in [false, true] {
        for interval in [1, 3, 5] {
            let mut config = base.clone();
            config.candidates.detection_interval = interval;
            let out = run_mono(&seq, &config, gt_scale, |_, _| {})?;
            let a = align(&out.poses, gt, AlignMode::Sim3, None)?;
            let e = ape(gt, &a.apply(&out.poses))?;
            let r = rpe(gt, &out.poses, Delta::Frames(1))?;
            let s = MonoSummary::new(&out, &config, gt_scale);
            println!(
                "interval {interval} gt_scale {gt_scale}: APE Sim(3) rmse {:.3} m (scale {:.3}), rot {:.4} deg/frame, {:.0} ms/frame, {} bootstraps, {} lost, {:.0} landmarks",
                e.translation_m.rmse,
                a.scale,
                r.rotation_deg.map_or(f64::NAN, |s| s.mean),
                s.mean_frame_ms,
                s.bootstraps,
                s.lost_frames,
                s.mean_tracked_landmarks
            );
            if std::env::var_os("MONO_VERBOSE").is_some() && interval == 1 && !gt_scale {
                for (i, (p, g)) in a.apply(&out.poses).iter().zip(gt).enumerate() {
                    let rec = &out.records[i];
                    println!(
                        "  {i:3} err {:.3} m  lm {} inl {} cand {} new {}",
                        (p.translation.vector - g.translation.vector).norm(),
                        rec.tracked_landmarks,
                        rec.pnp_inliers,
                        rec.candidates,
                        rec.new_landmarks
                    );
                }
            }
        }
        if std::env::var_os("MONO_QUICK").is_some() {
            break;
        }
    }
    Ok(())
}
