//! Datasets and file formats, in plain Rust.
//!
//! - [`KittiSequence`]: the KITTI odometry layout (`sequences/NN/image_{0,1,2,3}`, `calib.txt`,
//!   `times.txt`, `poses/NN.txt`), loaded lazily one frame at a time.
//! - [`KittiMonoSequence`]: one left camera of that layout (`image_0` or `image_2` and its
//!   `P0`/`P2` line only), for monocular runs.
//! - [`trajectory`]: KITTI, 13-column KITTI and TUM pose files, read and written.
//! - [`euroc`], [`kalibr`]: raw (unrectified) stereo rigs, the EuRoC/ASL layout and a Kalibr
//!   `camchain.yaml` with two image folders, read into a [`RawStereoSequence`] (rectified by
//!   `vo-vision`).
//! - [`GrayImage`]: an 8-bit grayscale image decoded from PNG without OpenCV.
//!
//! Every error names the file, and the line where there is one.

#![warn(missing_docs)]

mod atomic;
pub mod calib;
mod error;
pub mod euroc;
mod image;
pub mod kalibr;
mod kitti;
mod kitti_mono;
pub mod raw_stereo;
mod selection;
pub mod testdata;
mod times;
pub mod trajectory;
mod yaml;

pub use atomic::{check_writable, remove_temporaries, write_atomic};
pub use calib::KittiCalib;
pub use error::DatasetError;
pub use image::{
    decode_gray_png, encode_gray_png, encode_rgb_png, load_gray_png, luma, save_gray_png, GrayImage,
};
pub use kitti::{KittiSequence, StereoDataset, StereoFrame, KITTI_DEFAULT_FRAME_INTERVAL_S};
pub use kitti_mono::{KittiMonoSequence, LeftCamera};
pub use raw_stereo::{
    DistortionModel, RawCamera, RawFrame, RawGroundTruth, RawStereoRig, RawStereoSequence,
};
pub use selection::{CameraPair, FrameSelection};
pub use times::{parse_times, read_times};
pub use trajectory::{Trajectory, TrajectoryFormat};
