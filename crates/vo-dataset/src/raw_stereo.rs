//! A raw (unrectified) stereo sequence, as the EuRoC/ASL and Kalibr readers give it: two
//! cameras with their lens models and the rigid transform between them, image pairs with
//! nanosecond timestamps, and camera-0 ground truth at the image times where there is one.
//!
//! Rectification needs OpenCV, so it happens in `vo-vision` (`vo_vision::rectified`); this
//! module is plain Rust.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix4, Translation3, UnitQuaternion, Vector3};
use vo_geometry::{nearest_rotation, Pose};

use crate::{load_gray_png, DatasetError, FrameSelection, GrayImage};

/// A lens model a raw camera can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DistortionModel {
    /// Brown–Conrady, (k1 k2 p1 p2): EuRoC's `radial-tangential`, Kalibr's `radtan`, OpenCV's
    /// default model.
    RadialTangential,
    /// Kannala–Brandt, (k1 k2 k3 k4): EuRoC's and Kalibr's `equidistant`/`equidist`, OpenCV's
    /// fisheye model.
    Equidistant,
}

impl DistortionModel {
    /// Both models take four coefficients.
    pub const COEFFICIENTS: usize = 4;

    /// Reads the names EuRoC, Kalibr and OpenCV users write.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "radial-tangential" | "radtan" | "plumb_bob" | "pinhole-radtan" => {
                Some(Self::RadialTangential)
            }
            "equidistant" | "equidist" | "fisheye" | "pinhole-equi" => Some(Self::Equidistant),
            _ => None,
        }
    }

    /// The canonical name, as written in configs and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::RadialTangential => "radial-tangential",
            Self::Equidistant => "equidistant",
        }
    }
}

/// One raw camera: pinhole intrinsics, a lens model and the image size it was calibrated at.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RawCamera {
    /// Horizontal focal length (pixels).
    pub fx: f64,
    /// Vertical focal length (pixels).
    pub fy: f64,
    /// Principal point's column (pixels).
    pub cx: f64,
    /// Principal point's row (pixels).
    pub cy: f64,
    /// The lens distortion model.
    pub distortion_model: DistortionModel,
    /// [`DistortionModel::COEFFICIENTS`] values.
    pub distortion: Vec<f64>,
    /// Calibrated image width (pixels).
    pub width: u32,
    /// Calibrated image height (pixels).
    pub height: u32,
}

impl RawCamera {
    /// The 3×3 pinhole matrix, row-major.
    pub fn k(&self) -> [[f64; 3]; 3] {
        [
            [self.fx, 0.0, self.cx],
            [0.0, self.fy, self.cy],
            [0.0, 0.0, 1.0],
        ]
    }
}

/// A raw stereo rig: `right_from_left` maps points of the left (camera 0) frame into the
/// right (camera 1) frame, OpenCV's (R, T) of `stereoRectify`.
#[derive(Debug, Clone, PartialEq)]
pub struct RawStereoRig {
    /// The left camera (camera 0).
    pub left: RawCamera,
    /// The right camera (camera 1).
    pub right: RawCamera,
    /// Maps points of the left camera's frame into the right's.
    pub right_from_left: Pose,
}

/// One stereo pair of a raw sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    /// The pair's timestamp (nanoseconds, the dataset's clock).
    pub stamp_ns: u64,
    /// The left image.
    pub left: PathBuf,
    /// The right image.
    pub right: PathBuf,
}

impl RawFrame {
    /// The timestamp in seconds.
    pub fn seconds(&self) -> f64 {
        stamp_seconds(self.stamp_ns)
    }
}

/// Nanoseconds to seconds. Epoch stamps (1.4e18 ns) keep about 0.2 µs in an `f64`.
pub fn stamp_seconds(stamp_ns: u64) -> f64 {
    // Whole seconds and the rest apart, so the sum is rounded once.
    (stamp_ns / 1_000_000_000) as f64 + (stamp_ns % 1_000_000_000) as f64 * 1e-9
}

