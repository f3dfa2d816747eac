//! Measurements behind the learnt-offset tests (docs/odometry.md, Learnt disparity offset), on
//! vo-synth's rigs of tests/it/disparity_offset.rs:
//!
//! ```sh
//! cargo run --release -p vo-vision --example offset_statistics -- renderings
//! cargo run --release -p vo-vision --example offset_statistics -- road
//! ```
//!
//! `renderings`: frame 10's learnt offset and the APE over several renderings (seeds) of each
//! rig; `road`: stereo matches on the road against their exact disparity. The environment
//! variables `OFFSET_STATS_SEEDS`, `OFFSET_STATS_RIGS` and `OFFSET_STATS_DETECTORS` choose
//! what runs (comma-separated).

#[path = "../tests/it/common/mod.rs"]
mod common;

use std::time::Instant;

use common::offset_rigs::{colour_rig_config, rig_config, run, CONVERGED_BY_FRAME, INJECTED_PX};
use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::CameraPair;
use vo_synth::SynthConfig;

fn main() {
    match std::env::args().nth(1).as_deref() {
        Some("renderings") => offset_statistics_over_renderings(),
        Some("road") => road_disparities_against_the_exact_ones(),
        _ => {
            eprintln!("usage: offset_statistics renderings|road");
            std::process::exit(2);
        }
    }
}

/// Comma-separated values of an environment variable of the measurement aids, or `default`.
fn env_list<T: std::str::FromStr>(name: &str, default: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    std::env::var(name)
        .unwrap_or_else(|_| default.to_string())
        .split(',')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect()
}

/// Mean and sample standard deviation.
fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

/// `renderings` (docs/odometry.md, Learnt disparity offset): the offset tests' runs over several
/// renderings of the route (`OFFSET_STATS_SEEDS`, default 0,1,2,3,4: `SynthConfig.seed`, which
/// varies the world and the noise), for the rigs in `OFFSET_STATS_RIGS` (gray,colour) and the
/// detectors in `OFFSET_STATS_DETECTORS`. One `ROW` line per run, then per rig, detector and
/// injected offset the statistics over the renderings: frame 10's offset error (mean ± sd,
/// and over the same rendering's error-free rig), the mean APE learnt, its ratio to the
/// error-free rig's mean APE, and the mean APE with the offset configured exactly. About
/// 3 minutes per rendering and rig on 2 cores (KAZE is 90 % of it).
fn offset_statistics_over_renderings() {
    let seeds: Vec<u64> = env_list("OFFSET_STATS_SEEDS", "0,1,2,3,4");
    let rigs: Vec<String> = env_list("OFFSET_STATS_RIGS", "gray,colour");
    let detectors: Vec<DetectorKind> =
        env_list("OFFSET_STATS_DETECTORS", "fast,gftt,orb,brisk,kaze");
    // (rig, detector, injected) -> per rendering: (offset at frame 10, APE learnt, APE known).
    type Key = (usize, usize, usize);
    let mut table: std::collections::BTreeMap<Key, Vec<(f64, f64, f64)>> = Default::default();
    for &seed in &seeds {
        for (r, rig) in rigs.iter().enumerate() {
            let (pair, configure): (CameraPair, fn(f64) -> SynthConfig) = match rig.as_str() {
                "gray" => (CameraPair::Gray, rig_config),
                "colour" => (CameraPair::Colour, colour_rig_config),
                other => panic!("rig {other}: gray or colour"),
            };
            let t = Instant::now();
            let dirs: Vec<_> = std::iter::once(0.0)
                .chain(INJECTED_PX)
                .map(|o| {
                    let config = SynthConfig {
                        seed,
                        ..configure(o)
                    };
                    common::render(&config, rig).0
                })
                .collect();
            eprintln!(
                "{rig} seed {seed}: rendered in {:.1} s",
                t.elapsed().as_secs_f64()
            );
            for (d, &detector) in detectors.iter().enumerate() {
                for (i, (offset, dir)) in std::iter::once(0.0)
                    .chain(INJECTED_PX)
                    .zip(&dirs)
                    .enumerate()
                {
                    let learnt = run(dir.path(), pair, detector, None);
                    let known = if i == 0 {
                        f64::NAN
                    } else {
                        run(dir.path(), pair, detector, Some(offset)).ape_m
                    };
                    let at_ten = learnt.offsets[CONVERGED_BY_FRAME];
                    eprintln!(
                        "ROW\t{rig}\t{seed}\t{detector}\t{offset:.1}\t{at_ten:.5}\t{:.6}\t{known:.6}",
                        learnt.ape_m
                    );
                    table
                        .entry((r, d, i))
                        .or_default()
                        .push((at_ten, learnt.ape_m, known));
                }
            }
        }
    }
    eprintln!(
        "\nover {} renderings (seeds {seeds:?}): rig detector injected | frame-10 offset error mean ± sd [min, max] | over the error-free rig's: mean ± sd | APE learnt mean ± sd | ratio of mean APEs to error-free | APE offset known (mean)",
        seeds.len()
    );
    for ((r, d, i), runs) in &table {
        let injected = if *i == 0 { 0.0 } else { INJECTED_PX[i - 1] };
        let free = &table[&(*r, *d, 0)];
        let errors: Vec<f64> = runs.iter().map(|x| x.0 - injected).collect();
        let over_free: Vec<f64> = runs
            .iter()
            .zip(free)
            .map(|(x, f)| x.0 - injected - f.0)
            .collect();
        let apes: Vec<f64> = runs.iter().map(|x| x.1).collect();
        let (e, e_sd) = mean_sd(&errors);
        let (o, o_sd) = mean_sd(&over_free);
        let (a, a_sd) = mean_sd(&apes);
        let (f, _) = mean_sd(&free.iter().map(|x| x.1).collect::<Vec<_>>());
        let (k, _) = mean_sd(&runs.iter().map(|x| x.2).collect::<Vec<_>>());
        let lo = errors.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = errors.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        eprintln!(
            "{} {:>5} {injected:.1} px | {e:+.3} ± {e_sd:.3} [{lo:+.3}, {hi:+.3}] | {o:+.3} ± {o_sd:.3} | {:.1} ± {:.1} mm | {:.2} | {:.1} mm",
            rigs[*r],
            detectors[*d],
            a * 1e3,
            a_sd * 1e3,
            a / f,
            k * 1e3
        );
    }
}

