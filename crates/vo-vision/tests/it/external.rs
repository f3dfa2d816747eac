//! The external-detector protocol against a stdlib-only Python detector
//! (`tests/detectors/fake_detector.py`) that answers a fixed grid, or misbehaves on purpose:
//! every fault gives an error naming the detector, its command, the image and what was wrong,
//! and leaves no process behind.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use vo_config::{
    register, DescriptorKind, DetectorKind, DetectorParams, ExternalDescriptor,
    ExternalDescriptorKind, ExternalDetector,
};
use vo_dataset::GrayImage;
use vo_vision::{Descriptors, FeatureExtractor};

fn fake_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/detectors/fake_detector.py")
}

/// Registers the fake detector in `mode` under a name of its own (one name, one command).
fn fake(
    name: &str,
    mode: &str,
    after: u32,
    tweak: impl FnOnce(&mut ExternalDetector),
) -> DetectorKind {
    let mut spec = ExternalDetector::with_command(
        name,
        vec![
            "python3".into(),
            fake_script().display().to_string(),
            mode.into(),
            after.to_string(),
            name.into(),
        ],
    );
    tweak(&mut spec);
    DetectorKind::External(register(spec).unwrap())
}

fn extractor(kind: DetectorKind) -> Result<FeatureExtractor, vo_vision::VisionError> {
    FeatureExtractor::new(kind, kind.default_descriptor(), &DetectorParams::default())
}

fn image() -> GrayImage {
    GrayImage {
        width: 64,
        height: 48,
        data: (0..64 * 48).map(|i| (i % 251) as u8).collect(),
    }
}

fn alive(pid: u32) -> bool {
    // A zombie is dead for this purpose: it runs nothing. The state follows the command's
    // closing parenthesis (a command may hold spaces).
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s[s.rfind(')').map_or(0, |i| i + 2)..].starts_with('Z'))
        .unwrap_or(false)
}

