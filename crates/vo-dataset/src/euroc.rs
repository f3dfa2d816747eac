//! The EuRoC MAV / ASL layout, as users download a sequence:
//!
//! ```text
//! DIR/mav0/cam0/data/<t_ns>.png                 left images, raw (not rectified)
//! DIR/mav0/cam0/data.csv                        #timestamp [ns],filename
//! DIR/mav0/cam0/sensor.yaml                     %YAML:1.0; T_BS, resolution, intrinsics,
//!                                               distortion_model, distortion_coefficients
//! DIR/mav0/cam1/…                               right camera, the same files
//! DIR/mav0/state_groundtruth_estimate0/data.csv optional: body poses, t [ns], p xyz, q wxyz, …
//! DIR/mav0/vicon0/data.csv                      optional (used when there is no estimate)
//! ```
//!
//! `DIR` may also be the `mav0/` folder itself. Pairs are the stamps both cameras have; the
//! stereo extrinsics are T_cam1_cam0 = T_BS(cam1)⁻¹ · T_BS(cam0); the ground truth, body
//! poses in the world frame, becomes camera-0 poses (· T_BS(cam0)) interpolated to the images.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use vo_geometry::Pose;

use crate::raw_stereo::{
    ground_truth_at_frames, parse_stamp, read_pose_csv, rigid_from_row_major_4x4, select_frames,
    DistortionModel, RawCamera, RawFrame, RawStereoRig, RawStereoSequence,
};
use crate::yaml::{parse_yaml, read_yaml, Node};
use crate::{DatasetError, FrameSelection};

/// One camera's `sensor.yaml`.
#[derive(Debug, Clone, PartialEq)]
pub struct EurocCamera {
    /// The camera's intrinsics, lens model and image size.
    pub camera: RawCamera,
    /// T_BS: the camera (sensor) frame in the body frame.
    pub body_from_camera: Pose,
    /// The file's `rate_hz`: frames per second, when given.
    pub rate_hz: Option<f64>,
}

/// The ground-truth folders, in the order they are preferred.
pub const EUROC_GROUND_TRUTH_FOLDERS: [&str; 2] = ["state_groundtruth_estimate0", "vicon0"];

/// Finds the `mav0/` folder: `dir` itself or `dir/mav0`.
pub fn resolve_mav0(dir: &Path) -> Result<PathBuf, DatasetError> {
    for candidate in [dir.join("mav0"), dir.to_path_buf()] {
        if candidate.join("cam0").is_dir() {
            return Ok(candidate);
        }
    }
    Err(DatasetError::MissingLayout {
        path: dir.to_path_buf(),
        expected: "the EuRoC/ASL layout DIR/mav0/cam0/data.csv (DIR may be mav0/ itself)",
    })
}

/// Reads a `T_BS`-style 4×4 matrix (`cols`, `rows`, `data` of 16, row-major) under `key`.
fn read_transform(node: &Node, key: &str) -> Result<Pose, DatasetError> {
    let m = node.require(key)?;
    for (dim, name) in [("rows", "rows"), ("cols", "cols")] {
        if let Some(n) = m.get(dim) {
            let v = n.number()?;
            if v != 4.0 {
                return Err(m.error(name, format!("{v}, expected 4")));
            }
        }
    }
    let data = m.require("data")?;
    let values = data.numbers(false)?;
    rigid_from_row_major_4x4(&values).map_err(|why| m.own_error(why))
}

/// Reads a camera's `sensor.yaml` (OpenCV FileStorage style, `%YAML:1.0` first line).
pub fn read_sensor_yaml(path: &Path) -> Result<EurocCamera, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    parse_sensor_yaml(&text, path)
}