/// Camera-0 poses in the ground truth's world frame, one per selected frame (`None` outside
/// the ground truth's time span or across a gap in it).
#[derive(Debug, Clone, PartialEq)]
pub struct RawGroundTruth {
    /// The ground-truth file.
    pub path: PathBuf,
    /// One pose per selected frame; `None` where the ground truth has none.
    pub poses: Vec<Option<Pose>>,
}

/// A raw stereo sequence: the rig, the selected pairs and their ground truth.
#[derive(Debug, Clone)]
pub struct RawStereoSequence {
    /// A short label, e.g. `euroc/V1_01_easy-standing`.
    pub name: String,
    /// The folder or file the sequence was read from.
    pub source: PathBuf,
    /// The raw rig.
    pub rig: RawStereoRig,
    /// The selected pairs in time order; `frame_numbers[i]` is the pair's index among all pairs.
    pub frames: Vec<RawFrame>,
    /// Each selected pair's index among all pairs.
    pub frame_numbers: Vec<usize>,
    /// Ground truth of the selected pairs, when the sequence has it.
    pub ground_truth: Option<RawGroundTruth>,
    /// Things a user should be told about how the data was read (defaults that were assumed).
    pub notes: Vec<String>,
}

impl RawStereoSequence {
    /// Number of selected pairs.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no pair is selected.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Decodes the `i`-th selected pair; each image must have its camera's calibrated size.
    pub fn load_raw(&self, i: usize) -> Result<(GrayImage, GrayImage), DatasetError> {
        let frame = &self.frames[i];
        let left = load_gray_png(&frame.left)?;
        let right = load_gray_png(&frame.right)?;
        for (image, path, camera) in [
            (&left, &frame.left, &self.rig.left),
            (&right, &frame.right, &self.rig.right),
        ] {
            let expected = (camera.width, camera.height);
            if image.size() != expected {
                return Err(DatasetError::FrameSizeChanged {
                    path: path.clone(),
                    found: image.size(),
                    expected,
                });
            }
        }
        Ok((left, right))
    }
}

/// Selects pairs `first ..= last`, every `step`-th, by their index among all pairs.
pub(crate) fn select_frames(
    all: Vec<RawFrame>,
    selection: FrameSelection,
    source: &Path,
) -> Result<(Vec<RawFrame>, Vec<usize>), DatasetError> {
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
    let total = all.len();
    let last = selection.last.unwrap_or(usize::MAX);
    let (numbers, frames): (Vec<usize>, Vec<RawFrame>) = all
        .into_iter()
        .enumerate()
        .filter(|(n, _)| *n >= selection.first && *n <= last)
        .filter(|(n, _)| (n - selection.first).is_multiple_of(selection.step))
        .unzip();
    if frames.is_empty() {
        return Err(DatasetError::Selection(format!(
            "no frames between {} and {} in {} (it has {total} stereo pairs, numbered from 0)",
            selection.first,
            selection.last.map_or("the end".into(), |l| l.to_string()),
            source.display()
        )));
    }
    Ok((frames, numbers))
}

/// A rotation block further than this from orthonormal (Frobenius norm of RᵀR − I), or a
/// last row further than this from (0 0 0 1), is not a rigid transform. Calibration files
/// print about ten digits, so a true rotation is within 1e-8.
pub const RIGID_TOLERANCE: f64 = 1e-4;

/// A 4×4 row-major homogeneous matrix as a rigid transform, or why it is not one.
pub fn rigid_from_row_major_4x4(values: &[f64]) -> Result<Pose, String> {
    if values.len() != 16 {
        return Err(format!("{} numbers, a 4×4 matrix has 16", values.len()));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err("a value is not a finite number".into());
    }
    let m = Matrix4::from_row_slice(values);
    let bottom = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
    if bottom
        .iter()
        .zip([0.0, 0.0, 0.0, 1.0])
        .any(|(a, b)| (a - b).abs() > RIGID_TOLERANCE)
    {
        return Err(format!(
            "last row is {bottom:?}, a rigid transform has (0, 0, 0, 1)"
        ));
    }
    rigid_from_parts(
        &m.fixed_view::<3, 3>(0, 0).into_owned(),
        &m.fixed_view::<3, 1>(0, 3).into_owned(),
    )
}