fn gone_within(pid: u32, limit: Duration) -> bool {
    let until = Instant::now() + limit;
    while Instant::now() < until {
        if !alive(pid) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    !alive(pid)
}

#[test]
fn a_detector_answers_checked_keypoints_and_its_process_is_kept_for_the_next_job() {
    let kind = fake("proto-ok", "ok", 0, |_| {});
    let mut fx = extractor(kind).unwrap();
    let pid = fx.external_process_id().unwrap();
    let e = fx.extract(&image()).unwrap();
    // The fake's grid: x in 8, 24, 40 and y in 8, 24 (step 16, 8 px from the border).
    assert_eq!(e.keypoints.len(), 6);
    assert_eq!((e.keypoints[4].x, e.keypoints[4].y), (24.0, 24.0));
    assert_eq!(e.keypoints[0].size, 7.0);
    match &e.descriptors {
        Descriptors::Binary {
            data,
            bytes_per_row,
        } => {
            assert_eq!(*bytes_per_row, 32);
            assert_eq!(data[32 + 1], 8); // row 1, byte 1: (1·7 + 1) & 0xFF
        }
        other => panic!("binary descriptors expected, got {other:?}"),
    }
    assert_eq!(e.external_detector_ms, Some(0.0));
    assert!(
        kind.default_descriptor().is_binary(),
        "the handshake's kind is learnt"
    );
    drop(fx);
    // The next job of this thread takes the same process.
    let mut again = extractor(kind).unwrap();
    assert_eq!(again.external_process_id(), Some(pid));
    assert_eq!(again.extract(&image()).unwrap().keypoints.len(), 6);
    drop(again);
    vo_vision::external::stop_idle();
    assert!(
        gone_within(pid, Duration::from_secs(3)),
        "the stopped detector {pid} still runs"
    );
}

#[test]
fn zero_keypoints_are_an_answer_not_a_fault() {
    let mut fx = extractor(fake("proto-zero", "zero", 1, |_| {})).unwrap();
    assert_eq!(fx.extract(&image()).unwrap().keypoints.len(), 6);
    let e = fx.extract(&image()).unwrap();
    assert!(e.keypoints.is_empty() && e.descriptors.is_empty());
    assert_eq!(fx.extract(&image()).unwrap().keypoints.len(), 0);
}

/// Runs `mode` (faulting from image 1), expects an error on image 1 naming `expected`, and the
/// process gone after it.
fn faults(name: &str, mode: &str, expected: &[&str], tweak: impl FnOnce(&mut ExternalDetector)) {
    let mut fx = extractor(fake(name, mode, 1, tweak)).unwrap();
    let pid = fx.external_process_id().unwrap();
    fx.extract(&image()).unwrap();
    let err = fx.extract(&image()).unwrap_err().to_string();
    let qualified = format!("external:{name}");
    for part in [
        qualified.as_str(),
        "fake_detector.py",
        "image 1 (64×48 gray)",
    ]
    .into_iter()
    .chain(expected.iter().copied())
    {
        assert!(err.contains(part), "{mode}: {part:?} is not in {err:?}");
    }
    assert_eq!(
        fx.external_process_id(),
        None,
        "{mode}: the faulted process is dropped"
    );
    assert!(
        gone_within(pid, Duration::from_secs(4)),
        "{mode}: detector {pid} outlived its fault"
    );
}

#[test]
fn each_fault_names_the_detector_the_image_and_what_was_wrong_and_kills_the_process() {
    faults(
        "proto-exit",
        "exit",
        &["exited with status 3", "giving up on purpose"],
        |_| {},
    );
    faults(
        "proto-garbage",
        "garbage",
        &["b\"hello from a\"", "not \"VBKP\""],
        |_| {},
    );
    faults(
        "proto-nan",
        "nan",
        &["keypoint 1", "non-finite position"],
        |_| {},
    );
    faults(
        "proto-outside",
        "outside",
        &["keypoint 2", "outside the 64×48 image", "x 67"],
        |_| {},
    );
    faults(
        "proto-length",
        "length",
        &["length 16", "declared 32"],
        |_| {},
    );
    faults(
        "proto-fail",
        "fail",
        &["the detector failed: no texture here"],
        |_| {},
    );
    faults("proto-hang", "hang", &["within 400 ms", "killed"], |s| {
        s.timeout_ms = 400
    });
}

#[test]
fn a_bad_start_or_handshake_is_refused_before_the_first_image() {
    let start_fails = |kind: DetectorKind, expected: &[&str]| {
        let err = extractor(kind)
            .err()
            .expect("the start must fail")
            .to_string();
        for part in expected {
            assert!(err.contains(part), "{part:?} is not in {err:?}");
        }
        assert!(err.contains("its start"), "{err}");
    };
    start_fails(
        fake("proto-version", "version", 0, |_| {}),
        &["version 99", "speaks version 1"],
    );
    start_fails(
        fake("proto-name", "name", 0, |_| {}),
        &["\"someone-else\"", "\"proto-name\""],
    );
    start_fails(
        fake("proto-silent", "silent", 0, |s| s.startup_timeout_ms = 300),
        &["no its handshake within 300 ms"],
    );
    start_fails(
        fake("proto-descriptor", "ok", 0, |s| {
            s.descriptor = Some(ExternalDescriptor {
                kind: ExternalDescriptorKind::Float,
                length: 256,
                norm: None,
            })
        }),
        &["binary × 32 (hamming)", "float × 256 (l2)"],
    );
    let missing = register(ExternalDetector::with_command(
        "proto-missing",
        vec!["/nonexistent/detector-binary".into()],
    ))
    .unwrap();
    start_fails(
        DetectorKind::External(missing),
        &[
            "cannot start \"/nonexistent/detector-binary\"",
            "No such file",
        ],
    );
    let name_only = vo_config::register_name("proto-unknown").unwrap();
    start_fails(DetectorKind::External(name_only), &["no command is known"]);
}

#[test]
fn an_external_descriptor_describes_only_its_own_detector() {
    let kind = fake("proto-own", "ok", 0, |_| {});
    let err = FeatureExtractor::new(
        DetectorKind::Fast,
        kind.default_descriptor(),
        &DetectorParams::default(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        err.contains("external:proto-own describes only the keypoints it detected itself"),
        "{err}"
    );
    // Its keypoints with an OpenCV descriptor work.
    let mut fx =
        FeatureExtractor::new(kind, DescriptorKind::Orb, &DetectorParams::default()).unwrap();
    let big = GrayImage {
        width: 160,
        height: 120,
        data: (0..160 * 120).map(|i| ((i * 37) % 251) as u8).collect(),
    };
    let e = fx.extract(&big).unwrap();
    assert!(!e.keypoints.is_empty());
    assert!(matches!(
        e.descriptors,
        Descriptors::Binary {
            bytes_per_row: 32,
            ..
        }
    ));
}

#[test]
fn nothing_the_detector_started_outlives_it() {
    let dir = tempfile::tempdir().unwrap();
    let pidfile = dir.path().join("pids");
    let spec = ExternalDetector::with_command(
        "proto-spawn",
        vec![
            "env".into(),
            format!("FAKE_PIDFILE={}", pidfile.display()),
            "python3".into(),
            fake_script().display().to_string(),
            "spawn".into(),
            "0".into(),
            "proto-spawn".into(),
        ],
    );
    let kind = DetectorKind::External(register(spec).unwrap());
    let fx = extractor(kind).unwrap();
    let text = std::fs::read_to_string(&pidfile).unwrap();
    let pids: Vec<u32> = text
        .split_whitespace()
        .map(|p| p.parse().unwrap())
        .collect();
    assert!(pids.iter().all(|&p| alive(p)), "{pids:?}");
    drop(fx);
    vo_vision::external::stop_idle();
    for pid in pids {
        assert!(
            gone_within(pid, Duration::from_secs(4)),
            "process {pid} outlived the detector"
        );
    }
}
