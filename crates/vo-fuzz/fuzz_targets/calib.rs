//! `calib.txt`: parsing never panics; a parsed calibration either gives a finite rig with a
//! positive baseline or an error, for both camera pairs.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use vo_dataset::{CameraPair, KittiCalib};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(calib) = KittiCalib::parse(text, Path::new("calib.txt")) else {
        return;
    };
    for pair in [CameraPair::Gray, CameraPair::Colour] {
        if let Ok(rig) = calib.stereo_rig(pair, 1241, 376) {
            let c = rig.camera;
            assert!([c.fx, c.fy, c.cx, c.cy, rig.baseline].iter().all(|v| v.is_finite()));
            assert!(rig.baseline > 0.0 && c.fx > 0.0 && c.fy > 0.0);
            assert!(rig.left_offset_in_cam0.iter().all(|v| v.is_finite()));
        }
    }
});