/// A rotation block and a translation as a rigid transform, or why it is not one.
pub fn rigid_from_parts(r: &Matrix3<f64>, t: &Vector3<f64>) -> Result<Pose, String> {
    let orthogonality = (r.transpose() * r - Matrix3::identity()).norm();
    let det = r.determinant();
    if orthogonality > RIGID_TOLERANCE || (det - 1.0).abs() > RIGID_TOLERANCE {
        return Err(format!(
            "the 3×3 block is not a rotation (‖RᵀR − I‖ = {orthogonality:.2e}, det = {det:.6}): \
             not a rigid transform"
        ));
    }
    let rotation = nearest_rotation(r).ok_or("the 3×3 block has no SVD")?;
    Ok(Pose::from_parts(
        Translation3::from(*t),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// One sample of a ground-truth CSV: a body pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPoseSample {
    /// Time of the sample (nanoseconds, the dataset's clock).
    pub stamp_ns: u64,
    /// The body's pose in the world frame.
    pub pose: Pose,
}

/// A quaternion whose norm is further than this from 1 is refused (the files print 6 digits).
const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Reads an ASL ground-truth CSV (`state_groundtruth_estimate0`, `vicon0`):
/// `t [ns], px, py, pz, qw, qx, qy, qz[, …]`, lines starting with `#` are comments, stamps
/// strictly increasing.
pub fn read_pose_csv(path: &Path) -> Result<Vec<BodyPoseSample>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    parse_pose_csv(&text, path)
}

/// [`read_pose_csv`] on text; `path` only names the source in errors.
pub fn parse_pose_csv(text: &str, path: &Path) -> Result<Vec<BodyPoseSample>, DatasetError> {
    let mut samples: Vec<BodyPoseSample> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = trimmed.split(',').map(str::trim).collect();
        if fields.len() < 8 {
            return Err(DatasetError::parse(
                path,
                line,
                format!(
                    "{} fields, expected at least 8 (t [ns], p xyz, q wxyz)",
                    fields.len()
                ),
            ));
        }
        let stamp_ns = parse_stamp(fields[0])
            .map_err(|m| DatasetError::parse(path, line, format!("timestamp: {m}")))?;
        let mut v = [0.0; 7];
        for (k, slot) in v.iter_mut().enumerate() {
            *slot = fields[k + 1]
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    DatasetError::parse(
                        path,
                        line,
                        format!(
                            "field {}: {:?} is not a finite number",
                            k + 2,
                            fields[k + 1]
                        ),
                    )
                })?;
        }
        let q = nalgebra::Quaternion::new(v[3], v[4], v[5], v[6]);
        if (q.norm() - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(DatasetError::parse(
                path,
                line,
                format!(
                    "quaternion (w x y z) = ({}, {}, {}, {}) has norm {:.4}, not 1",
                    v[3],
                    v[4],
                    v[5],
                    v[6],
                    q.norm()
                ),
            ));
        }
        if let Some(prev) = samples.last() {
            if stamp_ns <= prev.stamp_ns {
                return Err(DatasetError::parse(
                    path,
                    line,
                    format!(
                        "timestamp {stamp_ns} is not after the previous row's {}: rows must be in time order",
                        prev.stamp_ns
                    ),
                ));
            }
        }
        samples.push(BodyPoseSample {
            stamp_ns,
            pose: Pose::from_parts(
                Translation3::new(v[0], v[1], v[2]),
                UnitQuaternion::from_quaternion(q),
            ),
        });
    }
    if samples.is_empty() {
        return Err(DatasetError::Invalid {
            path: path.to_path_buf(),
            message: "no ground-truth rows".into(),
        });
    }
    Ok(samples)
}

