//! The learnt disparity offset on rigs with a known rectification error (issue 23): vo-synth
//! renders the right camera with its principal point moved by 0.1, 0.2 and 0.3 px while
//! `calib.txt` stays nominal, and the odometry must find the offset within 0.03 px by frame 10
//! (on the colour rig: over what it learns on the error-free rig of the same rendering, whose
//! apparent offset of up to −0.04 px the injected rigs share; every bias and error within
//! ±0.06 px)
//! and track 20 frames with an APE within 1.2× of the error-free rig's (plus the spread of
//! renderings, see [`Rigs::check`]), for all five detectors.
//!
//! The same on the colour rig (KITTI's colour pair through vo-synth's Bayer sensor model).
//!
//! Rendering: 2×2 supersampling. With one sample per pixel, edges are point-sampled and the
//! disparities carry an aliasing bias of about −0.03 px (FAST) to −0.05 px (ORB) of their own
//! (the error-free rig learns that much); at 2×2 it is below 0.01 px, so what the test measures
//! is the estimator, not the renderer.

mod common;

use std::path::Path;
use std::time::Instant;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::CameraPair;
use vo_metrics::{align, ape, AlignMode};
use vo_synth::{RigError, Route, SynthConfig};

const FRAMES: usize = 20;
/// The frame whose record must carry the recovered offset.
const CONVERGED_BY_FRAME: usize = 10;
/// How far frame 10's offset may be from the injected one: on the gray rig the learnt value
/// itself, on the colour rig the learnt value over the error-free rig's (the rendering's own
/// apparent offset, below, is in both).
const OFFSET_TOLERANCE_PX: f64 = 0.03;
/// On the error-free rig the odometry learns an apparent offset of the rendering's own: on
/// this rendering (seed 0) ORB and KAZE about −0.04 px on the gray sensor, FAST, GFTT, ORB
/// and KAZE −0.02…−0.04 px on the colour one. Over five renderings it spreads by 0.015–0.04 px
/// (KAZE 0.08) about means within ±0.035 px, alike on both sensors (docs/odometry.md, Learnt
/// disparity offset). It must stay this small, and each injected rig's absolute value
/// within this of the injected offset.
const ERROR_FREE_TOLERANCE_PX: f64 = 0.06;
const APE_RATIO_BOUND: f64 = 1.2;
/// Added to the APE bound: the spread of a 20-frame APE of a few millimetres between
/// renderings of the same route (error-free rig against an injected rig with the offset known
/// exactly: up to 3 mm). Not learning a 0.1 px offset costs 25 mm (FAST), far beyond it.
const APE_SPREAD_M: f64 = 0.005;
const INJECTED_PX: [f64; 3] = [0.1, 0.2, 0.3];

/// The synthesis of one rig: the straight route at KITTI's rig and speed.
pub fn rig_config(offset_px: f64) -> SynthConfig {
    SynthConfig {
        frames: Some(FRAMES),
        route: Route::Straight,
        supersampling: 2,
        rig_error: RigError {
            disparity_offset_px: offset_px,
            ..RigError::default()
        },
        ..SynthConfig::default()
    }
}

/// One run: the learnt offset each frame used, and the APE (SE(3) aligned, m).
struct Run {
    offsets: Vec<f64>,
    ape_m: f64,
}

/// Runs `detector` on the sequence at `root`; with `known_offset_px`, the offset is configured
/// (`stereo.disparity_offset_px`) and not learnt: the ideal the learnt offset is measured
/// against.
fn run(root: &Path, pair: CameraPair, detector: DetectorKind, known_offset_px: Option<f64>) -> Run {
    let mut config = OdometryConfig::with_detector(detector);
    if let Some(offset) = known_offset_px {
        config.stereo.disparity_offset_px = offset;
        config.stereo.estimate_disparity_offset = false;
    }
    let common::Tracked { out, gt, .. } = common::track(root, pair, &config, &detector.to_string());
    let alignment = align(&out.poses_cam0, &gt, AlignMode::Se3, None).unwrap();
    let ape = ape(&gt, &alignment.apply(&out.poses_cam0)).unwrap();
    Run {
        offsets: out.records.iter().map(|r| r.disparity_offset_px).collect(),
        ape_m: ape.translation_m.rmse,
    }
}