/// `road`: each stereo match on the road against its exact disparity. A point on the
/// flat road seen at row v has disparity B·(v − cy)/h (h: the cameras' height); the matched
/// patch is centred on the keypoint's nearest row. Runs with the offset neither learnt nor
/// configured, on the error-free rig (`OFFSET_STATS_SEEDS`, default 0; `OFFSET_STATS_RIGS`,
/// `OFFSET_STATS_DETECTORS`); one `GROUND` line per point on stderr, then per detector the
/// mean error of those within a pixel of the exact disparity.
fn road_disparities_against_the_exact_ones() {
    use vo_dataset::{FrameSelection, KittiSequence, StereoDataset, StereoFrame};
    use vo_vision::runner::run_sequence_viewed;
    use vo_vision::{FrameRecord, FrameView};
    let seeds: Vec<u64> = env_list("OFFSET_STATS_SEEDS", "0");
    let detectors: Vec<DetectorKind> =
        env_list("OFFSET_STATS_DETECTORS", "fast,gftt,orb,brisk,kaze");
    let rigs: Vec<String> = env_list("OFFSET_STATS_RIGS", "gray,colour");
    for seed in seeds {
        for rig in &rigs {
            let rig = rig.as_str();
            let (pair, config) = match rig {
                "gray" => (CameraPair::Gray, rig_config(0.0)),
                "colour" => (CameraPair::Colour, colour_rig_config(0.0)),
                other => panic!("rig {other}"),
            };
            let config = SynthConfig { seed, ..config };
            let h = config.camera.height_above_road;
            let (dir, _) = common::render(&config, rig);
            let seq =
                KittiSequence::open(dir.path(), "00", pair, FrameSelection::default()).unwrap();
            let cam = seq.rig().camera;
            let baseline = seq.rig().baseline;
            for &detector in &detectors {
                let mut odometry = OdometryConfig::with_detector(detector);
                odometry.stereo.estimate_disparity_offset = false;
                // (column, measured − exact disparity) of each road point.
                let mut errors: Vec<(f64, f64)> = Vec::new();
                let mut viewer = |frame: &StereoFrame, _: &FrameRecord, view: &FrameView| {
                    for p in &view.points_camera {
                        let d = cam.fx * baseline / p.z;
                        let v = cam.cy + cam.fy * p.y / p.z;
                        let u = cam.cx + cam.fx * p.x / p.z;
                        // On the road (within 3 cm of it), nearer than 30 m.
                        if (p.y - h).abs() < 0.03 && p.z < 30.0 {
                            let exact = baseline * (v.round() - cam.cy) / h * cam.fx / cam.fy;
                            eprintln!(
                                "GROUND\t{rig}\t{seed}\t{detector}\t{}\t{u:.3}\t{v:.3}\t{d:.4}\t{exact:.4}",
                                frame.frame
                            );
                            // Beyond a pixel: a mismatch, or not the road.
                            if (d - exact).abs() < 1.0 {
                                errors.push((u, d - exact));
                            }
                        }
                    }
                    Ok(())
                };
                run_sequence_viewed(
                    &seq,
                    &odometry,
                    None,
                    0,
                    |_, _| {},
                    |_| Ok(()),
                    Some(&mut viewer),
                )
                .unwrap();
                let third = f64::from(seq.rig().width) / 3.0;
                let all: Vec<f64> = errors.iter().map(|e| e.1).collect();
                let centre: Vec<f64> = errors
                    .iter()
                    .filter(|e| (third..2.0 * third).contains(&e.0))
                    .map(|e| e.1)
                    .collect();
                let (m, sd) = mean_sd(&all);
                let (c, _) = mean_sd(&centre);
                eprintln!(
                    "{rig} seed {seed} {detector:>5}: {} road points, disparity error {m:+.3} ± {sd:.3} px (middle third of the columns: {c:+.3} px, {} points)",
                    all.len(),
                    centre.len()
                );
            }
        }
    }
}
