//! The KITTI odometry layout, as users download it:
//!
//! ```text
//! ROOT/sequences/NN/image_0/000000.png …   left grayscale   (image_2: left colour)
//! ROOT/sequences/NN/image_1/000000.png …   right grayscale  (image_3: right colour)
//! ROOT/sequences/NN/calib.txt               P0 … P3, optional Tr
//! ROOT/sequences/NN/times.txt               optional, seconds per frame
//! ROOT/poses/NN.txt                         optional ground truth (camera-0 poses)
//! ```
//!
//! `ROOT` may also be the folder that contains `dataset/`.

use std::path::{Path, PathBuf};

use vo_geometry::{Pose, StereoRig};

use crate::selection::{CameraPair, FrameSelection};
use crate::{load_gray_png, read_times, DatasetError, GrayImage, KittiCalib, Trajectory};

/// KITTI records at about 10 Hz; frames without `times.txt` are spaced by this (seconds).
pub const KITTI_DEFAULT_FRAME_INTERVAL_S: f64 = 0.1;

/// A sequence may miss at most this many frame numbers per image it has (and as many more):
/// beyond that the numbering is not a sequence with holes, and filling it would list frames
/// without bound (a stray `999999999.png`).
const MAX_HOLES_PER_IMAGE: usize = 2;

/// One stereo pair, loaded on demand.
#[derive(Debug, Clone)]
pub struct StereoFrame {
    /// The frame number in the sequence (the image file's number).
    pub frame: usize,
    /// Time of the frame (s).
    pub timestamp: f64,
    /// The left image.
    pub left: GrayImage,
    /// The right image.
    pub right: GrayImage,
}

/// A rectified stereo sequence read one frame at a time (the one interface every reader offers).
pub trait StereoDataset: Send + Sync {
    /// A short label, e.g. `kitti/06`.
    fn name(&self) -> String;
    /// The rectified rig the frames were taken with.
    fn rig(&self) -> &StereoRig;
    /// Number of selected frames.
    fn len(&self) -> usize;
    /// Whether no frame is selected.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The sequence frame number of the `i`-th selected frame.
    fn frame_number(&self, i: usize) -> usize;
    /// Time of the `i`-th selected frame (s).
    fn timestamp(&self, i: usize) -> f64;
    /// Loads the `i`-th selected frame from disk.
    fn load(&self, i: usize) -> Result<StereoFrame, DatasetError>;
    /// Camera-0 ground-truth poses of the selected frames, when the dataset has them.
    fn ground_truth(&self) -> Option<&[Pose]>;
    /// Ground truth known at timestamps (raw rigs: EuRoC, Kalibr): camera-0 poses of the frames
    /// that have one, in the frame of the first of them, stamped with the frames' timestamps
    /// (s). Accuracy is then computed on the timestamp pairing. `None`: pair by frame.
    fn timed_ground_truth(&self) -> Option<&Trajectory> {
        None
    }
    /// Things a user should be told about how the data was read (defaults that were assumed).
    fn notes(&self) -> &[String];
}

/// A KITTI odometry sequence.
#[derive(Debug, Clone)]
pub struct KittiSequence {
    /// The dataset root (holding `sequences/NN`).
    pub root: PathBuf,
    /// The sequence's name, e.g. `06`.
    pub sequence: String,
    /// Which camera pair is read.
    pub pair: CameraPair,
    /// The sequence's `calib.txt`.
    pub calib: KittiCalib,
    rig: StereoRig,
    /// (frame number, left path, right path) of the selected frames.
    frames: Vec<(usize, PathBuf, PathBuf)>,
    timestamps: Vec<f64>,
    ground_truth: Option<Vec<Pose>>,
    ground_truth_path: Option<PathBuf>,
    notes: Vec<String>,
}