/// The four rigs of a test (error-free, then the injected offsets), rendered once per test
/// binary and shared by the detectors' tests.
pub struct Rigs {
    pub pair: CameraPair,
    /// Measure the injected offset over the error-free rig's learnt value (the rendering's own
    /// apparent offset, which the injected rigs share) instead of from zero.
    pub over_error_free: bool,
    pub label: &'static str,
    dirs: Vec<(f64, tempfile::TempDir)>,
}

impl Rigs {
    pub fn render(
        configure: impl Fn(f64) -> SynthConfig,
        pair: CameraPair,
        label: &'static str,
    ) -> Self {
        let t = Instant::now();
        let dirs = std::iter::once(0.0)
            .chain(INJECTED_PX)
            .map(|offset| (offset, common::render(&configure(offset), label).0))
            .collect();
        eprintln!(
            "{label}: rendered 4 × {FRAMES} frames in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        Self {
            pair,
            over_error_free: pair == CameraPair::Colour,
            label,
            dirs,
        }
    }

    /// Checks one detector on every rig: the offset each injected rig shows at frame 10, the
    /// error-free rig's (it must not learn noise), and the APE of every injected rig: at most
    /// 1.2× the larger of the error-free rig's and the same rig's with the offset known
    /// exactly, plus [`APE_SPREAD_M`]. The plain ratio to the error-free APE is printed; it is
    /// not asserted at 1.2× alone because the realisation (the right image rendered 0.1 px
    /// elsewhere, the offset known exactly) moves a 20-frame APE of a few millimetres by up
    /// to 1.5× (docs/odometry.md, Learnt disparity offset).
    pub fn check(&self, detector: DetectorKind) {
        let label = self.label;
        let t = Instant::now();
        let free = run(self.dirs[0].1.path(), self.pair, detector, None);
        let mut line = format!(
            "{label} {detector:>5}: error-free offset {:+.3} px at frame {CONVERGED_BY_FRAME}, APE {:.4} m",
            free.offsets[CONVERGED_BY_FRAME], free.ape_m
        );
        let mut failures = Vec::new();
        if free.offsets[CONVERGED_BY_FRAME].abs() > ERROR_FREE_TOLERANCE_PX {
            failures.push(format!(
                "error-free rig: offset {:+.3} px (offsets {:.3?})",
                free.offsets[CONVERGED_BY_FRAME], free.offsets
            ));
        }
        for (injected, dir) in &self.dirs[1..] {
            let learnt = run(dir.path(), self.pair, detector, None);
            let known = run(dir.path(), self.pair, detector, Some(*injected));
            let error = learnt.offsets[CONVERGED_BY_FRAME] - injected;
            let recovered = learnt.offsets[CONVERGED_BY_FRAME] - free.offsets[CONVERGED_BY_FRAME];
            let to_known = learnt.ape_m / known.ape_m;
            let to_free = learnt.ape_m / free.ape_m;
            line += &format!(
                " | {injected:.1} px: error {error:+.3} px (to error-free {:+.3}), APE {:.4} m ({to_free:.2}× error-free, {to_known:.2}× known offset {:.4} m)",
                recovered - injected, learnt.ape_m, known.ape_m
            );
            let measured_error = if self.over_error_free {
                recovered - injected
            } else {
                error
            };
            if measured_error.abs() > OFFSET_TOLERANCE_PX || error.abs() > ERROR_FREE_TOLERANCE_PX {
                failures.push(format!(
                    "{injected} px: offset {:.3} px at frame {CONVERGED_BY_FRAME}, {recovered:.3} px above the error-free rig's (offsets {:.3?})",
                    learnt.offsets[CONVERGED_BY_FRAME], learnt.offsets
                ));
            }
            let bound = APE_RATIO_BOUND * free.ape_m.max(known.ape_m) + APE_SPREAD_M;
            if learnt.ape_m > bound {
                failures.push(format!(
                    "{injected} px: APE {:.4} m is beyond {bound:.4} m (error-free {:.4} m, offset known {:.4} m)",
                    learnt.ape_m, free.ape_m, known.ape_m
                ));
            }
        }
        eprintln!("{line} ({:.1} s)", t.elapsed().as_secs_f64());
        assert!(failures.is_empty(), "{label} {detector}: {failures:#?}");
    }
}

