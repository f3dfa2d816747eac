use nalgebra::{Matrix3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::Pose;

/// A pinhole camera without distortion (the model of a rectified image).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    /// Horizontal focal length (pixels).
    pub fx: f64,
    /// Vertical focal length (pixels).
    pub fy: f64,
    /// Principal point's column (pixels).
    pub cx: f64,
    /// Principal point's row (pixels).
    pub cy: f64,
}

impl PinholeCamera {
    /// Projects a point in the camera frame; `None` when it is not in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        Some(Point2::new(
            self.fx * p.x / p.z + self.cx,
            self.fy * p.y / p.z + self.cy,
        ))
    }

    /// The unit-depth ray through a pixel.
    pub fn unproject(&self, px: &Point2<f64>) -> Vector3<f64> {
        Vector3::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy, 1.0)
    }

    /// The same camera for an image resampled by `sx` horizontally and `sy` vertically
    /// (pixel centres at half-integers stay consistent: c' = (c + 0.5)·s − 0.5).
    pub fn scaled(&self, sx: f64, sy: f64) -> Self {
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }
}

/// A rectified stereo pair: both cameras share the intrinsics, the right camera sits `baseline`
/// metres along +x of the left one, and `left_offset_in_cam0` / `left_rotation_in_cam0` place
/// the left camera in the frame of camera 0, in which the ground truth is given (identity for
/// KITTI's grayscale pair; a rotation for a rectified raw rig, whose rectified left camera is
/// the raw one turned by R1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StereoRig {
    /// The intrinsics both rectified cameras share.
    pub camera: PinholeCamera,
    /// Distance from the left to the right camera centre along +x (metres).
    pub baseline: f64,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Position of the left camera's centre in the camera-0 frame (metres).
    pub left_offset_in_cam0: [f64; 3],
    /// Rotation of the left camera's axes in the camera-0 frame (row-major; columns are the
    /// left camera's axes). Identity when absent from a file written before it existed.
    #[serde(default = "identity_rows")]
    pub left_rotation_in_cam0: [[f64; 3]; 3],
}

/// The identity rotation, row-major.
pub const IDENTITY_ROWS: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn identity_rows() -> [[f64; 3]; 3] {
    IDENTITY_ROWS
}

impl StereoRig {
    /// Depth of a point seen with disparity `d` (pixels): Z = f·B/d.
    pub fn depth_from_disparity(&self, disparity: f64) -> Option<f64> {
        (disparity > 0.0).then(|| self.camera.fx * self.baseline / disparity)
    }

    /// Triangulates a rectified correspondence (left pixel, disparity) into the left camera frame.
    pub fn triangulate(&self, left: &Point2<f64>, disparity: f64) -> Option<Point3<f64>> {
        let z = self.depth_from_disparity(disparity)?;
        let ray = self.camera.unproject(left);
        Some(Point3::from(ray * z))
    }

    /// The rigid transform from the left camera frame to the camera-0 frame.
    pub fn left_to_cam0(&self) -> Pose {
        let [x, y, z] = self.left_offset_in_cam0;
        let r = &self.left_rotation_in_cam0;
        let m = Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        );
        // Rotations read from files carry rounding: the nearest rotation keeps the pose rigid.
        let rotation = crate::nearest_rotation(&m)
            .map(|r| UnitQuaternion::from_rotation_matrix(&r))
            .unwrap_or_default();
        Pose::from_parts(Translation3::new(x, y, z), rotation)
    }

    /// Converts a left-camera trajectory (first pose = identity) into a camera-0 trajectory
    /// comparable with KITTI ground truth: `T0_k = E · L_k · E⁻¹` with `E` = left → cam0.
    pub fn left_trajectory_to_cam0(&self, left_poses: &[Pose]) -> Vec<Pose> {
        let e = self.left_to_cam0();
        let e_inv = e.inverse();
        left_poses.iter().map(|p| e * p * e_inv).collect()
    }

    /// The rig for images resampled to `width`×`height`; the baseline is unchanged.
    pub fn scaled_to(&self, width: u32, height: u32) -> Self {
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        Self {
            camera: self.camera.scaled(sx, sy),
            width,
            height,
            ..*self
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kitti_rig() -> StereoRig {
        StereoRig {
            camera: PinholeCamera {
                fx: 707.0912,
                fy: 707.0912,
                cx: 601.8873,
                cy: 183.1104,
            },
            baseline: 0.5372,
            width: 1226,
            height: 370,
            left_offset_in_cam0: [0.0; 3],
            left_rotation_in_cam0: IDENTITY_ROWS,
        }
    }

    #[test]
    fn triangulated_point_reprojects_into_both_images() {
        let rig = kitti_rig();
        let p = Point3::new(2.0, -0.5, 15.0);
        let left = rig.camera.project(&p).unwrap();
        let right = rig
            .camera
            .project(&Point3::new(p.x - rig.baseline, p.y, p.z))
            .unwrap();
        assert!((left.y - right.y).abs() < 1e-12);
        let back = rig.triangulate(&left, left.x - right.x).unwrap();
        assert!((back - p).norm() < 1e-9);
        assert!(rig.triangulate(&left, 0.0).is_none());
    }

    #[test]
    fn scaling_keeps_projection_consistent() {
        let rig = kitti_rig();
        let half = rig.scaled_to(613, 185);
        let p = Point3::new(1.0, 0.3, 8.0);
        let full = rig.camera.project(&p).unwrap();
        let small = half.camera.project(&p).unwrap();
        // Pixel centres: (u + 0.5)·s − 0.5.
        assert!(((full.x + 0.5) * 0.5 - 0.5 - small.x).abs() < 1e-9);
        assert!(((full.y + 0.5) * 0.5 - 0.5 - small.y).abs() < 1e-9);
    }

    #[test]
    fn colour_pair_trajectory_maps_to_cam0() {
        let mut rig = kitti_rig();
        rig.left_offset_in_cam0 = [0.06, 0.0, 0.0];
        // The left camera turns by 90° about y in place: camera 0, 6 cm to its left, moves.
        let turn = Pose::rotation(nalgebra::Vector3::new(
            0.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
        ));
        let cam0 = rig.left_trajectory_to_cam0(&[Pose::identity(), turn]);
        assert!(cam0[0].translation.vector.norm() < 1e-12);
        assert!((cam0[1].translation.vector.norm() - 0.06 * 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_rotated_left_camera_maps_its_motion_into_cam0_axes() {
        let mut rig = kitti_rig();
        // The left camera's x axis is camera 0's y axis (a 90° turn about z).
        rig.left_rotation_in_cam0 = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let step_right = Pose::translation(0.5, 0.0, 0.0);
        let cam0 = rig.left_trajectory_to_cam0(&[Pose::identity(), step_right]);
        assert!((cam0[1].translation.vector - Vector3::new(0.0, 0.5, 0.0)).norm() < 1e-12);
        assert!(cam0[0].translation.vector.norm() < 1e-12);
    }
}
