//! Resources of a sweep that other tests in the library's binary must not compete with for
//! CPU (the busy-loop CPU test): the synthetic-dataset cache and the peak-memory reset (which
//! runs alone in a child process: the other integration tests share this one).

use vo_config::{SynthRoute, SyntheticSpec};
use vo_harness::synthetic::{ensure_rendered, STAMP_FILE};
use vo_harness::sysstat::{peak_memory_mb, reset_peak_memory};

#[test]
fn renders_once_and_re_renders_when_the_stamp_differs() {
    let dir = tempfile::tempdir().unwrap();
    let spec = SyntheticSpec {
        route: SynthRoute::Straight,
        frames: Some(2),
        seed: 3,
        moving_objects: false,
    };
    let (rendered, stamp) = ensure_rendered(&spec, dir.path(), "00", false).unwrap();
    assert!(rendered);
    assert!(stamp.contains("frame 0 fnv1a64"), "{stamp}");
    let poses = std::fs::read_to_string(dir.path().join("poses/00.txt")).unwrap();
    assert_eq!(poses.lines().count(), 2);
    assert_eq!(
        ensure_rendered(&spec, dir.path(), "00", false).unwrap(),
        (false, stamp.clone())
    );
    // Another seed is another rendering: the stamp changes and the images are redone.
    let other = SyntheticSpec { seed: 4, ..spec };
    let (rendered, other_stamp) = ensure_rendered(&other, dir.path(), "00", false).unwrap();
    assert!(rendered);
    assert_ne!(other_stamp, stamp);
    // So is one with moving objects; a spec without the key has none (and does not write it).
    let traffic = SyntheticSpec {
        moving_objects: true,
        ..other.clone()
    };
    assert!(vo_harness::synthetic::synth_config(&traffic).moving_objects);
    let (rendered, traffic_stamp) = ensure_rendered(&traffic, dir.path(), "00", false).unwrap();
    assert!(rendered);
    assert_ne!(traffic_stamp, other_stamp);
    let written = serde_json::to_string(&other).unwrap();
    assert!(!written.contains("moving_objects"), "{written}");
    let read: SyntheticSpec = serde_json::from_str(&written).unwrap();
    assert!(!read.moving_objects);
    assert!(ensure_rendered(&other, dir.path(), "00", false).unwrap().0);
    // A stale stamp (e.g. written by another renderer) is not trusted.
    std::fs::write(dir.path().join(STAMP_FILE), "old renderer").unwrap();
    assert!(ensure_rendered(&other, dir.path(), "00", false).unwrap().0);
}

#[test]
fn a_sweep_can_render_the_highway() {
    let spec: SyntheticSpec = serde_json::from_str(r#"{"route": "highway", "frames": 2}"#).unwrap();
    assert_eq!(spec.route, SynthRoute::Highway);
    let config = vo_harness::synthetic::synth_config(&spec);
    assert_eq!(config.route, vo_synth::Route::Highway);
    let dir = tempfile::tempdir().unwrap();
    ensure_rendered(&spec, dir.path(), "00", false).unwrap();
    // The highway's own speed: 27 m/s at 10 Hz is 2.7 m between the two frames' positions.
    let poses = std::fs::read_to_string(dir.path().join("poses/00.txt")).unwrap();
    let second: Vec<f64> = poses
        .lines()
        .nth(1)
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let travelled = (second[3].powi(2) + second[7].powi(2) + second[11].powi(2)).sqrt();
    assert!((travelled - 2.7).abs() < 0.05, "{travelled} m in one frame");
}

/// Set in the child process that runs the peak-memory test alone.
const ALONE: &str = "VO_HARNESS_TEST_PEAK_MEMORY_ALONE";

#[test]
fn peak_memory_resets_to_the_current_size() {
    // The peak is the whole process's, and this binary's other tests allocate (and reset it)
    // beside this one: the test runs alone, in a child process of this test binary.
    if std::env::var_os(ALONE).is_none() {
        let name = "synthetic_and_memory::peak_memory_resets_to_the_current_size";
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", name, "--test-threads", "1", "--nocapture"])
            .env(ALONE, "1")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stdout}{stderr}");
        assert!(
            stdout.contains("1 passed"),
            "the child ran no test: {stdout}"
        );
        eprint!("{stderr}");
        return;
    }
    if !reset_peak_memory() {
        eprintln!("NOTE: /proc/self/clear_refs is not writable here; reset not tested");
        return;
    }
    // Touch 200 MB, free it, reset: the peak falls back below what it was.
    let big = vec![1u8; 200 << 20];
    std::hint::black_box(&big);
    let with_big = peak_memory_mb().unwrap();
    drop(big);
    assert!(reset_peak_memory());
    let after = peak_memory_mb().unwrap();
    assert!(after < with_big - 100.0, "{after} vs {with_big}");
}
