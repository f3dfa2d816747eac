//! The learnt disparity offset on rigs with a known rectification error (issue 23): vo-synth
//! renders the right camera with its principal point moved by 0.1, 0.2 and 0.3 px while
//! `calib.txt` stays nominal, and the odometry must find the offset within 0.03 px by frame 10
//! over what it learns on the error-free rig of the same rendering (whose apparent offset of
//! up to ±0.045 px the injected rigs share; every absolute value within ±0.06 px), and track
//! 20 frames with an APE within 1.2× of the error-free rig's (plus the spread of renderings,
//! see [`Rigs::check`]), for all five detectors. That the disparities themselves are unbiased
//! where the truth is exact is tests/it/stereo_disparity.rs's.
//!
//! The same on the colour rig (KITTI's colour pair through vo-synth's Bayer sensor model).
//!
//! Rendering: 2×2 supersampling. With one sample per pixel, edges are point-sampled and the
//! disparities carry an aliasing bias of about −0.03 px (FAST) to −0.05 px (ORB) of their own
//! (the error-free rig learns that much); at 2×2 it is below 0.01 px, so what the test measures
//! is the estimator, not the renderer.

use crate::common;

use std::time::Instant;

use crate::common::offset_rigs::{
    colour_rig_config, rig_config, run, CONVERGED_BY_FRAME, FRAMES, INJECTED_PX,
};
use vo_config::DetectorKind;
use vo_dataset::CameraPair;
use vo_synth::SynthConfig;

/// How far frame 10's offset may be from the injected one, measured over the error-free rig's
/// learnt value (the rendering's own apparent offset, below, which the injected rigs share).
const OFFSET_TOLERANCE_PX: f64 = 0.03;
/// On the error-free rig the odometry learns an apparent offset of the rendering's own: on
/// this rendering (seed 0) ORB and BRISK about −0.04 px on the gray sensor, while on
/// fronto-parallel walls their disparities are unbiased to 0.01 px (tests/it/stereo_disparity.rs).
/// Over five renderings it spreads by 0.01–0.03 px (KAZE 0.04–0.08) about means within
/// ±0.04 px, alike on both sensors (docs/odometry.md, Learnt disparity offset). It must stay this small, and each
/// injected rig's absolute value within this of the injected offset.
const ERROR_FREE_TOLERANCE_PX: f64 = 0.06;
const APE_RATIO_BOUND: f64 = 1.2;
/// Added to the APE bound: the spread of a 20-frame APE of a few millimetres between
/// renderings of the same route (error-free rig against an injected rig with the offset known
/// exactly: up to 3 mm). Not learning a 0.1 px offset costs 25 mm (FAST), far beyond it.
const APE_SPREAD_M: f64 = 0.005;

/// The rigs of a test (error-free, then the injected offsets), rendered once per test binary
/// and shared by the detectors' tests.
pub struct Rigs {
    pub pair: CameraPair,
    pub label: &'static str,
    dirs: Vec<(f64, tempfile::TempDir)>,
}

impl Rigs {
    pub fn render(
        configure: impl Fn(f64) -> SynthConfig,
        pair: CameraPair,
        label: &'static str,
        injected: &[f64],
    ) -> Self {
        let t = Instant::now();
        let dirs: Vec<_> = std::iter::once(0.0)
            .chain(injected.iter().copied())
            .map(|offset| (offset, common::render(&configure(offset), label).0))
            .collect();
        eprintln!(
            "{label}: rendered {} × {FRAMES} frames in {:.1} s",
            dirs.len(),
            t.elapsed().as_secs_f64()
        );
        Self { pair, label, dirs }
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
            if (recovered - injected).abs() > OFFSET_TOLERANCE_PX
                || error.abs() > ERROR_FREE_TOLERANCE_PX
            {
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
    RIGS.get_or_init(|| Rigs::render(rig_config, CameraPair::Gray, "gray", &INJECTED_PX))
}

/// The quick check of README's test command: FAST, the error-free gray rig and the middle
/// injected offset (two renderings instead of four); the slow tier checks every offset.
#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): two renderings with an injected offset, 11 s (the offset-learning keys' test stays in the command)"]
fn gray_rig_offset_of_a_fifth_of_a_pixel_is_learnt_by_frame_ten_fast() {
    Rigs::render(rig_config, CameraPair::Gray, "gray", &[INJECTED_PX[1]]).check(DetectorKind::Fast);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): every injected offset"]
fn gray_rig_offsets_are_learnt_by_frame_ten_fast() {
    gray_rigs().check(DetectorKind::Fast);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn gray_rig_offsets_are_learnt_by_frame_ten_gftt() {
    gray_rigs().check(DetectorKind::Gftt);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn gray_rig_offsets_are_learnt_by_frame_ten_orb() {
    gray_rigs().check(DetectorKind::Orb);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn gray_rig_offsets_are_learnt_by_frame_ten_brisk() {
    gray_rigs().check(DetectorKind::Brisk);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn gray_rig_offsets_are_learnt_by_frame_ten_kaze() {
    gray_rigs().check(DetectorKind::Kaze);
}

fn colour_rigs() -> &'static Rigs {
    static RIGS: std::sync::OnceLock<Rigs> = std::sync::OnceLock::new();
    RIGS.get_or_init(|| {
        Rigs::render(
            colour_rig_config,
            CameraPair::Colour,
            "colour",
            &INJECTED_PX,
        )
    })
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn colour_rig_offsets_are_learnt_by_frame_ten_fast() {
    colour_rigs().check(DetectorKind::Fast);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn colour_rig_offsets_are_learnt_by_frame_ten_gftt() {
    colour_rigs().check(DetectorKind::Gftt);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn colour_rig_offsets_are_learnt_by_frame_ten_orb() {
    colour_rigs().check(DetectorKind::Orb);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn colour_rig_offsets_are_learnt_by_frame_ten_brisk() {
    colour_rigs().check(DetectorKind::Brisk);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the detector × rig matrix"]
fn colour_rig_offsets_are_learnt_by_frame_ten_kaze() {
    colour_rigs().check(DetectorKind::Kaze);
}
