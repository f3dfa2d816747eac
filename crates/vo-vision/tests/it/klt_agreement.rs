//! The plain-Rust Lucas–Kanade (`klt::refine_matches`) against OpenCV's `calcOpticalFlowPyrLK`
//! at one pyramid level with the same window, criteria and thresholds, on the real KITTI 06
//! frames the project carries: GFTT corners of frame k, started one pixel off (a detector's
//! quantisation), tracked into frame k + 1. Their speeds: `cargo bench -p vo-benches --bench klt`.

use crate::klt_cases::{cases, opencv_lk};
use vo_config::KltRefinementParams;
use vo_vision::klt::refine_matches;

#[test]
fn agrees_with_opencv_on_real_frames() {
    let mut differences = Vec::new();
    let (mut both, mut only_ours, mut only_opencv) = (0usize, 0usize, 0usize);
    for case in cases() {
        let ours = refine_matches(
            &case.reference,
            &case.current,
            &case.points,
            &case.guesses,
            &KltRefinementParams::default(),
        )
        .unwrap();
        let theirs = opencv_lk(&case.reference, &case.current, &case.points, &case.guesses);
        for (a, b) in ours.iter().zip(&theirs) {
            match (a, b) {
                (Some(a), Some(b)) => {
                    both += 1;
                    differences.push((a - b).norm());
                }
                (Some(_), None) => only_ours += 1,
                (None, Some(_)) => only_opencv += 1,
                (None, None) => {}
            }
        }
    }
    differences.sort_by(f64::total_cmp);
    let quantile = |q: f64| differences[((differences.len() - 1) as f64 * q) as usize];
    eprintln!(
        "{both} tracked by both ({only_ours} only by ours, {only_opencv} only by OpenCV); \
         |ours - OpenCV| median {:.4} px, 90 % {:.4} px, 99 % {:.4} px",
        quantile(0.5),
        quantile(0.9),
        quantile(0.99)
    );
    assert!(both > 5_000, "{both}");
    // The two differ in fixed- versus floating-point arithmetic and in border handling (OpenCV
    // replicates the border; this one refuses windows that leave the image).
    assert!(quantile(0.5) < 0.01, "median {}", quantile(0.5));
    assert!(quantile(0.9) < 0.05, "90 % {}", quantile(0.9));
    let disagree = (only_ours + only_opencv) as f64 / both as f64;
    assert!(disagree < 0.02, "{only_ours} + {only_opencv} of {both}");
}