/// A nanosecond timestamp: digits only.
pub(crate) fn parse_stamp(text: &str) -> Result<u64, String> {
    if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format!("{text:?} is not a whole number of nanoseconds"));
    }
    text.parse::<u64>()
        .map_err(|_| format!("{text:?} is too large"))
}

/// The ground truth is interpolated only between samples at most this far apart (ns): across
/// a longer gap (a tracking dropout) a frame has no ground truth. EuRoC's estimate runs at
/// 200 Hz and Vicon at 100 Hz, so 0.1 s is ten samples missing.
pub const MAX_INTERPOLATION_GAP_NS: u64 = 100_000_000;

/// Why a frame has no ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoGroundTruth {
    /// The frame is before the first sample.
    BeforeSpan,
    /// The frame is after the last sample.
    AfterSpan,
    /// The frame falls between samples further apart than [`MAX_INTERPOLATION_GAP_NS`].
    Gap,
}

/// The pose at `stamp_ns`, linearly interpolated in position and by slerp in rotation between
/// the two samples around it (exact at a sample), or why there is none.
pub fn interpolate_pose(samples: &[BodyPoseSample], stamp_ns: u64) -> Result<Pose, NoGroundTruth> {
    let (first, last) = match (samples.first(), samples.last()) {
        (Some(f), Some(l)) => (f, l),
        _ => return Err(NoGroundTruth::BeforeSpan),
    };
    if stamp_ns < first.stamp_ns {
        return Err(NoGroundTruth::BeforeSpan);
    }
    if stamp_ns > last.stamp_ns {
        return Err(NoGroundTruth::AfterSpan);
    }
    let after = samples.partition_point(|s| s.stamp_ns < stamp_ns);
    let b = &samples[after];
    if b.stamp_ns == stamp_ns {
        return Ok(b.pose);
    }
    let a = &samples[after - 1];
    let gap = b.stamp_ns - a.stamp_ns;
    if gap > MAX_INTERPOLATION_GAP_NS {
        return Err(NoGroundTruth::Gap);
    }
    let s = (stamp_ns - a.stamp_ns) as f64 / gap as f64;
    let position = a
        .pose
        .translation
        .vector
        .lerp(&b.pose.translation.vector, s);
    // Slerp along the shorter arc: q and −q are the same rotation.
    let qa = a.pose.rotation;
    let mut qb = b.pose.rotation;
    if qa.coords.dot(&qb.coords) < 0.0 {
        qb = UnitQuaternion::new_unchecked(-qb.into_inner());
    }
    let rotation = qa.try_slerp(&qb, s, 1e-12).unwrap_or(qa);
    Ok(Pose::from_parts(Translation3::from(position), rotation))
}

