//! A raw stereo rig calibrated with Kalibr: `camchain.yaml` and two image folders.
//!
//! ```text
//! camchain.yaml      cam0: camera_model pinhole, distortion_model radtan|equidist,
//!                          distortion_coeffs [4], intrinsics [fu fv pu pv], resolution [w h]
//!                    cam1: the same, and T_cn_cnm1 (4×4: cam0 → cam1)
//! LEFT/*.png         left images   } paired by equal names when every name is a
//! RIGHT/*.png        right images  } nanosecond timestamp, else by sorted name
//! TIMES              optional: one time in seconds per pair (KITTI's times.txt)
//! GT                 optional: camera-0 poses, TUM (t tx ty tz qx qy qz qw)
//! ```

use std::path::{Path, PathBuf};

use nalgebra::{Translation3, UnitQuaternion};
use vo_geometry::Pose;

use crate::euroc::pair_by_equal_stamps;
use crate::raw_stereo::{
    ground_truth_at_frames, rigid_from_row_major_4x4, select_frames, BodyPoseSample,
    DistortionModel, RawCamera, RawFrame, RawStereoRig, RawStereoSequence,
};
use crate::yaml::{parse_yaml, Node};
use crate::{read_times, DatasetError, FrameSelection, Trajectory, TrajectoryFormat};

/// Frames without timestamps (sorted names, no `--times`) are taken to be this far apart (s).
pub const KALIBR_DEFAULT_FRAME_INTERVAL_S: f64 = 0.05;

/// Image names with at least this many digits are nanosecond timestamps (1 s = 10 digits;
/// frame counters have six or so).
const STAMP_NAME_MIN_DIGITS: usize = 10;

/// Reads `cam0` and `cam1` of a Kalibr `camchain.yaml`.
pub fn read_camchain(path: &Path) -> Result<RawStereoRig, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    parse_camchain(&text, path)
}

/// [`read_camchain`] on text read already (`path` names it in errors).
pub fn parse_camchain(text: &str, path: &Path) -> Result<RawStereoRig, DatasetError> {
    let doc = parse_yaml(text, path)?;
    let root = Node::root(path, &doc);
    let camera = |name: &str| -> Result<RawCamera, DatasetError> {
        let cam = root.require(name)?;
        let model = cam.require("camera_model")?;
        let model_name = model.string()?;
        if model_name != "pinhole" {
            return Err(model.own_error(format!(
                "{model_name:?}: only the pinhole camera model is supported"
            )));
        }
        let distortion_node = cam.require("distortion_model")?;
        let distortion_name = distortion_node.string()?;
        let distortion_model = DistortionModel::from_name(distortion_name).ok_or_else(|| {
            distortion_node.own_error(format!(
                "unknown distortion model {distortion_name:?} (radtan or equidist)"
            ))
        })?;
        let intrinsics = cam
            .require("intrinsics")?
            .numbers_exactly(4, "fu, fv, pu, pv")?;
        if !(intrinsics[0] > 0.0 && intrinsics[1] > 0.0) {
            return Err(cam.error("intrinsics", "focal lengths must be positive"));
        }
        let distortion = cam.require("distortion_coeffs")?.numbers_exactly(
            DistortionModel::COEFFICIENTS,
            match distortion_model {
                DistortionModel::RadialTangential => "k1, k2, r1, r2",
                DistortionModel::Equidistant => "k1, k2, k3, k4",
            },
        )?;
        let (width, height) = cam.require("resolution")?.resolution()?;
        Ok(RawCamera {
            fx: intrinsics[0],
            fy: intrinsics[1],
            cx: intrinsics[2],
            cy: intrinsics[3],
            distortion_model,
            distortion,
            width,
            height,
        })
    };
    let left = camera("cam0")?;
    let right = camera("cam1")?;
    let cam1 = root.require("cam1")?;
    let t = cam1.require("T_cn_cnm1")?;
    let right_from_left =
        rigid_from_row_major_4x4(&t.numbers(true)?).map_err(|why| t.own_error(why))?;
    Ok(RawStereoRig {
        left,
        right,
        right_from_left,
    })
}

/// The PNG files of a folder, sorted by name.
fn list_pngs(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DatasetError::io(dir, e))?;
    let mut out = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| DatasetError::io(dir, e))?.path();
        if path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            out.push(path);
        }
    }
    if out.is_empty() {
        return Err(DatasetError::NoFrames {
            path: dir.to_path_buf(),
        });
    }
    out.sort();
    Ok(out)
}

/// The nanosecond stamp a file is named by, if it is named by one.
fn stamp_name(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    (stem.len() >= STAMP_NAME_MIN_DIGITS && stem.bytes().all(|b| b.is_ascii_digit()))
        .then(|| stem.parse().ok())
        .flatten()
}

