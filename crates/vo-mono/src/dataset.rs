//! Monocular sequences in three layouts:
//!
//! - **KITTI**: one left camera of a [`KittiMonoSequence`], `image_0` (P0) or `image_2` (P2,
//!   read as grayscale), and `poses/NN.txt` moved to that camera; the right cameras are not
//!   needed.
//! - **Parking** (the VAMR course layout): `ROOT/images/img_00000.png …`, `ROOT/K.txt` (3×3,
//!   spaces and/or commas), optional `ROOT/poses.txt` (12 numbers a line, row-major `[R | t]`
//!   camera-to-world as KITTI). Frames are taken 0.1 s apart (there is no times file).
//! - **MALAGA** (extract 07 as the course ships it):
//!   `ROOT/malaga-urban-dataset-extract-07_rectified_800x600_Images/img_CAMERA1_<time>_left.jpg`
//!   (`ROOT` may also be that folder itself); timestamps from the file names; intrinsics from
//!   `ROOT/K.txt` when present, else the published rectified 800×600 left camera
//!   ([`MALAGA_RECTIFIED_800X600`]). MALAGA has GPS only, so no ground truth is read.
//!
//! Images other than PNG (MALAGA's JPGs) are decoded by OpenCV's `imread`.

use std::path::{Path, PathBuf};

use opencv::imgcodecs;
use opencv::prelude::*;
use vo_config::{
    EUROC_BOOTSTRAP_BASELINE, REPORT_BOOTSTRAP_BASELINE_KITTI, REPORT_BOOTSTRAP_BASELINE_MALAGA,
    REPORT_BOOTSTRAP_BASELINE_PARKING,
};
use vo_dataset::StereoDataset;
use vo_dataset::{
    load_gray_png, DatasetError, FrameSelection, GrayImage, KittiMonoSequence, LeftCamera,
    Trajectory, KITTI_DEFAULT_FRAME_INTERVAL_S,
};
use vo_geometry::{PinholeCamera, Pose};
use vo_vision::rectified::RectifiedSequence;

/// The MALAGA extract's rectified 800×600 left camera (fx = fy, cx, cy), as the VAMR course
/// code hard-codes it.
pub const MALAGA_RECTIFIED_800X600: PinholeCamera = PinholeCamera {
    fx: 621.18428,
    fy: 621.18428,
    cx: 404.0076,
    cy: 309.05989,
};
/// The folder of MALAGA extract 07's rectified images.
pub const MALAGA_IMAGE_DIR: &str = "malaga-urban-dataset-extract-07_rectified_800x600_Images";
/// Frames of the parking sequence are spaced by this (s); it has no times file.
pub const PARKING_FRAME_INTERVAL_S: f64 = KITTI_DEFAULT_FRAME_INTERVAL_S;

/// Which layout a sequence was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MonoLayout {
    /// One camera of a KITTI odometry sequence.
    Kitti,
    /// The course's parking-garage sequence (`images/`, `K.txt`, `poses.txt`).
    Parking,
    /// A MALAGA urban extract's left camera.
    Malaga,
    /// The rectified left camera of a raw EuRoC/ASL or Kalibr rig.
    Raw,
}

impl MonoLayout {
    /// The report's bootstrap baseline (frames) for this dataset (§2.1).
    pub fn report_bootstrap_baseline(self) -> usize {
        match self {
            Self::Kitti => REPORT_BOOTSTRAP_BASELINE_KITTI,
            Self::Malaga => REPORT_BOOTSTRAP_BASELINE_MALAGA,
            Self::Parking => REPORT_BOOTSTRAP_BASELINE_PARKING,
            Self::Raw => EUROC_BOOTSTRAP_BASELINE,
        }
    }
}