/// Camera-0 ground truth at each frame: body poses interpolated to the frame stamps, times
/// `body_from_cam0` (EuRoC's T_BS of cam0). Frames without ground truth are counted in a note.
pub fn ground_truth_at_frames(
    path: &Path,
    samples: &[BodyPoseSample],
    body_from_cam0: &Pose,
    frames: &[RawFrame],
    notes: &mut Vec<String>,
) -> RawGroundTruth {
    let mut counts = [0usize; 3];
    let poses = frames
        .iter()
        .map(|f| match interpolate_pose(samples, f.stamp_ns) {
            Ok(body) => Some(body * body_from_cam0),
            Err(why) => {
                counts[why as usize] += 1;
                None
            }
        })
        .collect();
    let span = match (samples.first(), samples.last()) {
        (Some(a), Some(b)) => format!(
            "{:.3} … {:.3} s",
            stamp_seconds(a.stamp_ns),
            stamp_seconds(b.stamp_ns)
        ),
        _ => String::new(),
    };
    for (n, what) in counts.iter().zip([
        format!("before the ground truth's span ({span})"),
        format!("after the ground truth's span ({span})"),
        format!(
            "in gaps of more than {} ms between ground-truth samples",
            MAX_INTERPOLATION_GAP_NS / 1_000_000
        ),
    ]) {
        if *n > 0 {
            notes.push(format!(
                "{n} frame(s) lie {what} of {}: they have no ground truth",
                path.display()
            ));
        }
    }
    RawGroundTruth {
        path: path.to_path_buf(),
        poses,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(stamp_ns: u64, x: f64, yaw: f64) -> BodyPoseSample {
        BodyPoseSample {
            stamp_ns,
            pose: Pose::from_parts(
                Translation3::new(x, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
        }
    }

    #[test]
    fn interpolation_is_linear_in_position_and_slerp_in_rotation() {
        let samples = [sample(1_000, 0.0, 0.0), sample(3_000, 2.0, 0.4)];
        let mid = interpolate_pose(&samples, 1_500).unwrap();
        assert!((mid.translation.x - 0.5).abs() < 1e-12);
        assert!((mid.rotation.angle() - 0.1).abs() < 1e-12);
        assert_eq!(interpolate_pose(&samples, 3_000).unwrap(), samples[1].pose);
        assert_eq!(
            interpolate_pose(&samples, 999),
            Err(NoGroundTruth::BeforeSpan)
        );
        assert_eq!(
            interpolate_pose(&samples, 3_001),
            Err(NoGroundTruth::AfterSpan)
        );
        let sparse = [
            sample(0, 0.0, 0.0),
            sample(MAX_INTERPOLATION_GAP_NS + 1, 1.0, 0.0),
        ];
        assert_eq!(interpolate_pose(&sparse, 5), Err(NoGroundTruth::Gap));
    }

    #[test]
    fn slerp_takes_the_short_way_when_the_quaternion_signs_differ() {
        let a = sample(0, 0.0, 0.2);
        let mut b = sample(10, 0.0, 0.4);
        b.pose.rotation = UnitQuaternion::new_unchecked(-b.pose.rotation.into_inner());
        let mid = interpolate_pose(&[a, b], 5).unwrap();
        assert!(
            (mid.rotation.angle() - 0.3).abs() < 1e-12,
            "{}",
            mid.rotation.angle()
        );
    }

    #[test]
    fn a_non_rigid_matrix_is_refused() {
        let mut m = [
            1.0, 0.0, 0.0, 0.1, 0.0, 1.0, 0.0, 0.2, 0.0, 0.0, 1.0, 0.3, 0.0, 0.0, 0.0, 1.0,
        ];
        let pose = rigid_from_row_major_4x4(&m).unwrap();
        assert_eq!(pose.translation.vector, Vector3::new(0.1, 0.2, 0.3));
        m[0] = 1.1;
        assert!(rigid_from_row_major_4x4(&m)
            .unwrap_err()
            .contains("not a rotation"));
        m[0] = 1.0;
        m[12] = 0.5;
        assert!(rigid_from_row_major_4x4(&m)
            .unwrap_err()
            .contains("last row"));
        // A reflection is orthonormal but not a rotation.
        let mut reflection = [0.0; 16];
        reflection[..].copy_from_slice(&[
            -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        assert!(rigid_from_row_major_4x4(&reflection).is_err());
        assert!(rigid_from_row_major_4x4(&m[..12]).is_err());
    }

    #[test]
    fn stamps_convert_to_seconds_with_sub_microsecond_precision() {
        let s = stamp_seconds(1_403_715_273_262_142_976);
        assert!((s - 1_403_715_273.262_143).abs() < 1e-6, "{s}");
        assert!(parse_stamp("12a").is_err());
        assert!(parse_stamp("-5").is_err());
        assert!(parse_stamp("").is_err());
    }
}