/// What a Kalibr rig is read from.
#[derive(Debug, Clone)]
pub struct KalibrInput {
    /// The `camchain.yaml`.
    pub camchain: PathBuf,
    /// The folder of left images (PNG).
    pub left: PathBuf,
    /// The folder of right images (PNG).
    pub right: PathBuf,
    /// Optional file of one time in seconds per pair (KITTI's `times.txt`).
    pub times: Option<PathBuf>,
    /// Optional camera-0 ground truth, a TUM file.
    pub ground_truth: Option<PathBuf>,
}

/// Opens a Kalibr rig: the calibration, the image pairs (by stamp names or sorted names), the
/// times and the ground truth. Reads no image.
pub fn open_kalibr(
    input: &KalibrInput,
    selection: FrameSelection,
) -> Result<RawStereoSequence, DatasetError> {
    let rig = read_camchain(&input.camchain)?;
    let left = list_pngs(&input.left)?;
    let right = list_pngs(&input.right)?;
    let mut notes = Vec::new();
    let stamped = |files: &[PathBuf]| -> Option<Vec<(u64, PathBuf)>> {
        files
            .iter()
            .map(|p| stamp_name(p).map(|s| (s, p.clone())))
            .collect()
    };
    let mut all = match (stamped(&left), stamped(&right), &input.times) {
        (Some(l), Some(r), None) => {
            pair_by_equal_stamps(l, r, "the left folder", "the right folder", &mut notes)
        }
        _ => {
            if left.len() != right.len() {
                return Err(DatasetError::Invalid {
                    path: input.right.clone(),
                    message: format!(
                        "{} images, but {} has {}: without timestamp names (nanoseconds) the images pair by sorted name, so the counts must be equal",
                        right.len(),
                        input.left.display(),
                        left.len()
                    ),
                });
            }
            let stamps: Vec<u64> = match &input.times {
                Some(path) => {
                    let times = read_times(path)?;
                    if times.len() != left.len() {
                        return Err(DatasetError::Invalid {
                            path: path.clone(),
                            message: format!(
                                "{} times for {} image pairs",
                                times.len(),
                                left.len()
                            ),
                        });
                    }
                    let mut out = Vec::with_capacity(times.len());
                    for (i, t) in times.iter().enumerate() {
                        if !(*t >= 0.0 && *t < 1.8e10) {
                            return Err(DatasetError::parse(
                                path,
                                i + 1,
                                format!("{t} is not a time in seconds"),
                            ));
                        }
                        let ns = (t * 1e9).round() as u64;
                        if out.last().is_some_and(|&prev| ns <= prev) {
                            return Err(DatasetError::parse(path, i + 1, "times must increase"));
                        }
                        out.push(ns);
                    }
                    out
                }
                None => {
                    notes.push(format!(
                        "the images are not named by timestamps and there is no --times file: pairs are taken {KALIBR_DEFAULT_FRAME_INTERVAL_S} s apart"
                    ));
                    (0..left.len() as u64)
                        .map(|i| i * (KALIBR_DEFAULT_FRAME_INTERVAL_S * 1e9) as u64)
                        .collect()
                }
            };
            stamps
                .into_iter()
                .zip(left.into_iter().zip(right))
                .map(|(stamp_ns, (left, right))| RawFrame {
                    stamp_ns,
                    left,
                    right,
                })
                .collect()
        }
    };
    if all.is_empty() {
        return Err(DatasetError::Invalid {
            path: input.left.clone(),
            message: format!("no image stamp in common with {}", input.right.display()),
        });
    }
    all.sort_by_key(|f| f.stamp_ns);
    let (frames, frame_numbers) = select_frames(all, selection, &input.left)?;
    let ground_truth = match &input.ground_truth {
        None => {
            notes.push("no --gt: no ground truth, so no accuracy metrics".into());
            None
        }
        Some(path) => {
            let traj = Trajectory::read(path, Some(TrajectoryFormat::Tum))?;
            let stamps = traj.stamps.clone().unwrap_or_default();
            let samples: Vec<BodyPoseSample> = stamps
                .iter()
                .zip(&traj.poses)
                .map(|(t, pose)| BodyPoseSample {
                    stamp_ns: (t.max(0.0) * 1e9).round() as u64,
                    pose: *pose,
                })
                .collect();
            let identity = Pose::from_parts(Translation3::identity(), UnitQuaternion::identity());
            Some(ground_truth_at_frames(
                path, &samples, &identity, &frames, &mut notes,
            ))
        }
    };
    let name = input
        .camchain
        .file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "camchain".into());
    Ok(RawStereoSequence {
        name: format!("kalibr/{name}"),
        source: input.camchain.clone(),
        rig,
        frames,
        frame_numbers,
        ground_truth,
        notes,
    })
}