/// A monocular sequence: one camera, images read one at a time.
#[derive(Debug, Clone)]
pub struct MonoSequence {
    /// A name for reports: the dataset and sequence it was read as.
    pub name: String,
    /// The layout it was read from.
    pub layout: MonoLayout,
    /// The camera's intrinsics (the images are undistorted, or rectified for a raw rig).
    pub camera: PinholeCamera,
    /// (frame number, image path) of the selected frames.
    frames: Vec<(usize, PathBuf)>,
    timestamps: Vec<f64>,
    ground_truth: Option<Vec<Pose>>,
    notes: Vec<String>,
    /// The KITTI reader loads its own frames: it names a hole and a frame of another size
    /// (which would otherwise end the run in OpenCV) as the stereo reader does.
    kitti: Option<KittiMonoSequence>,
    /// A raw rig's left camera, rectified as it is loaded.
    rectified: Option<RectifiedLeft>,
}

/// A shared rectified raw sequence whose left images a [`MonoSequence`] reads.
#[derive(Clone)]
struct RectifiedLeft(std::sync::Arc<RectifiedSequence>);

impl std::fmt::Debug for RectifiedLeft {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RectifiedLeft({})", self.0.raw().name)
    }
}

impl MonoSequence {
    /// One left camera of a KITTI sequence (camera 0 or 2); the right camera is not read.
    pub fn kitti(
        root: &Path,
        sequence: &str,
        camera: LeftCamera,
        selection: FrameSelection,
    ) -> Result<Self, DatasetError> {
        let seq = KittiMonoSequence::open(root, sequence, camera, selection)?;
        Ok(Self::from_kitti(&seq))
    }

    /// The frames, camera and ground truth of an opened KITTI single-camera sequence.
    pub fn from_kitti(seq: &KittiMonoSequence) -> Self {
        let n = seq.len();
        Self {
            name: format!("{} (camera {})", seq.name(), seq.camera),
            layout: MonoLayout::Kitti,
            camera: seq.intrinsics,
            frames: (0..n)
                .map(|i| (seq.frame_number(i), seq.image_path(i).to_path_buf()))
                .collect(),
            timestamps: (0..n).map(|i| seq.timestamp(i)).collect(),
            ground_truth: seq.ground_truth().map(<[Pose]>::to_vec),
            notes: seq.notes().to_vec(),
            kitti: Some(seq.clone()),
            rectified: None,
        }
    }

    /// The rectified left camera of a raw rig (EuRoC/ASL, Kalibr): the rectified camera's
    /// intrinsics, and the ground truth moved from camera 0 to that camera.
    pub fn from_rectified(seq: RectifiedSequence) -> Self {
        let n = seq.len();
        let rig = *seq.rig();
        let e = rig.left_to_cam0();
        let e_inv = e.inverse();
        Self {
            name: format!("{} (rectified left camera)", seq.name()),
            layout: MonoLayout::Raw,
            camera: rig.camera,
            frames: (0..n)
                .map(|i| (seq.frame_number(i), seq.raw().frames[i].left.clone()))
                .collect(),
            timestamps: (0..n).map(|i| seq.timestamp(i)).collect(),
            ground_truth: seq
                .ground_truth()
                .map(|gt| gt.iter().map(|p| e_inv * p * e).collect()),
            notes: seq.notes().to_vec(),
            kitti: None,
            rectified: Some(RectifiedLeft(std::sync::Arc::new(seq))),
        }
    }

