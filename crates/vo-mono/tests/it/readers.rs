//! The parking and MALAGA readers on tiny fixtures written by the test.

use std::path::Path;

use vo_dataset::{save_gray_png, FrameSelection, GrayImage};
use vo_mono::{MonoLayout, MonoSequence};

fn image(seed: u8) -> GrayImage {
    let mut img = GrayImage::filled(16, 8, 0);
    for (i, v) in img.data.iter_mut().enumerate() {
        *v = (i as u8).wrapping_mul(7).wrapping_add(seed);
    }
    img
}

#[test]
fn parking_layout() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    std::fs::create_dir(root.join("images")).unwrap();
    for i in 0..3u8 {
        save_gray_png(&root.join(format!("images/img_{:05}.png", i)), &image(i)).unwrap();
    }
    // A stray file is ignored.
    std::fs::write(root.join("images/notes.txt"), "x").unwrap();
    std::fs::write(
        root.join("K.txt"),
        "331.37, 0, 320,\n0, 369.568, 240,\n0, 0, 1,\n",
    )
    .unwrap();
    let poses: String = (0..3)
        .map(|i| format!("1 0 0 {} 0 1 0 0 0 0 1 {}\n", i as f64 * 0.1, i as f64))
        .collect();
    std::fs::write(root.join("poses.txt"), poses).unwrap();

    let seq = MonoSequence::parking(root, FrameSelection::default()).unwrap();
    assert_eq!(seq.layout, MonoLayout::Parking);
    assert_eq!(seq.layout.report_bootstrap_baseline(), 4);
    assert_eq!(seq.len(), 3);
    assert_eq!(
        (seq.camera.fx, seq.camera.fy, seq.camera.cx),
        (331.37, 369.568, 320.0)
    );
    assert_eq!(seq.load(2).unwrap(), image(2));
    let gt = seq.ground_truth().unwrap();
    assert_eq!(gt[2].translation.vector.z, 2.0);
    assert!((seq.timestamp(1) - 0.1).abs() < 1e-12);

    let sel = FrameSelection {
        first: 1,
        last: None,
        step: 1,
    };
    let seq = MonoSequence::parking(root, sel).unwrap();
    assert_eq!((seq.len(), seq.frame_number(0)), (2, 1));
    assert_eq!(seq.ground_truth().unwrap()[0].translation.vector.z, 1.0);

    // Too few poses for the images: an error naming the file.
    std::fs::write(root.join("poses.txt"), "1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    let e = MonoSequence::parking(root, FrameSelection::default()).unwrap_err();
    assert!(e.to_string().contains("poses.txt"), "{e}");
    // A malformed K.txt names the file.
    std::fs::write(root.join("K.txt"), "1 2 3\n").unwrap();
    let e = MonoSequence::parking(root, FrameSelection::default()).unwrap_err();
    assert!(e.to_string().contains("K.txt"), "{e}");
}

fn write_jpg(path: &Path, img: &GrayImage) {
    use opencv::core::Vector;
    let mat = vo_vision::convert::gray_as_mat(img).unwrap();
    assert!(opencv::imgcodecs::imwrite(path.to_str().unwrap(), &mat, &Vector::new()).unwrap());
}

#[test]
fn malaga_layout() {
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join(vo_mono::dataset::MALAGA_IMAGE_DIR);
    std::fs::create_dir(&images).unwrap();
    let times = [
        "1261229981.580023",
        "1261229981.630018",
        "1261229981.680017",
    ];
    for (i, t) in times.iter().enumerate() {
        write_jpg(
            &images.join(format!("img_CAMERA1_{t}_left.jpg")),
            &GrayImage::filled(16, 8, 40 * i as u8),
        );
        // The right images are not read.
        write_jpg(
            &images.join(format!("img_CAMERA1_{t}_right.jpg")),
            &GrayImage::filled(16, 8, 255),
        );
    }
    let seq = MonoSequence::malaga(dir.path(), FrameSelection::default()).unwrap();
    assert_eq!(seq.layout, MonoLayout::Malaga);
    assert_eq!(seq.len(), 3);
    assert_eq!(seq.camera, vo_mono::dataset::MALAGA_RECTIFIED_800X600);
    assert!(seq.ground_truth().is_none());
    assert!((seq.timestamp(1) - 1261229981.630018).abs() < 1e-6);
    let img = seq.load(2).unwrap();
    assert_eq!(img.size(), (16, 8));
    // JPEG is lossy, but a flat image stays flat.
    assert!(img.data.iter().all(|&v| (i32::from(v) - 80).abs() <= 2));
    // The images folder itself works as the root, and a K.txt beside the images wins.
    std::fs::write(images.join("K.txt"), "500 0 400\n0 500 300\n0 0 1\n").unwrap();
    let seq = MonoSequence::malaga(&images, FrameSelection::default()).unwrap();
    assert_eq!(seq.camera.fx, 500.0);
}