impl KittiSequence {
    /// Opens a sequence: checks the layout, the calibration and that every selected left image
    /// has its right image; reads no image but the first.
    pub fn open(
        root: &Path,
        sequence: &str,
        pair: CameraPair,
        selection: FrameSelection,
    ) -> Result<Self, DatasetError> {
        let (root, sequence) = resolve_root(root, sequence)?;
        let seq_dir = root.join("sequences").join(&sequence);
        let (li, ri) = pair.camera_indices();
        let left_dir = seq_dir.join(format!("image_{li}"));
        let right_dir = seq_dir.join(format!("image_{ri}"));
        let listing = list_frames(&left_dir, selection)?;
        // A missing right image is reported on load, except for the first frame, which the rig
        // is read from.
        let mut frames = Vec::with_capacity(listing.frames.len());
        let mut missing_right = 0usize;
        for (n, left) in listing.frames {
            let right = right_dir.join(left.file_name().unwrap_or_default());
            if !right.is_file() {
                if frames.is_empty() {
                    return Err(DatasetError::MissingRightImage { left, right });
                }
                missing_right += 1;
            }
            frames.push((n, left, right));
        }
        let calib = KittiCalib::read(&seq_dir.join("calib.txt"))?;
        let (first_left, first_right) = {
            let (_, l, r) = &frames[0];
            (load_gray_png(l)?, load_gray_png(r)?)
        };
        if first_left.size() != first_right.size() {
            return Err(DatasetError::SizeMismatch {
                left: frames[0].1.clone(),
                right: frames[0].2.clone(),
                left_size: first_left.size(),
                right_size: first_right.size(),
            });
        }
        let rig = calib.stereo_rig(pair, first_left.width, first_left.height)?;

        let mut notes = Vec::new();
        if let Some(first_missing) = listing.missing.first() {
            notes.push(format!(
                "{} frame(s) have no left image in {} (the first: frame {first_missing}); they get the motion prior's pose",
                listing.missing.len(),
                left_dir.display()
            ));
        }
        if missing_right > 0 {
            notes.push(format!(
                "{missing_right} frame(s) have no right image in {}; they get the motion prior's pose",
                right_dir.display()
            ));
        }
        let numbers: Vec<usize> = frames.iter().map(|f| f.0).collect();
        let timestamps = read_timestamps(&seq_dir, &numbers, &mut notes)?;
        let (ground_truth, ground_truth_path) =
            read_ground_truth(&root, &sequence, &numbers, &mut notes)?;

        Ok(Self {
            root,
            sequence,
            pair,
            calib,
            rig,
            frames,
            timestamps,
            ground_truth,
            ground_truth_path,
            notes,
        })
    }

    /// The ground-truth pose file read, when there is one.
    pub fn ground_truth_path(&self) -> Option<&Path> {
        self.ground_truth_path.as_deref()
    }

    /// Paths of the `i`-th selected frame's left and right image.
    pub fn image_paths(&self, i: usize) -> (&Path, &Path) {
        let (_, l, r) = &self.frames[i];
        (l, r)
    }
}

impl StereoDataset for KittiSequence {
    fn name(&self) -> String {
        format!("kitti/{}", self.sequence)
    }

    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn len(&self) -> usize {
        self.frames.len()
    }

    fn frame_number(&self, i: usize) -> usize {
        self.frames[i].0
    }

    fn timestamp(&self, i: usize) -> f64 {
        self.timestamps[i]
    }

    fn load(&self, i: usize) -> Result<StereoFrame, DatasetError> {
        let (frame, left_path, right_path) = &self.frames[i];
        if !left_path.is_file() {
            return Err(DatasetError::MissingImage {
                path: left_path.clone(),
            });
        }
        if !right_path.is_file() {
            return Err(DatasetError::MissingRightImage {
                left: left_path.clone(),
                right: right_path.clone(),
            });
        }
        let left = load_gray_png(left_path)?;
        let right = load_gray_png(right_path)?;
        let expected = (self.rig.width, self.rig.height);
        if left.size() != expected {
            return Err(DatasetError::FrameSizeChanged {
                path: left_path.clone(),
                found: left.size(),
                expected,
            });
        }
        if right.size() != left.size() {
            return Err(DatasetError::SizeMismatch {
                left: left_path.clone(),
                right: right_path.clone(),
                left_size: left.size(),
                right_size: right.size(),
            });
        }
        Ok(StereoFrame {
            frame: *frame,
            timestamp: self.timestamps[i],
            left,
            right,
        })
    }

    fn ground_truth(&self) -> Option<&[Pose]> {
        self.ground_truth.as_deref()
    }

    fn notes(&self) -> &[String] {
        &self.notes
    }
}

/// The selected frames of one camera folder, holes included.
pub(crate) struct FrameListing {
    /// (frame number, image path), in order; a hole's path does not exist.
    pub frames: Vec<(usize, PathBuf)>,
    /// The selected frame numbers that have no image.
    pub missing: Vec<usize>,
}