    /// The parking layout (`images/img_00000.png`, `K.txt`, optional `poses.txt`).
    pub fn parking(root: &Path, selection: FrameSelection) -> Result<Self, DatasetError> {
        let dir = root.join("images");
        let mut all = Vec::new();
        let entries = std::fs::read_dir(&dir).map_err(|e| io(&dir, e))?;
        for entry in entries {
            let path = entry.map_err(|e| io(&dir, e))?.path();
            let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
                continue;
            };
            if let Some(number) = name
                .strip_prefix("img_")
                .and_then(|n| n.strip_suffix(".png"))
                .and_then(|n| n.parse::<usize>().ok())
            {
                all.push((number, path));
            }
        }
        all.sort();
        if all.is_empty() {
            return Err(DatasetError::NoFrames { path: dir });
        }
        let camera = read_k(&root.join("K.txt"))?;
        let mut notes = vec![format!(
            "parking: no times file, frames taken {PARKING_FRAME_INTERVAL_S} s apart"
        )];
        let poses_path = root.join("poses.txt");
        let gt_all = if poses_path.is_file() {
            let traj = Trajectory::read(&poses_path, Some(vo_dataset::TrajectoryFormat::Kitti))?;
            traj.require_len(&poses_path, all.len())?;
            Some(traj.poses)
        } else {
            notes.push(format!("{}: absent, no ground truth", poses_path.display()));
            None
        };
        let picked = select(&all, selection)?;
        let ground_truth = gt_all.map(|g| picked.iter().map(|&i| g[i]).collect());
        let frames: Vec<(usize, PathBuf)> = picked.iter().map(|&i| all[i].clone()).collect();
        let timestamps = frames
            .iter()
            .map(|(n, _)| *n as f64 * PARKING_FRAME_INTERVAL_S)
            .collect();
        Ok(Self {
            name: "parking".into(),
            layout: MonoLayout::Parking,
            camera,
            frames,
            timestamps,
            ground_truth,
            notes,
            kitti: None,
            rectified: None,
        })
    }

    /// The MALAGA extract's rectified left images.
    pub fn malaga(root: &Path, selection: FrameSelection) -> Result<Self, DatasetError> {
        let dir = if root.join(MALAGA_IMAGE_DIR).is_dir() {
            root.join(MALAGA_IMAGE_DIR)
        } else {
            root.to_path_buf()
        };
        let mut all: Vec<(f64, PathBuf)> = Vec::new();
        let entries = std::fs::read_dir(&dir).map_err(|e| io(&dir, e))?;
        for entry in entries {
            let path = entry.map_err(|e| io(&dir, e))?.path();
            let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
                continue;
            };
            if let Some(time) = name
                .strip_prefix("img_CAMERA1_")
                .and_then(|n| n.strip_suffix("_left.jpg"))
                .and_then(|n| n.parse::<f64>().ok())
            {
                all.push((time, path));
            }
        }
        all.sort_by(|a, b| a.0.total_cmp(&b.0));
        if all.is_empty() {
            return Err(DatasetError::NoFrames { path: dir });
        }
        let k_path = root.join("K.txt");
        let mut notes = vec!["malaga: GPS only, no ground-truth poses read".to_string()];
        let camera = if k_path.is_file() {
            read_k(&k_path)?
        } else {
            notes.push(format!(
                "{}: absent, using the published rectified 800x600 left camera",
                k_path.display()
            ));
            MALAGA_RECTIFIED_800X600
        };
        let numbered: Vec<(usize, PathBuf)> = all
            .iter()
            .enumerate()
            .map(|(i, (_, p))| (i, p.clone()))
            .collect();
        let picked = select(&numbered, selection)?;
        Ok(Self {
            name: "malaga/07".into(),
            layout: MonoLayout::Malaga,
            camera,
            frames: picked.iter().map(|&i| numbered[i].clone()).collect(),
            timestamps: picked.iter().map(|&i| all[i].0).collect(),
            ground_truth: None,
            notes,
            kitti: None,
            rectified: None,
        })
    }

    /// Number of selected frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame is selected.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The dataset's frame number of the `i`-th selected frame.
    pub fn frame_number(&self, i: usize) -> usize {
        self.frames[i].0
    }

    /// The `i`-th selected frame's time (seconds).
    pub fn timestamp(&self, i: usize) -> f64 {
        self.timestamps[i]
    }

    /// The `i`-th selected frame's image file.
    pub fn image_path(&self, i: usize) -> &Path {
        &self.frames[i].1
    }

    /// Ground-truth camera poses of the selected frames, when there are any.
    pub fn ground_truth(&self) -> Option<&[Pose]> {
        self.ground_truth.as_deref()
    }

    /// What the reader assumed or changed while opening the sequence (for the run's report).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Loads the `i`-th selected image as grayscale.
    pub fn load(&self, i: usize) -> Result<GrayImage, DatasetError> {
        if let Some(kitti) = &self.kitti {
            return kitti.load(i);
        }
        if let Some(rectified) = &self.rectified {
            return rectified.0.load_left(i);
        }
        let path = &self.frames[i].1;
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            return load_gray_png(path);
        }
        load_with_opencv(path)
    }
}

