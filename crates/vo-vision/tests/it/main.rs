//! The integration tests of `vo-vision`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod bench;
mod common;
mod degenerate_geometry;
mod disparity_offset;
mod euroc;
mod external;
mod external_orb;
mod frame_view;
mod highway;
mod jpeg;
mod kitti_accuracy;
mod klt_agreement;
mod klt_cases;
mod rectify_chessboard;
mod resume;
mod stereo_disparity;
mod synthetic;
mod tracking_failures;
mod tuned_config;
mod window;
mod xfeat_pairing;