/// Lists the selected frames of `image_dir` (`000000.png …`). A frame number missing between
/// the first and the last image is a hole in the sequence, not the end of it: the frame stays
/// in the list, so the run gives it a pose and a record (loading it fails with
/// `MissingImage`). A numbering with too many holes is refused.
pub(crate) fn list_frames(
    image_dir: &Path,
    selection: FrameSelection,
) -> Result<FrameListing, DatasetError> {
    let mut numbered = list_numbered_pngs(image_dir)?;
    if numbered.is_empty() {
        return Err(DatasetError::NoFrames {
            path: image_dir.to_path_buf(),
        });
    }
    numbered.sort_by_key(|(n, _)| *n);
    let last_available = numbered.last().map(|(n, _)| *n).unwrap_or(0);
    if selection.step == 0 {
        return Err(DatasetError::Selection("step must be at least 1".into()));
    }
    if let Some(last) = selection.last {
        if last < selection.first {
            return Err(DatasetError::Selection(format!(
                "last frame {last} is before first frame {}",
                selection.first
            )));
        }
    }
    let last = selection.last.unwrap_or(last_available);
    let first_available = numbered.first().map(|(n, _)| *n).unwrap_or(0);
    let name_width = numbered
        .first()
        .and_then(|(_, p)| p.file_stem())
        .map(|s| s.len())
        .unwrap_or(6);
    let start = first_available.max(selection.first);
    let end = last.min(last_available);
    let present = numbered
        .iter()
        .filter(|(n, _)| (start..=end).contains(n))
        .count();
    let span = end.saturating_sub(start) + 1;
    if span > MAX_HOLES_PER_IMAGE * present + MAX_HOLES_PER_IMAGE {
        return Err(DatasetError::Invalid {
            path: image_dir.to_path_buf(),
            message: format!(
                "frame numbers run from {start} to {end} but only {present} images exist: \
                 too many missing frames to be a sequence with holes"
            ),
        });
    }
    let mut listed = numbered.into_iter().peekable();
    let mut frames = Vec::new();
    let mut missing = Vec::new();
    for n in start..=end {
        if !(n - selection.first).is_multiple_of(selection.step) {
            continue;
        }
        while listed.peek().is_some_and(|(m, _)| *m < n) {
            listed.next();
        }
        let path = match listed.peek() {
            Some((m, path)) if *m == n => path.clone(),
            _ => {
                missing.push(n);
                image_dir.join(format!("{n:0name_width$}.png"))
            }
        };
        frames.push((n, path));
    }
    if frames.is_empty() {
        return Err(DatasetError::Selection(format!(
            "no frames between {} and {last} in {} (its frames run to {last_available})",
            selection.first,
            image_dir.display()
        )));
    }
    Ok(FrameListing { frames, missing })
}

/// The timestamps of frames `numbers` from `seq_dir/times.txt`, or 0.1 s apart (with a note)
/// when there is none.
pub(crate) fn read_timestamps(
    seq_dir: &Path,
    numbers: &[usize],
    notes: &mut Vec<String>,
) -> Result<Vec<f64>, DatasetError> {
    let max_frame = numbers.iter().copied().max().unwrap_or(0);
    let times_path = seq_dir.join("times.txt");
    if times_path.is_file() {
        let times = read_times(&times_path)?;
        if times.len() <= max_frame {
            return Err(DatasetError::Invalid {
                path: times_path,
                message: format!("{} timestamps, but frame {max_frame} is used", times.len()),
            });
        }
        Ok(numbers.iter().map(|&n| times[n]).collect())
    } else {
        notes.push(format!(
            "{} not found: frames are taken to be {KITTI_DEFAULT_FRAME_INTERVAL_S} s apart",
            times_path.display()
        ));
        Ok(numbers
            .iter()
            .map(|&n| n as f64 * KITTI_DEFAULT_FRAME_INTERVAL_S)
            .collect())
    }
}

/// The camera-0 ground truth of frames `numbers` from `root/poses/NN.txt` and its path, or
/// `None` (with a note) when there is none.
pub(crate) fn read_ground_truth(
    root: &Path,
    sequence: &str,
    numbers: &[usize],
    notes: &mut Vec<String>,
) -> Result<(Option<Vec<Pose>>, Option<PathBuf>), DatasetError> {
    let max_frame = numbers.iter().copied().max().unwrap_or(0);
    let gt_path = root.join("poses").join(format!("{sequence}.txt"));
    if gt_path.is_file() {
        let traj = Trajectory::read(&gt_path, Some(crate::TrajectoryFormat::Kitti))?;
        traj.require_len(&gt_path, max_frame + 1)?;
        Ok((
            Some(numbers.iter().map(|&n| traj.poses[n]).collect()),
            Some(gt_path),
        ))
    } else {
        notes.push(format!(
            "{} not found: no ground truth, so no accuracy metrics",
            gt_path.display()
        ));
        Ok((None, None))
    }
}

/// Finds `ROOT/sequences/NN`, accepting `ROOT/dataset/sequences/NN` and `6` for `06`.
pub(crate) fn resolve_root(root: &Path, sequence: &str) -> Result<(PathBuf, String), DatasetError> {
    let mut names = vec![sequence.to_string()];
    if let Ok(n) = sequence.parse::<u32>() {
        names.push(format!("{n:02}"));
    }
    for base in [root.to_path_buf(), root.join("dataset")] {
        for name in &names {
            if base.join("sequences").join(name).is_dir() {
                return Ok((base, name.clone()));
            }
        }
    }
    Err(DatasetError::MissingSequence {
        path: root.join("sequences").join(sequence),
    })
}

/// The PNG files of a folder whose stem is a frame number (`000042.png`).
fn list_numbered_pngs(dir: &Path) -> Result<Vec<(usize, PathBuf)>, DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DatasetError::io(dir, e))?;
    let mut out = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| DatasetError::io(dir, e))?;
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) != Some("png") {
            continue;
        }
        let Some(n) = path
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.parse::<usize>().ok())
        else {
            continue;
        };
        out.push((n, path));
    }
    Ok(out)
}