fn gray_rigs() -> &'static Rigs {
    static RIGS: std::sync::OnceLock<Rigs> = std::sync::OnceLock::new();
    RIGS.get_or_init(|| Rigs::render(rig_config, CameraPair::Gray, "gray"))
}

#[test]
fn gray_rig_offsets_are_learnt_by_frame_ten_fast() {
    gray_rigs().check(DetectorKind::Fast);
}

#[test]
fn gray_rig_offsets_are_learnt_by_frame_ten_gftt() {
    gray_rigs().check(DetectorKind::Gftt);
}

#[test]
fn gray_rig_offsets_are_learnt_by_frame_ten_orb() {
    gray_rigs().check(DetectorKind::Orb);
}

#[test]
fn gray_rig_offsets_are_learnt_by_frame_ten_brisk() {
    gray_rigs().check(DetectorKind::Brisk);
}

#[test]
fn gray_rig_offsets_are_learnt_by_frame_ten_kaze() {
    gray_rigs().check(DetectorKind::Kaze);
}

/// The colour rig: KITTI's colour pair (camera 2 beside camera 0, 0.5323 m baseline) through
/// the Bayer colour sensor, read as gray by the reader.
pub fn colour_rig_config(offset_px: f64) -> SynthConfig {
    SynthConfig {
        pair: CameraPair::Colour,
        ..rig_config(offset_px)
    }
}

fn colour_rigs() -> &'static Rigs {
    static RIGS: std::sync::OnceLock<Rigs> = std::sync::OnceLock::new();
    RIGS.get_or_init(|| Rigs::render(colour_rig_config, CameraPair::Colour, "colour"))
}

#[test]
fn colour_rig_offsets_are_learnt_by_frame_ten_fast() {
    colour_rigs().check(DetectorKind::Fast);
}

#[test]
fn colour_rig_offsets_are_learnt_by_frame_ten_gftt() {
    colour_rigs().check(DetectorKind::Gftt);
}

#[test]
fn colour_rig_offsets_are_learnt_by_frame_ten_orb() {
    colour_rigs().check(DetectorKind::Orb);
}

#[test]
fn colour_rig_offsets_are_learnt_by_frame_ten_brisk() {
    colour_rigs().check(DetectorKind::Brisk);
}

#[test]
fn colour_rig_offsets_are_learnt_by_frame_ten_kaze() {
    colour_rigs().check(DetectorKind::Kaze);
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

/// Measurement aid (docs/odometry.md, Learnt disparity offset): this test's runs over several
/// renderings of the route (`OFFSET_STATS_SEEDS`, default 0,1,2,3,4: `SynthConfig.seed`, which
/// varies the world and the noise), for the rigs in `OFFSET_STATS_RIGS` (gray,colour) and the
/// detectors in `OFFSET_STATS_DETECTORS`. One `ROW` line per run, then per rig, detector and
/// injected offset the statistics over the renderings: frame 10's offset error (mean ± sd,
/// and over the same rendering's error-free rig), the mean APE learnt, its ratio to the
/// error-free rig's mean APE, and the mean APE with the offset configured exactly. About
/// 3 minutes per rendering and rig on 2 cores (KAZE is 90 % of it).
#[test]
#[ignore]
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

/// Measurement aid: each stereo match on the road against its exact disparity. A point on the
/// flat road seen at row v has disparity B·(v − cy)/h (h: the cameras' height); the matched
/// patch is centred on the keypoint's nearest row. Runs with the offset neither learnt nor
/// configured, on the error-free rig (`OFFSET_STATS_SEEDS`, default 0; `OFFSET_STATS_RIGS`,
/// `OFFSET_STATS_DETECTORS`); one `GROUND` line per point on stderr, then per detector the
/// mean error of those within a pixel of the exact disparity.
#[test]
#[ignore]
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
