//! The stereo rig rendered: KITTI's rigs (gray and colour) and a rig's configuration, below
//! the renderer that images through it.

use vo_geometry::{PinholeCamera, StereoRig};

/// KITTI odometry's grayscale rig (sequences 00–02, `calib.txt` P0/P1): image size, focal
/// length and principal point in pixels, baseline in metres (386.1448 / 718.856).
pub const KITTI_WIDTH: u32 = 1241;
/// KITTI's image height (px).
pub const KITTI_HEIGHT: u32 = 376;
/// KITTI's focal length, fx = fy (px).
pub const KITTI_FOCAL_PX: f64 = 718.856;
/// KITTI's principal point, column (px).
pub const KITTI_CX_PX: f64 = 607.1928;
/// KITTI's principal point, row (px).
pub const KITTI_CY_PX: f64 = 185.2157;
/// KITTI's gray baseline (metres).
pub const KITTI_BASELINE_M: f64 = 0.5372;
/// KITTI's colour pair (sequences 00–02, P2/P3): camera 2's centre is 0.0631 m left of
/// camera 0 (P2[0][3] = 45.38 = −fx·x₂), camera 3 0.5323 m right of camera 2.
pub const KITTI_COLOUR_LEFT_OFFSET_M: f64 = -0.0631;
/// The colour pair's baseline, camera 2 to camera 3 (metres).
pub const KITTI_COLOUR_BASELINE_M: f64 = 0.5323;
/// KITTI's cameras sit about 1.65 m above the road (Geiger et al., IJRR 2013, sensor setup).
pub const KITTI_CAMERA_HEIGHT_M: f64 = 1.65;
/// KITTI's cameras record at about 10 Hz.
pub const KITTI_FRAME_RATE_HZ: f64 = 10.0;

/// The camera rig and its height above the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraConfig {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point, column (px).
    pub cx: f64,
    /// Principal point, row (px).
    pub cy: f64,
    /// Distance of the right camera along +x of the left one (metres).
    pub baseline: f64,
    /// Height of the cameras' centres above the road (metres).
    pub height_above_road: f64,
    /// Frames per second.
    pub frame_rate_hz: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: KITTI_WIDTH,
            height: KITTI_HEIGHT,
            fx: KITTI_FOCAL_PX,
            fy: KITTI_FOCAL_PX,
            cx: KITTI_CX_PX,
            cy: KITTI_CY_PX,
            baseline: KITTI_BASELINE_M,
            height_above_road: KITTI_CAMERA_HEIGHT_M,
            frame_rate_hz: KITTI_FRAME_RATE_HZ,
        }
    }
}

impl CameraConfig {
    /// The rectified rig, as `KittiSequence` reads it back from `calib.txt`.
    pub fn rig(&self) -> StereoRig {
        StereoRig {
            camera: PinholeCamera {
                fx: self.fx,
                fy: self.fy,
                cx: self.cx,
                cy: self.cy,
            },
            baseline: self.baseline,
            width: self.width,
            height: self.height,
            left_offset_in_cam0: [0.0; 3],
            left_rotation_in_cam0: vo_geometry::IDENTITY_ROWS,
        }
    }
}