/// [`read_sensor_yaml`] on text read already (`path` names it in errors).
pub fn parse_sensor_yaml(text: &str, path: &Path) -> Result<EurocCamera, DatasetError> {
    let doc = parse_yaml(text, path)?;
    let root = Node::root(path, &doc);
    if let Some(model) = root.get("camera_model") {
        let name = model.string()?;
        if name != "pinhole" {
            return Err(model.own_error(format!(
                "{name:?}: only the pinhole camera model is supported"
            )));
        }
    }
    let body_from_camera = read_transform(&root, "T_BS")?;
    let (width, height) = root.require("resolution")?.resolution()?;
    let intrinsics = root
        .require("intrinsics")?
        .numbers_exactly(4, "fu, fv, cu, cv")?;
    let model_node = root.require("distortion_model")?;
    let model_name = model_node.string()?;
    let distortion_model = DistortionModel::from_name(model_name).ok_or_else(|| {
        model_node.own_error(format!(
            "unknown distortion model {model_name:?} (radial-tangential or equidistant)"
        ))
    })?;
    let distortion = root.require("distortion_coefficients")?.numbers_exactly(
        DistortionModel::COEFFICIENTS,
        match distortion_model {
            DistortionModel::RadialTangential => "k1, k2, p1, p2",
            DistortionModel::Equidistant => "k1, k2, k3, k4",
        },
    )?;
    if !(intrinsics[0] > 0.0 && intrinsics[1] > 0.0) {
        return Err(root.error(
            "intrinsics",
            format!(
                "focal lengths {} and {} must be positive",
                intrinsics[0], intrinsics[1]
            ),
        ));
    }
    let rate_hz = root.get("rate_hz").map(|n| n.number()).transpose()?;
    Ok(EurocCamera {
        camera: RawCamera {
            fx: intrinsics[0],
            fy: intrinsics[1],
            cx: intrinsics[2],
            cy: intrinsics[3],
            distortion_model,
            distortion,
            width,
            height,
        },
        body_from_camera,
        rate_hz,
    })
}

/// Reads a camera's `data.csv` (`#timestamp [ns],filename`): the stamps in strictly
/// increasing order, each naming an image that exists in `data/`.
pub fn read_image_list(camera_dir: &Path) -> Result<Vec<(u64, PathBuf)>, DatasetError> {
    let path = camera_dir.join("data.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| DatasetError::io(&path, e))?;
    let mut out: Vec<(u64, PathBuf)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let Some((stamp, name)) = trimmed.split_once(',') else {
            return Err(DatasetError::parse(
                &path,
                line,
                "expected `timestamp [ns],filename`",
            ));
        };
        let stamp = parse_stamp(stamp.trim())
            .map_err(|m| DatasetError::parse(&path, line, format!("timestamp: {m}")))?;
        let name = name.trim();
        if name.is_empty() || name.contains(',') || Path::new(name).is_absolute() {
            return Err(DatasetError::parse(
                &path,
                line,
                format!("{name:?} is not an image file name"),
            ));
        }
        if let Some((previous, _)) = out.last() {
            if stamp <= *previous {
                return Err(DatasetError::parse(
                    &path,
                    line,
                    format!(
                        "timestamp {stamp} is not after the previous row's {previous}: rows must be in time order"
                    ),
                ));
            }
        }
        let image = camera_dir.join("data").join(name);
        if !image.is_file() {
            return Err(DatasetError::parse(
                &path,
                line,
                format!("names {}, which does not exist", image.display()),
            ));
        }
        out.push((stamp, image));
    }
    if out.is_empty() {
        return Err(DatasetError::NoFrames { path });
    }
    Ok(out)
}

/// Pairs two cameras' images by equal stamps. Stamps one camera has alone are skipped and
/// counted in a note.
pub fn pair_by_equal_stamps(
    left: Vec<(u64, PathBuf)>,
    right: Vec<(u64, PathBuf)>,
    left_name: &str,
    right_name: &str,
    notes: &mut Vec<String>,
) -> Vec<RawFrame> {
    let mut right: BTreeMap<u64, PathBuf> = right.into_iter().collect();
    let mut frames = Vec::with_capacity(left.len());
    let mut left_only = Vec::new();
    for (stamp, left) in left {
        match right.remove(&stamp) {
            Some(right) => frames.push(RawFrame {
                stamp_ns: stamp,
                left,
                right,
            }),
            None => left_only.push(stamp),
        }
    }
    for (name, only) in [
        (left_name, left_only),
        (right_name, right.into_keys().collect::<Vec<_>>()),
    ] {
        if let Some(first) = only.first() {
            notes.push(format!(
                "{} image stamp(s) only in {name} (the first: {first} ns): skipped",
                only.len()
            ));
        }
    }
    frames
}

