//! EuRoC `sensor.yaml` and Kalibr `camchain.yaml` (one input read as both): parsing never
//! panics; a parsed camera has positive focal lengths, four coefficients and a size, and a
//! parsed transform is rigid.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use vo_dataset::RawCamera;

fn check(camera: &RawCamera) {
    assert!(camera.fx > 0.0 && camera.fy > 0.0);
    assert!(camera.cx.is_finite() && camera.cy.is_finite());
    assert_eq!(camera.distortion.len(), 4);
    assert!(camera.distortion.iter().all(|v| v.is_finite()));
    assert!(camera.width > 0 && camera.height > 0);
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(sensor) = vo_dataset::euroc::parse_sensor_yaml(text, Path::new("sensor.yaml")) {
        check(&sensor.camera);
        let r = sensor.body_from_camera.rotation.to_rotation_matrix();
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-6);
        assert!(sensor.body_from_camera.translation.vector.iter().all(|v| v.is_finite()));
    }
    if let Ok(rig) = vo_dataset::kalibr::parse_camchain(text, Path::new("camchain.yaml")) {
        check(&rig.left);
        check(&rig.right);
        assert!(rig.right_from_left.translation.vector.iter().all(|v| v.is_finite()));
    }
});
