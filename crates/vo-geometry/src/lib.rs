//! Geometry shared by every crate: rigid poses, pinhole cameras and the rectified stereo rig.
//!
//! Conventions follow KITTI: a camera frame has x right, y down, z forward; a pose `T_w_c`
//! maps points from the camera frame into the world frame (the first camera-0 frame).

#![warn(missing_docs)]

mod camera;
pub mod p3p;
mod pose;
pub mod ransac;
pub mod window;

pub use camera::{PinholeCamera, StereoRig, IDENTITY_ROWS};
pub use pose::{
    nearest_rotation, pose_from_row_major_3x4, pose_to_row_major_3x4, relative_pose,
    rotation_angle, Pose,
};
