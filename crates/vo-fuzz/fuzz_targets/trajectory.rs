//! Pose files (KITTI, 13-column KITTI, TUM, EuRoC CSV, and format detection): parsing never panics, and a
//! parsed trajectory is finite and reads back from its own text with the same length.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use vo_dataset::{Trajectory, TrajectoryFormat};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let formats = [
        None,
        Some(TrajectoryFormat::Kitti),
        Some(TrajectoryFormat::Kitti13),
        Some(TrajectoryFormat::Tum),
        Some(TrajectoryFormat::Euroc),
    ];
    for format in formats {
        let Ok(trajectory) = Trajectory::parse(text, Path::new("poses.txt"), format) else {
            continue;
        };
        for pose in &trajectory.poses {
            assert!(pose.to_homogeneous().iter().all(|v| v.is_finite()));
        }
        if let Some(stamps) = &trajectory.stamps {
            assert_eq!(stamps.len(), trajectory.len());
        }
        for out in [
            TrajectoryFormat::Kitti,
            TrajectoryFormat::Kitti13,
            TrajectoryFormat::Tum,
            TrajectoryFormat::Euroc,
        ] {
            if trajectory.unwritable_as(out, 0.1).is_some() {
                continue;
            }
            let written = trajectory.to_text(out, 0.1);
            let back = Trajectory::parse(&written, Path::new("written.txt"), Some(out))
                .expect("a written trajectory reads back");
            assert_eq!(back.len(), trajectory.len());
        }
    }
});
