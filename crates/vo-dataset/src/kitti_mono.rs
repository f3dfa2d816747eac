//! One left camera of a KITTI odometry sequence, for monocular runs:
//!
//! ```text
//! ROOT/sequences/NN/image_C/000000.png …   C = 0 (grayscale) or 2 (colour, read as grayscale)
//! ROOT/sequences/NN/calib.txt               only its `PC:` line is read
//! ROOT/sequences/NN/times.txt               optional, seconds per frame
//! ROOT/poses/NN.txt                         optional ground truth (camera-0 poses)
//! ```
//!
//! The right cameras (`image_1`, `image_3`) and their projections are neither needed nor read,
//! so a left-only download (the VAMR course's KITTI has `image_0` alone) opens. Frames follow
//! the stereo reader's rules: a frame number missing between the first and the last image stays
//! in the sequence (loading it fails with `MissingImage`), the first frame must be readable (the
//! image size is taken from it), a frame of another size fails on load with `FrameSizeChanged`.

use std::path::{Path, PathBuf};

use vo_geometry::{PinholeCamera, Pose};

use crate::kitti::{list_frames, read_ground_truth, read_timestamps, resolve_root};
use crate::{load_gray_png, CameraPair, DatasetError, FrameSelection, GrayImage, KittiCalib};

/// Which left camera of KITTI a monocular run reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LeftCamera {
    /// Camera 0, grayscale.
    #[default]
    Gray,
    /// Camera 2, colour (read as grayscale).
    Colour,
}

impl LeftCamera {
    /// KITTI's camera number: the `N` of `image_N` and `PN:`.
    pub fn index(self) -> usize {
        match self {
            Self::Gray => 0,
            Self::Colour => 2,
        }
    }
}

impl CameraPair {
    /// The pair's left camera (a monocular run on the pair's images).
    pub fn left_camera(self) -> LeftCamera {
        match self {
            Self::Gray => LeftCamera::Gray,
            Self::Colour => LeftCamera::Colour,
        }
    }
}

impl std::str::FromStr for LeftCamera {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "0" => Ok(Self::Gray),
            "2" => Ok(Self::Colour),
            _ => Err(format!(
                "camera {s:?}: a monocular run reads a left camera, 0 (grayscale) or 2 (colour)"
            )),
        }
    }
}

impl std::fmt::Display for LeftCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.index())
    }
}

/// One left camera of a KITTI sequence, images loaded on demand.
#[derive(Debug, Clone)]
pub struct KittiMonoSequence {
    /// The dataset root (holding `sequences/NN`).
    pub root: PathBuf,
    /// The sequence's name, e.g. `06`.
    pub sequence: String,
    /// Which left camera is read.
    pub camera: LeftCamera,
    /// The camera's intrinsics.
    pub intrinsics: PinholeCamera,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// The camera's centre in the camera-0 frame (metres), from `−K⁻¹ P[:, 3]`.
    pub offset_in_cam0: [f64; 3],
    /// (frame number, image path) of the selected frames; a hole's path does not exist.
    frames: Vec<(usize, PathBuf)>,
    timestamps: Vec<f64>,
    ground_truth: Option<Vec<Pose>>,
    ground_truth_path: Option<PathBuf>,
    notes: Vec<String>,
}

impl KittiMonoSequence {
    /// Opens one camera of a sequence: checks the layout and the camera's calibration line;
    /// reads no image but the first.
    pub fn open(
        root: &Path,
        sequence: &str,
        camera: LeftCamera,
        selection: FrameSelection,
    ) -> Result<Self, DatasetError> {
        let (root, sequence) = resolve_root(root, sequence)?;
        let seq_dir = root.join("sequences").join(&sequence);
        let image_dir = seq_dir.join(format!("image_{}", camera.index()));
        let listing = list_frames(&image_dir, selection)?;
        let calib = KittiCalib::read_camera(&seq_dir.join("calib.txt"), camera.index())?;
        let (intrinsics, offset_in_cam0) = calib.mono_camera(camera.index())?;
        let first = load_gray_png(&listing.frames[0].1)?;

        let mut notes = Vec::new();
        if let Some(first_missing) = listing.missing.first() {
            notes.push(format!(
                "{} frame(s) have no image in {} (the first: frame {first_missing}); they get a constant-velocity pose",
                listing.missing.len(),
                image_dir.display()
            ));
        }
        let numbers: Vec<usize> = listing.frames.iter().map(|f| f.0).collect();
        let timestamps = read_timestamps(&seq_dir, &numbers, &mut notes)?;
        let (ground_truth, ground_truth_path) =
            read_ground_truth(&root, &sequence, &numbers, &mut notes)?;
        let ground_truth = ground_truth.map(|gt| cam0_poses_to_camera(&gt, offset_in_cam0));

        Ok(Self {
            root,
            sequence,
            camera,
            intrinsics,
            width: first.width,
            height: first.height,
            offset_in_cam0,
            frames: listing.frames,
            timestamps,
            ground_truth,
            ground_truth_path,
            notes,
        })
    }

