//! ORB written in Python with OpenCV's Python bindings (`python/examples/orb_detector.py`,
//! the paper's Table 1 parameters), run through the external-detector protocol, against the
//! native ORB on the carried KITTI 06 frames: keypoints first, then the trajectory. The pip
//! wheel (opencv-python-headless 4.6.0.66, `scripts/python-setup.sh`) and the system OpenCV
//! 4.6 the crate links give identical keypoints and descriptors, so the trajectories must be
//! byte-identical.

use std::path::{Path, PathBuf};

use vo_config::{register, DetectorKind, ExternalDetector, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_vision::runner::run_sequence;
use vo_vision::FeatureExtractor;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Python ORB, or `None` (said loudly) where scripts/python-setup.sh has not made the venv.
fn python_orb() -> Option<DetectorKind> {
    let python = workspace().join(".venv-py/bin/python");
    if !python.exists() {
        eprintln!(
            "NOTE: {} is missing (scripts/python-setup.sh makes it; setup.sh runs it): the Python-ORB comparison reads nothing",
            python.display()
        );
        return None;
    }
    let script = workspace().join("python/examples/orb_detector.py");
    let spec = ExternalDetector::with_command(
        "orb-python",
        vec![python.display().to_string(), script.display().to_string()],
    );
    Some(DetectorKind::External(register(spec).unwrap()))
}

#[test]
fn python_orb_gives_the_native_orbs_keypoints_descriptors_and_trajectory() {
    let Some(python) = python_orb() else { return };
    let root = carried_kitti_root();
    let seq =
        KittiSequence::open(&root, "06", CameraPair::Gray, FrameSelection::default()).unwrap();
    let params = OdometryConfig::default().detector_params;
    let mut native = FeatureExtractor::new(
        DetectorKind::Orb,
        DetectorKind::Orb.default_descriptor(),
        &params,
    )
    .unwrap();
    let mut external = FeatureExtractor::new(python, python.default_descriptor(), &params).unwrap();
    for i in [0, 5, seq.len() - 1] {
        let frame = seq.load(i).unwrap();
        for image in [&frame.left, &frame.right] {
            let a = native.extract(image).unwrap();
            let b = external.extract(image).unwrap();
            assert!(
                a.keypoints.len() > 1000,
                "frame {i}: {} keypoints",
                a.keypoints.len()
            );
            assert_eq!(
                a.keypoints.len(),
                b.keypoints.len(),
                "frame {i}: keypoint counts"
            );
            for (k, (p, q)) in a.keypoints.iter().zip(&b.keypoints).enumerate() {
                // class_id is not in the protocol; everything else must be the same bits.
                let bits = |k: &vo_vision::Keypoint| {
                    (
                        k.x.to_bits(),
                        k.y.to_bits(),
                        k.size.to_bits(),
                        k.angle.to_bits(),
                        k.response.to_bits(),
                        k.octave,
                    )
                };
                assert_eq!(bits(p), bits(q), "frame {i}, keypoint {k}: {p:?} vs {q:?}");
            }
            assert_eq!(a.descriptors, b.descriptors, "frame {i}: descriptors");
        }
    }
    drop((native, external));

    let native_run = run_sequence(
        &seq,
        &OdometryConfig::with_detector(DetectorKind::Orb),
        |_, _| {},
    )
    .unwrap();
    let python_run = run_sequence(&seq, &OdometryConfig::with_detector(python), |_, _| {}).unwrap();
    // Debug prints each f64 in its shortest round-trip form: equal text is equal bits.
    assert_eq!(
        format!("{:?}", native_run.poses_cam0),
        format!("{:?}", python_run.poses_cam0),
        "the trajectories differ"
    );
    let transport: Vec<f64> = python_run
        .records
        .iter()
        .map(|r| r.timings.detect_ms - r.timings.external_detector_ms.unwrap())
        .collect();
    eprintln!("Python ORB: transport per frame (ms) {transport:.2?}");
}
