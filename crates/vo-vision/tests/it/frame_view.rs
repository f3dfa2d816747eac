//! What `StereoOdometry::process_viewed` hands a viewer agrees with the frame's record, and
//! asking for it changes neither the poses nor the records.

use crate::common;

use vo_config::{DetectorKind, OdometryConfig};
use vo_dataset::testdata::carried_kitti_root;
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset, StereoFrame};
use vo_vision::runner::{run_sequence, run_sequence_viewed};
use vo_vision::{FrameRecord, FrameStatus, FrameView, KeypointState};

fn count(view: &FrameView, state: KeypointState) -> usize {
    view.keypoints.iter().filter(|(_, s)| *s == state).count()
}

#[test]
fn the_view_counts_what_the_record_counts_and_changes_nothing() {
    let seq = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .unwrap();
    for detector in [DetectorKind::Fast, DetectorKind::Orb] {
        let config = OdometryConfig::with_detector(detector);
        let plain = run_sequence(&seq, &config, |_, _| {}).unwrap();
        let mut seen = 0;
        let mut viewer = |frame: &StereoFrame, record: &FrameRecord, view: &FrameView| {
            seen += 1;
            assert_eq!(frame.frame, record.frame);
            assert_eq!(
                view.keypoints.len(),
                record.keypoints_left,
                "frame {}",
                record.frame
            );
            // Every stereo match is either new or matched in time; every triangulated point
            // kept is one of them.
            let matched_in_time = count(view, KeypointState::TemporalInlier)
                + count(view, KeypointState::TemporalOutlier);
            assert!(
                matched_in_time <= record.temporal_matches,
                "frame {}",
                record.frame
            );
            assert_eq!(view.points_camera.len(), record.reference_features);
            assert!(view.points_camera.iter().all(|p| p.z > 0.0));
            match record.status {
                FrameStatus::Initial => assert_eq!(matched_in_time, 0),
                FrameStatus::Ok => {
                    assert_eq!(
                        count(view, KeypointState::TemporalInlier),
                        record.pnp_inliers,
                        "frame {}",
                        record.frame
                    );
                    assert_eq!(
                        matched_in_time, record.temporal_matches,
                        "frame {}",
                        record.frame
                    );
                }
                FrameStatus::Lost { .. } => {
                    assert_eq!(count(view, KeypointState::TemporalInlier), 0)
                }
            }
            Ok(())
        };
        let viewed = run_sequence_viewed(
            &seq,
            &config,
            None,
            0,
            |_, _| {},
            |_| Ok(()),
            Some(&mut viewer),
        )
        .unwrap();
        assert_eq!(seen, seq.len());
        assert_eq!(plain.poses_cam0, viewed.poses_cam0, "{detector}: poses");
        assert_eq!(
            common::without_timings(&plain.records),
            common::without_timings(&viewed.records),
            "{detector}: records"
        );
    }
}