    /// A short label, e.g. `kitti/06`.
    pub fn name(&self) -> String {
        format!("kitti/{}", self.sequence)
    }

    /// Number of selected frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame is selected.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The sequence frame number of the `i`-th selected frame.
    pub fn frame_number(&self, i: usize) -> usize {
        self.frames[i].0
    }

    /// Time of the `i`-th selected frame (s).
    pub fn timestamp(&self, i: usize) -> f64 {
        self.timestamps[i]
    }

    /// The image file of the `i`-th selected frame.
    pub fn image_path(&self, i: usize) -> &Path {
        &self.frames[i].1
    }

    /// Ground truth of the selected frames as poses of this camera (KITTI's camera-0 poses
    /// moved by the camera's offset; unchanged for camera 0), when the sequence has it.
    pub fn ground_truth(&self) -> Option<&[Pose]> {
        self.ground_truth.as_deref()
    }

    /// The ground-truth pose file read, when there is one.
    pub fn ground_truth_path(&self) -> Option<&Path> {
        self.ground_truth_path.as_deref()
    }

    /// Things a user should be told about how the data was read (defaults that were assumed).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Loads the `i`-th selected image (as grayscale).
    pub fn load(&self, i: usize) -> Result<GrayImage, DatasetError> {
        let path = &self.frames[i].1;
        if !path.is_file() {
            return Err(DatasetError::MissingImage { path: path.clone() });
        }
        let image = load_gray_png(path)?;
        let expected = (self.width, self.height);
        if image.size() != expected {
            return Err(DatasetError::FrameSizeChanged {
                path: path.clone(),
                found: image.size(),
                expected,
            });
        }
        Ok(image)
    }
}

/// Camera-0 poses as poses of a camera at `offset` in the camera-0 frame (rectified: same
/// orientation): `C_k = E⁻¹ · T0_k · E` with `E` = camera → camera 0, so both start in their
/// own first frame as the estimate does.
fn cam0_poses_to_camera(cam0_poses: &[Pose], offset: [f64; 3]) -> Vec<Pose> {
    if offset == [0.0; 3] {
        return cam0_poses.to_vec();
    }
    let [x, y, z] = offset;
    let e = Pose::translation(x, y, z);
    let e_inv = e.inverse();
    cam0_poses.iter().map(|p| e_inv * p * e).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn only_cameras_0_and_2_parse() {
        assert_eq!("0".parse::<LeftCamera>(), Ok(LeftCamera::Gray));
        assert_eq!("2".parse::<LeftCamera>(), Ok(LeftCamera::Colour));
        for bad in ["1", "3", "gray", ""] {
            let err = bad.parse::<LeftCamera>().unwrap_err();
            assert!(err.contains("0 (grayscale) or 2 (colour)"), "{err}");
        }
        assert_eq!(CameraPair::Colour.left_camera().index(), 2);
    }

    #[test]
    fn ground_truth_moves_with_the_camera_offset() {
        // Camera 0 turns 90° left and drives 1 m: camera 2, 6 cm to its left, swings with it.
        let turn = Pose::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        );
        let offset = [-0.06, 0.0, 0.0];
        let moved = cam0_poses_to_camera(&[Pose::identity(), turn], offset);
        assert!((moved[0].translation.vector).norm() < 1e-15);
        // Camera 2's centre in the first camera-2 frame: cam0's new centre plus the rotated
        // offset, minus the first offset.
        let o = Vector3::new(-0.06, 0.0, 0.0);
        let expected = turn.translation.vector + turn.rotation * o - o;
        assert!(
            (moved[1].translation.vector - expected).norm() < 1e-12,
            "{:?}",
            moved[1]
        );
        assert_eq!(moved[1].rotation, turn.rotation);
        assert_eq!(cam0_poses_to_camera(&[turn], [0.0; 3]), vec![turn]);
    }
}
