//! A raw stereo sequence (EuRoC/ASL, Kalibr) presented as the rectified [`StereoDataset`] the
//! odometry consumes: the maps are built once, each pair is rectified as it is loaded, and the
//! ground truth is given in the first ground-truth frame's camera-0 frame, per frame and by
//! timestamp.

use vo_dataset::{
    DatasetError, DistortionModel, RawStereoSequence, StereoDataset, StereoFrame, Trajectory,
};
use vo_geometry::{Pose, StereoRig};

use crate::rectify::{LensModel, RawStereoCalibration, Rectifier, ValidRegion};
use crate::VisionError;

/// A raw sequence and its rectification.
pub struct RectifiedSequence {
    raw: RawStereoSequence,
    rectifier: Rectifier,
    rig: StereoRig,
    timestamps: Vec<f64>,
    ground_truth: Option<Vec<Pose>>,
    timed_ground_truth: Option<Trajectory>,
    notes: Vec<String>,
}

/// The OpenCV form of a raw rig; both cameras must share the lens model and the image size.
pub fn opencv_calibration(raw: &RawStereoSequence) -> Result<RawStereoCalibration, VisionError> {
    let (l, r) = (&raw.rig.left, &raw.rig.right);
    if l.distortion_model != r.distortion_model {
        return Err(VisionError::RigLensModels {
            rig: raw.source.clone(),
            left: l.distortion_model.name(),
            right: r.distortion_model.name(),
        });
    }
    if (l.width, l.height) != (r.width, r.height) {
        return Err(VisionError::RigResolutions {
            rig: raw.source.clone(),
            left: (l.width, l.height),
            right: (r.width, r.height),
        });
    }
    let rotation = raw.rig.right_from_left.rotation.to_rotation_matrix();
    let m = rotation.matrix();
    let t = raw.rig.right_from_left.translation.vector;
    Ok(RawStereoCalibration {
        k1: l.k(),
        d1: l.distortion.clone(),
        k2: r.k(),
        d2: r.distortion.clone(),
        r: [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ],
        t: [t.x, t.y, t.z],
        width: l.width,
        height: l.height,
        model: match l.distortion_model {
            DistortionModel::RadialTangential => LensModel::Pinhole,
            DistortionModel::Equidistant => LensModel::Fisheye,
        },
    })
}

impl RectifiedSequence {
    /// Builds the rectification maps (once) and the ground truth of the selected frames.
    pub fn new(raw: RawStereoSequence) -> Result<Self, VisionError> {
        let rectifier =
            Rectifier::new(&opencv_calibration(&raw)?).map_err(|e| e.in_file(&raw.source))?;
        let rig = rectifier.rig();
        let timestamps: Vec<f64> = raw.frames.iter().map(|f| f.seconds()).collect();
        let mut notes = raw.notes.clone();
        let (mut ground_truth, mut timed_ground_truth) = (None, None);
        if let Some(gt) = &raw.ground_truth {
            match gt.poses.iter().flatten().next() {
                None => notes.push(format!(
                    "{}: no selected frame lies within the ground truth: no accuracy metrics",
                    gt.path.display()
                )),
                Some(first) => {
                    let anchor = first.inverse();
                    let relative: Vec<Option<Pose>> =
                        gt.poses.iter().map(|p| p.map(|p| anchor * p)).collect();
                    let (stamps, poses): (Vec<f64>, Vec<Pose>) = relative
                        .iter()
                        .zip(&timestamps)
                        .filter_map(|(p, t)| p.map(|p| (*t, p)))
                        .unzip();
                    timed_ground_truth = Some(Trajectory::with_stamps(poses, stamps));
                    ground_truth = relative.into_iter().collect::<Option<Vec<Pose>>>();
                }
            }
        }
        Ok(Self {
            raw,
            rectifier,
            rig,
            timestamps,
            ground_truth,
            timed_ground_truth,
            notes,
        })
    }

    /// The raw sequence: its rig, frames and ground truth as read.
    pub fn raw(&self) -> &RawStereoSequence {
        &self.raw
    }

    /// The rectification maps the frames are loaded through.
    pub fn rectifier(&self) -> &Rectifier {
        &self.rectifier
    }

    /// The rectified pixels that hold image content in both cameras.
    pub fn valid_region(&self) -> ValidRegion {
        self.rectifier.valid_region()
    }

    /// The `i`-th selected left image, rectified (the right one is not read).
    pub fn load_left(&self, i: usize) -> Result<vo_dataset::GrayImage, DatasetError> {
        let path = &self.raw.frames[i].left;
        let raw = vo_dataset::load_gray_png(path)?;
        let camera = &self.raw.rig.left;
        if raw.size() != (camera.width, camera.height) {
            return Err(DatasetError::FrameSizeChanged {
                path: path.clone(),
                found: raw.size(),
                expected: (camera.width, camera.height),
            });
        }
        self.rectifier
            .rectify_one(crate::rectify::Side::Left, &raw)
            .map_err(|e| DatasetError::Image {
                path: path.clone(),
                reason: format!("rectification: {e}"),
            })
    }

    /// Camera-0 ground truth in the ground truth's own world frame, with the frames' stamps
    /// (s): what `vobench eval` compares a TUM estimate with (after alignment).
    pub fn world_ground_truth(&self) -> Option<Trajectory> {
        let gt = self.raw.ground_truth.as_ref()?;
        let (stamps, poses): (Vec<f64>, Vec<Pose>) = gt
            .poses
            .iter()
            .zip(&self.timestamps)
            .filter_map(|(p, t)| p.map(|p| (*t, p)))
            .unzip();
        (!poses.is_empty()).then_some(Trajectory::with_stamps(poses, stamps))
    }
}

impl StereoDataset for RectifiedSequence {
    fn name(&self) -> String {
        self.raw.name.clone()
    }

    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn len(&self) -> usize {
        self.raw.len()
    }

    fn frame_number(&self, i: usize) -> usize {
        self.raw.frame_numbers[i]
    }

    fn timestamp(&self, i: usize) -> f64 {
        self.timestamps[i]
    }

    fn load(&self, i: usize) -> Result<StereoFrame, DatasetError> {
        let (left, right) = self.raw.load_raw(i)?;
        let (left, right) =
            self.rectifier
                .rectify(&left, &right)
                .map_err(|e| DatasetError::Image {
                    path: self.raw.frames[i].left.clone(),
                    reason: format!("rectification: {e}"),
                })?;
        Ok(StereoFrame {
            frame: self.raw.frame_numbers[i],
            timestamp: self.timestamps[i],
            left,
            right,
        })
    }

    fn ground_truth(&self) -> Option<&[Pose]> {
        self.ground_truth.as_deref()
    }

    fn timed_ground_truth(&self) -> Option<&Trajectory> {
        self.timed_ground_truth.as_ref()
    }

    fn notes(&self) -> &[String] {
        &self.notes
    }
}
