//! The JPEG round trip of a dose-response: the size is kept, the loss grows as the quality
//! falls, and the bytes do not depend on libjpeg-turbo's SIMD kernels (so on the CPU).

use std::path::Path;
use std::process::Command;

use vo_dataset::{load_gray_png, GrayImage};
use vo_vision::jpeg::jpeg_round_trip;
use vo_vision::VisionError;

/// A carried KITTI 06 left image (a fresh clone has it).
fn kitti_image() -> GrayImage {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../vo-dataset/testdata/kitti/sequences/06/image_0/000000.png");
    load_gray_png(&path).expect("the carried KITTI frame")
}

fn mean_abs_difference(a: &GrayImage, b: &GrayImage) -> f64 {
    let sum: u64 = a
        .data
        .iter()
        .zip(&b.data)
        .map(|(&x, &y)| u64::from(x.abs_diff(y)))
        .sum();
    sum as f64 / a.data.len() as f64
}

/// FNV-1a of the round trips at a few qualities: what the child process prints.
fn digest(image: &GrayImage) -> String {
    [95, 50, 10]
        .iter()
        .map(|&q| {
            let out = jpeg_round_trip(image, q).expect("round trip");
            let hash = out.data.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            });
            format!("q{q}:{hash:016x}")
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn the_loss_grows_as_the_quality_falls_and_the_size_is_kept() {
    let image = kitti_image();
    let losses: Vec<f64> = [100, 90, 50, 10, 1]
        .iter()
        .map(|&q| {
            let out = jpeg_round_trip(&image, q).expect("round trip");
            assert_eq!(out.size(), image.size());
            mean_abs_difference(&image, &out)
        })
        .collect();
    assert!(losses[0] < 1.0, "quality 100 changes little: {losses:?}");
    assert!(
        losses.windows(2).all(|w| w[0] < w[1]),
        "the mean absolute change grows as the quality falls: {losses:?}"
    );
    assert!(losses[3] > 2.0, "quality 10 is visibly lossy: {losses:?}");
    // The same call gives the same bytes.
    assert_eq!(
        jpeg_round_trip(&image, 30).unwrap(),
        jpeg_round_trip(&image, 30).unwrap()
    );
}

#[test]
fn a_quality_outside_the_scale_or_an_empty_image_is_an_error() {
    let image = kitti_image();
    let e = jpeg_round_trip(&image, 0).unwrap_err();
    assert!(matches!(e, VisionError::Codec { .. }), "{e}");
    assert!(e.to_string().contains("quality 0"), "{e}");
    assert!(jpeg_round_trip(&image, 101).is_err());
    let empty = GrayImage {
        width: 0,
        height: 0,
        data: Vec::new(),
    };
    assert!(jpeg_round_trip(&empty, 50).is_err());
}

/// The child of the test below prints its digest; the parent compares.
const CHILD: &str = "VOBENCH_JPEG_DIGEST_CHILD";

#[test]
fn the_bytes_are_the_same_without_libjpeg_turbos_simd_kernels() {
    let image = kitti_image();
    if std::env::var_os(CHILD).is_some() {
        println!("digest {}", digest(&image));
        return;
    }
    // libjpeg-turbo reads JSIMD_FORCENONE once per process, so the scalar path runs in a
    // child: this test binary, running only this test.
    let output = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "jpeg::the_bytes_are_the_same_without_libjpeg_turbos_simd_kernels",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(CHILD, "1")
        .env("JSIMD_FORCENONE", "1")
        .output()
        .expect("the test binary runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    // The harness prints the test's name on the same line, before the digest.
    let child: Vec<&str> = stdout
        .split_once("digest ")
        .map(|(_, rest)| rest.split_whitespace().take(3).collect())
        .unwrap_or_else(|| panic!("the child printed no digest: {stdout}"));
    assert_eq!(
        child.join(" "),
        digest(&image),
        "scalar against this CPU's SIMD kernels"
    );
}