/// Reads `T_BS` from a ground-truth folder's `sensor.yaml` when it has one (the Vicon
/// marker's or the estimate's frame in the body frame).
fn ground_truth_sensor(folder: &Path) -> Result<Option<Pose>, DatasetError> {
    let path = folder.join("sensor.yaml");
    if !path.is_file() {
        return Ok(None);
    }
    let doc = read_yaml(&path)?;
    let root = Node::root(&path, &doc);
    if root.get("T_BS").is_none() {
        return Ok(None);
    }
    read_transform(&root, "T_BS").map(Some)
}

/// Opens an EuRoC/ASL sequence: reads both cameras' calibration and image lists, pairs the
/// images, selects the frames and interpolates the ground truth to them. Reads no image.
pub fn open_euroc(
    dir: &Path,
    selection: FrameSelection,
) -> Result<RawStereoSequence, DatasetError> {
    let mav0 = resolve_mav0(dir)?;
    let cam0_dir = mav0.join("cam0");
    let cam1_dir = mav0.join("cam1");
    if !cam1_dir.is_dir() {
        return Err(DatasetError::MissingLayout {
            path: cam1_dir,
            expected: "a stereo EuRoC/ASL sequence (mav0/cam0 and mav0/cam1)",
        });
    }
    let cam0 = read_sensor_yaml(&cam0_dir.join("sensor.yaml"))?;
    let cam1 = read_sensor_yaml(&cam1_dir.join("sensor.yaml"))?;
    let right_from_left = cam1.body_from_camera.inverse() * cam0.body_from_camera;
    let mut notes = Vec::new();
    let all = pair_by_equal_stamps(
        read_image_list(&cam0_dir)?,
        read_image_list(&cam1_dir)?,
        "cam0",
        "cam1",
        &mut notes,
    );
    if all.is_empty() {
        return Err(DatasetError::Invalid {
            path: mav0.clone(),
            message: "cam0 and cam1 have no image stamp in common: no stereo pair".into(),
        });
    }
    let (frames, frame_numbers) = select_frames(all, selection, &mav0)?;

    let mut ground_truth = None;
    for folder in EUROC_GROUND_TRUTH_FOLDERS {
        let folder = mav0.join(folder);
        let csv = folder.join("data.csv");
        if !csv.is_file() {
            continue;
        }
        let mut samples = read_pose_csv(&csv)?;
        if let Some(body_from_sensor) = ground_truth_sensor(&folder)? {
            let sensor_from_body = body_from_sensor.inverse();
            for s in &mut samples {
                s.pose *= sensor_from_body;
            }
        }
        ground_truth = Some(ground_truth_at_frames(
            &csv,
            &samples,
            &cam0.body_from_camera,
            &frames,
            &mut notes,
        ));
        break;
    }
    if ground_truth.is_none() {
        let leica = mav0.join("leica0/data.csv");
        notes.push(if leica.is_file() {
            format!(
                "{} holds positions only (no orientation): not used as pose ground truth, so no accuracy metrics",
                leica.display()
            )
        } else {
            format!(
                "no ground truth ({}/data.csv or {}/data.csv): no accuracy metrics",
                EUROC_GROUND_TRUTH_FOLDERS[0], EUROC_GROUND_TRUTH_FOLDERS[1]
            )
        });
    }
    let name = mav0
        .parent()
        .filter(|_| mav0.file_name().is_some_and(|n| n == "mav0"))
        .unwrap_or(&mav0)
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "mav0".into());
    Ok(RawStereoSequence {
        name: format!("euroc/{name}"),
        source: mav0,
        rig: RawStereoRig {
            left: cam0.camera,
            right: cam1.camera,
            right_from_left,
        },
        frames,
        frame_numbers,
        ground_truth,
        notes,
    })
}