fn io(path: &Path, error: std::io::Error) -> DatasetError {
    DatasetError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// Indices into `all` (sorted by frame number) of the frames `selection` picks.
fn select(all: &[(usize, PathBuf)], s: FrameSelection) -> Result<Vec<usize>, DatasetError> {
    if s.step == 0 {
        return Err(DatasetError::Selection("step must be ≥ 1".into()));
    }
    let last = s.last.unwrap_or(usize::MAX);
    let picked: Vec<usize> = all
        .iter()
        .enumerate()
        .filter(|(_, (n, _))| *n >= s.first && *n <= last && (n - s.first).is_multiple_of(s.step))
        .map(|(i, _)| i)
        .collect();
    if picked.is_empty() {
        return Err(DatasetError::Selection(format!(
            "no frame in {}..={} (the sequence has frames {}..={})",
            s.first,
            s.last.map_or("end".into(), |l| l.to_string()),
            all.first().map_or(0, |f| f.0),
            all.last().map_or(0, |f| f.0)
        )));
    }
    Ok(picked)
}

/// Reads a 3×3 camera matrix: nine numbers separated by spaces, commas or newlines.
pub fn read_k(path: &Path) -> Result<PinholeCamera, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    parse_k(&text, path)
}

/// [`read_k`] on text already read; `path` names the file in errors.
pub fn parse_k(text: &str, path: &Path) -> Result<PinholeCamera, DatasetError> {
    let mut values = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        for token in line
            .split(|c: char| c == ',' || c == ';' || c.is_whitespace())
            .filter(|t| !t.is_empty())
        {
            let v: f64 = token.parse().map_err(|_| DatasetError::Parse {
                path: path.to_path_buf(),
                line: line_no + 1,
                message: format!("{token:?} is not a number"),
            })?;
            values.push(v);
        }
    }
    if values.len() != 9 {
        return Err(DatasetError::Invalid {
            path: path.to_path_buf(),
            message: format!("expected a 3x3 matrix (9 numbers), found {}", values.len()),
        });
    }
    let camera = PinholeCamera {
        fx: values[0],
        fy: values[4],
        cx: values[2],
        cy: values[5],
    };
    if !(camera.fx > 0.0 && camera.fy > 0.0 && camera.cx.is_finite() && camera.cy.is_finite()) {
        return Err(DatasetError::Invalid {
            path: path.to_path_buf(),
            message: "focal lengths must be positive".into(),
        });
    }
    Ok(camera)
}

fn load_with_opencv(path: &Path) -> Result<GrayImage, DatasetError> {
    let err = |reason: String| DatasetError::Image {
        path: path.to_path_buf(),
        reason,
    };
    let name = path
        .to_str()
        .ok_or_else(|| err("path is not UTF-8".into()))?;
    let mat =
        imgcodecs::imread(name, imgcodecs::IMREAD_GRAYSCALE).map_err(|e| err(e.to_string()))?;
    if mat.empty() {
        return Err(err("OpenCV could not decode it".into()));
    }
    vo_vision::convert::mat_to_gray(&mat).map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_with_commas_or_spaces() {
        let p = Path::new("K.txt");
        let k = parse_k("7.18e2, 0, 607.19\n0, 718.8, 185.2\n0, 0, 1\n", p).unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (718.0, 718.8, 607.19, 185.2));
        let k = parse_k("331.37 0 320\n0 369.568 240\n0 0 1", p).unwrap();
        assert_eq!(k.cx, 320.0);
        assert!(parse_k("1 2 3", p).is_err());
        assert!(matches!(
            parse_k("1 0 x\n0 1 0\n0 0 1", p),
            Err(DatasetError::Parse { line: 1, .. })
        ));
    }
}
