//! Trajectory files: KITTI (12 numbers a line, row-major 3×4 `[R | t]`), the 13-column variant
//! with a leading frame index, TUM (`t tx ty tz qx qy qz qw`), and EuRoC's ground-truth CSV
//! (`t [ns], px, py, pz, qw, qx, qy, qz[, …]`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use vo_geometry::{pose_from_row_major_3x4, pose_to_row_major_3x4, Pose};

use crate::DatasetError;

/// A quaternion whose norm is further than this from 1 is not a rotation (TUM files).
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
/// A pose file's layout.
pub enum TrajectoryFormat {
    /// 12 numbers a line: a row-major 3×4 pose.
    Kitti,
    /// A frame index, then the 12 KITTI numbers.
    Kitti13,
    /// `timestamp tx ty tz qx qy qz qw`; lines starting with `#` are comments.
    Tum,
    /// EuRoC / ASL CSV (`state_groundtruth_estimate0/data.csv`): `t [ns], px, py, pz, qw, qx,
    /// qy, qz`, then any further columns (velocity, biases), which are ignored.
    Euroc,
}

impl TrajectoryFormat {
    /// Numbers per line (EuRoC: at least this many).
    pub fn columns(self) -> usize {
        match self {
            Self::Kitti => 12,
            Self::Kitti13 => 13,
            Self::Tum | Self::Euroc => 8,
        }
    }

    /// The format with this many numbers per line.
    pub fn from_columns(n: usize) -> Option<Self> {
        [Self::Kitti, Self::Kitti13, Self::Tum]
            .into_iter()
            .find(|f| f.columns() == n)
    }
}

impl std::str::FromStr for TrajectoryFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "kitti" => Ok(Self::Kitti),
            "kitti13" => Ok(Self::Kitti13),
            "tum" => Ok(Self::Tum),
            "euroc" => Ok(Self::Euroc),
            _ => Err(format!(
                "unknown trajectory format {s:?} (kitti, kitti13, tum or euroc)"
            )),
        }
    }
}

impl std::fmt::Display for TrajectoryFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Kitti => "kitti",
            Self::Kitti13 => "kitti13",
            Self::Tum => "tum",
            Self::Euroc => "euroc",
        })
    }
}

/// The header line of a written EuRoC CSV, as the dataset's own files name the columns.
const EUROC_HEADER: &str =
    "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n";

/// Seconds as EuRoC's whole nanoseconds.
fn stamp_ns(seconds: f64) -> u64 {
    (seconds * 1e9).round() as u64
}

/// Whether text reads as an EuRoC CSV: its header names EuRoC's columns, or its first data line
/// is comma-separated, at least 8 fields, led by a whole number of nanoseconds (16 digits or
/// more: a TUM file's seconds have a decimal point or far fewer digits).
fn looks_like_euroc(text: &str) -> bool {
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if line.starts_with('#') {
            if line.contains("p_RS_R_x") {
                return true;
            }
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        return fields.len() >= 8
            && fields[0].len() >= 16
            && fields[0].bytes().all(|b| b.is_ascii_digit());
    }
    false
}

/// The largest frame index a 13-column file may carry: every whole number up to 2^53 is exact
/// in an f64, so no two indices read the same.
const MAX_FRAME_INDEX: f64 = 9_007_199_254_740_992.0;

/// A sequence of camera poses `T_w_c`, with what the file says about when each was taken: a
/// timestamp in seconds (TUM, or a 12-column KITTI file given its `times.txt`) and/or a frame
/// index (13-column KITTI). A plain 12-column file has neither: line i is frame i.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The poses, in file order.
    pub poses: Vec<Pose>,
    /// Seconds, one per pose, non-decreasing.
    pub stamps: Option<Vec<f64>>,
    /// Frame numbers, one per pose, strictly increasing (13-column KITTI files).
    pub frame_indices: Option<Vec<usize>>,
}

impl Trajectory {
    /// Poses without timestamps or frame indices.
    pub fn new(poses: Vec<Pose>) -> Self {
        Self {
            poses,
            stamps: None,
            frame_indices: None,
        }
    }

    /// Poses with a timestamp (seconds) each.
    pub fn with_stamps(poses: Vec<Pose>, stamps: Vec<f64>) -> Self {
        Self {
            poses,
            stamps: Some(stamps),
            frame_indices: None,
        }
    }

    /// The frame number of each pose: the 13-column file's index, or else the pose's position
    /// in the file (KITTI's convention: line i of a 12-column file is frame i).
    pub fn frame_numbers(&self) -> Vec<usize> {
        match &self.frame_indices {
            Some(indices) => indices.clone(),
            None => (0..self.poses.len()).collect(),
        }
    }

    /// The first pose (position, frame index) whose frame index `format` cannot keep: a
    /// 12-column KITTI file has no index column, so line i reads back as frame i, and a
    /// trajectory with skipped frames (or starting after frame 0) would change meaning. The
    /// other formats keep the indices (kitti13 as a column; TUM and EuRoC as times).
    pub fn frame_index_lost_in(&self, format: TrajectoryFormat) -> Option<(usize, usize)> {
        if format != TrajectoryFormat::Kitti {
            return None;
        }
        self.frame_indices
            .as_ref()?
            .iter()
            .enumerate()
            .find(|&(line, &frame)| line != frame)
            .map(|(line, &frame)| (line, frame))
    }

    /// Gives each pose the time of its frame from a KITTI `times.txt` (`times[frame]`, the frame
    /// being the 13-column index or the line number). `times_path` names the file in errors.
    pub fn set_stamps_from_times(
        &mut self,
        times: &[f64],
        times_path: &Path,
    ) -> Result<(), DatasetError> {
        let frames = self.frame_numbers();
        if let Some(&last) = frames.last() {
            if last >= times.len() {
                return Err(DatasetError::Invalid {
                    path: times_path.to_path_buf(),
                    message: format!(
                        "{} timestamps, but the trajectory has a pose for frame {last}",
                        times.len()
                    ),
                });
            }
        }
        self.stamps = Some(frames.iter().map(|&f| times[f]).collect());
        Ok(())
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there is no pose.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Reads a trajectory file; `format = None` detects it from the first data line's columns.
    pub fn read(path: &Path, format: Option<TrajectoryFormat>) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
        Self::parse(&text, path, format)
    }

    /// Parses trajectory text; `path` only names the source in errors.
    pub fn parse(
        text: &str,
        path: &Path,
        format: Option<TrajectoryFormat>,
    ) -> Result<Self, DatasetError> {
        Self::parse_detecting(text, path, format).map(|(trajectory, _)| trajectory)
    }

    /// [`Trajectory::parse`], also returning the format read (given or detected; `None` for a
    /// file without a pose line).
    pub fn parse_detecting(
        text: &str,
        path: &Path,
        format: Option<TrajectoryFormat>,
    ) -> Result<(Self, Option<TrajectoryFormat>), DatasetError> {
        if format == Some(TrajectoryFormat::Euroc) || (format.is_none() && looks_like_euroc(text)) {
            // A file of comments only is an empty trajectory, as in the other formats (the
            // ground-truth reader of a dataset refuses it, which is another matter).
            let has_rows = text
                .lines()
                .map(str::trim)
                .any(|l| !l.is_empty() && !l.starts_with('#'));
            if !has_rows {
                return Ok((
                    Self::with_stamps(Vec::new(), Vec::new()),
                    Some(TrajectoryFormat::Euroc),
                ));
            }
            let samples = crate::raw_stereo::parse_pose_csv(text, path)?;
            let (stamps, poses) = samples
                .iter()
                .map(|s| (crate::raw_stereo::stamp_seconds(s.stamp_ns), s.pose))
                .unzip();
            return Ok((
                Self::with_stamps(poses, stamps),
                Some(TrajectoryFormat::Euroc),
            ));
        }
        let mut format = format;
        let mut poses = Vec::new();
        let mut stamps = Vec::new();
        let mut frame_indices: Vec<usize> = Vec::new();
        let mut numbers = Vec::with_capacity(13);
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            let trimmed = line.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            numbers.clear();
            for token in trimmed.split(|c: char| c.is_whitespace() || c == ',') {
                if token.is_empty() {
                    continue;
                }
                let v: f64 = token.parse().map_err(|_| {
                    DatasetError::parse(path, line_no, format!("not a number: {token:?}"))
                })?;
                if !v.is_finite() {
                    return Err(DatasetError::parse(
                        path,
                        line_no,
                        format!("non-finite number {token:?}"),
                    ));
                }
                numbers.push(v);
                if numbers.len() > 13 {
                    break;
                }
            }
            let fmt = match format {
                Some(f) => f,
                None => {
                    let detected = TrajectoryFormat::from_columns(numbers.len()).ok_or_else(|| {
                        DatasetError::parse(
                            path,
                            line_no,
                            format!(
                                "{} numbers: not a known trajectory format (12 kitti, 13 kitti13, 8 tum)",
                                numbers.len()
                            ),
                        )
                    })?;
                    format = Some(detected);
                    detected
                }
            };
            if numbers.len() != fmt.columns() {
                return Err(DatasetError::parse(
                    path,
                    line_no,
                    format!(
                        "expected {} numbers ({fmt} format), found {}",
                        fmt.columns(),
                        if numbers.len() > 13 {
                            "more than 13".to_string()
                        } else {
                            numbers.len().to_string()
                        }
                    ),
                ));
            }
            let (stamp, pose) = match fmt {
                TrajectoryFormat::Kitti | TrajectoryFormat::Kitti13 => {
                    let offset = fmt.columns() - 12;
                    let mut m = [0.0; 12];
                    m.copy_from_slice(&numbers[offset..]);
                    let pose = pose_from_row_major_3x4(&m).ok_or_else(|| {
                        DatasetError::parse(
                            path,
                            line_no,
                            "rotation block is not a rotation matrix",
                        )
                    })?;
                    if offset == 1 {
                        let index = frame_index(numbers[0], frame_indices.last().copied())
                            .map_err(|message| DatasetError::parse(path, line_no, message))?;
                        frame_indices.push(index);
                    }
                    (None, pose)
                }
                // Read as a whole above; a line-by-line reading would miss its header.
                TrajectoryFormat::Euroc => {
                    return Err(DatasetError::parse(path, line_no, "an EuRoC CSV line"))
                }
                TrajectoryFormat::Tum => {
                    let q = Quaternion::new(numbers[7], numbers[4], numbers[5], numbers[6]);
                    if (q.norm() - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                        return Err(DatasetError::parse(
                            path,
                            line_no,
                            format!("quaternion norm {} is not 1", q.norm()),
                        ));
                    }
                    let pose = Pose::from_parts(
                        Translation3::new(numbers[1], numbers[2], numbers[3]),
                        UnitQuaternion::from_quaternion(q),
                    );
                    (Some(numbers[0]), pose)
                }
            };
            if let Some(s) = stamp {
                if let Some(&prev) = stamps.last() {
                    if s < prev {
                        return Err(DatasetError::parse(
                            path,
                            line_no,
                            format!("stamp {s} is before the previous one ({prev})"),
                        ));
                    }
                }
                stamps.push(s);
            }
            poses.push(pose);
        }
        let trajectory = Self {
            stamps: (!stamps.is_empty()).then_some(stamps),
            frame_indices: (!frame_indices.is_empty()).then_some(frame_indices),
            poses,
        };
        Ok((trajectory, format))
    }

    /// [`Trajectory::read`], also returning the format read (given or detected).
    pub fn read_detecting(
        path: &Path,
        format: Option<TrajectoryFormat>,
    ) -> Result<(Self, Option<TrajectoryFormat>), DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
        Self::parse_detecting(&text, path, format)
    }

    /// Checks that a pose file has (at least) one pose per frame of a sequence.
    pub fn require_len(&self, path: &Path, frames: usize) -> Result<(), DatasetError> {
        if self.poses.len() < frames {
            return Err(DatasetError::TooFewPoses {
                path: PathBuf::from(path),
                found: self.poses.len(),
                expected: frames,
            });
        }
        Ok(())
    }

    /// The file text: exactly one line per pose. kitti13 writes the frame indices, or numbers
    /// the lines from 0 without them; TUM writes the stamps, or else spaces the frames by
    /// `default_interval_s` (frame index × interval, so gaps between frames stay).
    pub fn to_text(&self, format: TrajectoryFormat, default_interval_s: f64) -> String {
        let mut out = String::with_capacity(self.poses.len() * 130);
        for (i, pose) in self.poses.iter().enumerate() {
            let stamp = self.stamps.as_ref().map(|s| s[i]);
            let frame = self.frame_indices.as_ref().map_or(i, |f| f[i]);
            match format {
                TrajectoryFormat::Kitti | TrajectoryFormat::Kitti13 => {
                    if format == TrajectoryFormat::Kitti13 {
                        let _ = write!(out, "{frame} ");
                    }
                    let m = pose_to_row_major_3x4(pose);
                    for (k, v) in m.iter().enumerate() {
                        let sep = if k == 11 { "\n" } else { " " };
                        let _ = write!(out, "{v:.9e}{sep}");
                    }
                }
                TrajectoryFormat::Euroc => {
                    if i == 0 {
                        out.push_str(EUROC_HEADER);
                    }
                    let t = pose.translation.vector;
                    let q = pose.rotation.coords; // (i, j, k, w)
                    let stamp = stamp.unwrap_or(frame as f64 * default_interval_s);
                    let _ = writeln!(
                        out,
                        "{},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}",
                        stamp_ns(stamp),
                        t.x,
                        t.y,
                        t.z,
                        q[3],
                        q[0],
                        q[1],
                        q[2]
                    );
                }
                TrajectoryFormat::Tum => {
                    let t = pose.translation.vector;
                    let q = pose.rotation.coords; // (i, j, k, w)
                    let stamp = stamp.unwrap_or(frame as f64 * default_interval_s);
                    let _ = writeln!(
                        out,
                        "{stamp:.6} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e}",
                        t.x, t.y, t.z, q[0], q[1], q[2], q[3]
                    );
                }
            }
        }
        out
    }

    /// Why this trajectory cannot be written as `format` and read back, if it cannot: an
    /// EuRoC CSV needs strictly increasing, non-negative nanosecond stamps.
    pub fn unwritable_as(
        &self,
        format: TrajectoryFormat,
        default_interval_s: f64,
    ) -> Option<String> {
        if format != TrajectoryFormat::Euroc {
            return None;
        }
        let mut previous: Option<u64> = None;
        for i in 0..self.poses.len() {
            let frame = self.frame_indices.as_ref().map_or(i, |f| f[i]);
            let stamp = self
                .stamps
                .as_ref()
                .map_or(frame as f64 * default_interval_s, |s| s[i]);
            if !(stamp >= 0.0 && stamp * 1e9 < u64::MAX as f64) {
                return Some(format!(
                    "pose {i}: stamp {stamp} s is not a nanosecond time EuRoC's CSV can hold"
                ));
            }
            let ns = stamp_ns(stamp);
            if previous.is_some_and(|p| ns <= p) {
                return Some(format!(
                    "pose {i}: stamp {stamp} s is not after the previous one: EuRoC's CSV needs increasing stamps"
                ));
            }
            previous = Some(ns);
        }
        None
    }

    /// Writes the trajectory atomically.
    pub fn write(
        &self,
        path: &Path,
        format: TrajectoryFormat,
        default_interval_s: f64,
    ) -> Result<(), DatasetError> {
        let counts = [
            ("stamps", self.stamps.as_ref().map(Vec::len)),
            ("frame indices", self.frame_indices.as_ref().map(Vec::len)),
        ];
        for (what, count) in counts {
            if let Some(n) = count.filter(|&n| n != self.poses.len()) {
                return Err(DatasetError::Invalid {
                    path: path.to_path_buf(),
                    message: format!("{n} {what} for {} poses", self.poses.len()),
                });
            }
        }
        if let Some(message) = self.unwritable_as(format, default_interval_s) {
            return Err(DatasetError::Invalid {
                path: path.to_path_buf(),
                message,
            });
        }
        crate::write_atomic(path, self.to_text(format, default_interval_s).as_bytes())
    }
}

/// A 13-column line's frame index: a whole number ≥ 0, greater than the previous line's.
fn frame_index(value: f64, previous: Option<usize>) -> Result<usize, String> {
    if value < 0.0 || value.fract() != 0.0 || value > MAX_FRAME_INDEX {
        return Err(format!(
            "frame index {value} is not a whole number from 0 to 2^53 (kitti13: the first column is the frame index)"
        ));
    }
    let index = usize::try_from(value as u64)
        .map_err(|_| format!("frame index {value} is too large for this machine"))?;
    match previous {
        Some(prev) if index == prev => Err(format!(
            "frame index {index} repeats the previous pose line's: each frame may have one pose"
        )),
        Some(prev) if index < prev => Err(format!(
            "frame index {index} is before the previous pose line's ({prev}): frame indices must increase"
        )),
        _ => Ok(index),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn sample() -> Trajectory {
        Trajectory::new(
            (0..5)
                .map(|i| {
                    let f = f64::from(i);
                    Pose::new(
                        Vector3::new(0.1 * f, -0.02 * f, 1.5 * f),
                        Vector3::new(0.01 * f, 0.03 * f, -0.02 * f),
                    )
                })
                .collect(),
        )
    }

    fn assert_close(a: &Trajectory, b: &Trajectory) {
        assert_eq!(a.len(), b.len());
        for (p, q) in a.poses.iter().zip(&b.poses) {
            assert!((p.to_homogeneous() - q.to_homogeneous()).norm() < 1e-8);
        }
    }

    /// EuRoC's own ground-truth file is detected (header and nanosecond stamps), read as
    /// seconds with `qw` first, and written back to the same poses and stamps.
    #[test]
    fn euroc_csv_is_detected_read_and_written_back() {
        let path =
            crate::testdata::carried_euroc_dir().join("mav0/state_groundtruth_estimate0/data.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        let (gt, format) = Trajectory::parse_detecting(&text, &path, None).unwrap();
        assert_eq!(format, Some(TrajectoryFormat::Euroc));
        let stamps = gt.stamps.clone().unwrap();
        // First row: 1403715273262142976 ns, p = (0.878895, 2.1834, 0.948427), q_w = 0.069433.
        assert!(
            (stamps[0] - 1_403_715_273.262_143).abs() < 1e-6,
            "{}",
            stamps[0]
        );
        let p = gt.poses[0].translation.vector;
        assert!((p - Vector3::new(0.878895, 2.1834, 0.948427)).norm() < 1e-12);
        assert!((gt.poses[0].rotation.w.abs() - 0.069433).abs() < 1e-4);
        // Without its header it is still told from TUM by its nanosecond stamps.
        let headless: String = text.lines().skip(1).map(|l| format!("{l}\n")).collect();
        let (_, format) = Trajectory::parse_detecting(&headless, &path, None).unwrap();
        assert_eq!(format, Some(TrajectoryFormat::Euroc));
        let written = gt.to_text(TrajectoryFormat::Euroc, 0.05);
        let back = Trajectory::parse(&written, &path, None).unwrap();
        assert_close(&gt, &back);
        for (a, b) in stamps.iter().zip(back.stamps.unwrap()) {
            assert!((a - b).abs() < 1e-6);
        }
        // No rows: an empty trajectory, which writes and reads back.
        let empty = Trajectory::parse("", &path, Some(TrajectoryFormat::Euroc)).unwrap();
        assert!(empty.is_empty());
        let header_only = empty.to_text(TrajectoryFormat::Euroc, 0.05);
        assert!(
            Trajectory::parse(&header_only, &path, Some(TrajectoryFormat::Euroc))
                .unwrap()
                .is_empty()
        );
        // A bad row is named by its line.
        let bad = text.replacen("0.878895", "x", 1);
        let e = Trajectory::parse(&bad, &path, Some(TrajectoryFormat::Euroc)).unwrap_err();
        assert!(e.to_string().contains(":2"), "{e}");
    }

    #[test]
    fn every_format_round_trips_with_one_line_per_pose() {
        let traj = sample();
        for format in [
            TrajectoryFormat::Kitti,
            TrajectoryFormat::Kitti13,
            TrajectoryFormat::Tum,
        ] {
            let text = traj.to_text(format, 0.1);
            assert_eq!(text.lines().count(), traj.len(), "{format}");
            let back = Trajectory::parse(&text, Path::new("t.txt"), None).unwrap();
            assert_close(&traj, &back);
            match format {
                TrajectoryFormat::Kitti => {
                    assert!(back.stamps.is_none() && back.frame_indices.is_none())
                }
                TrajectoryFormat::Kitti13 => {
                    assert!(back.stamps.is_none());
                    assert_eq!(back.frame_indices.unwrap(), vec![0, 1, 2, 3, 4])
                }
                TrajectoryFormat::Tum => {
                    assert!(back.frame_indices.is_none());
                    assert!((back.stamps.unwrap()[3] - 0.3).abs() < 1e-9)
                }
                TrajectoryFormat::Euroc => unreachable!("not in the list"),
            }
        }
    }

    #[test]
    fn malformed_lines_name_file_and_line() {
        let good = sample().to_text(TrajectoryFormat::Kitti, 0.1);
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        lines[2] = lines[2].replacen(' ', " abc ", 1);
        let err = Trajectory::parse(&lines.join("\n"), Path::new("p.txt"), None).unwrap_err();
        assert!(err.to_string().starts_with("p.txt:3:"), "{err}");

        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        lines[1] = lines[1]
            .replacen(' ', " nan ", 1)
            .rsplit_once(' ')
            .unwrap()
            .0
            .to_string();
        let err = Trajectory::parse(&lines.join("\n"), Path::new("p.txt"), None).unwrap_err();
        assert!(
            err.to_string().contains("p.txt:2") && err.to_string().contains("non-finite"),
            "{err}"
        );

        let err = Trajectory::parse("1 2 3\n", Path::new("p.txt"), None).unwrap_err();
        assert!(err.to_string().contains("p.txt:1"), "{err}");
        // A line of the wrong width in the middle of a file.
        let text = format!("{good}1 0 0 0 0 1 0 0 0 0 1\n");
        let err = Trajectory::parse(&text, Path::new("p.txt"), None).unwrap_err();
        assert!(
            err.to_string().contains("p.txt:6") && err.to_string().contains("expected 12"),
            "{err}"
        );
    }

    #[test]
    fn too_few_poses_for_the_frames() {
        let traj = sample();
        assert!(traj.require_len(Path::new("gt.txt"), 5).is_ok());
        let err = traj
            .require_len(Path::new("gt.txt"), 6)
            .unwrap_err()
            .to_string();
        assert_eq!(err, "gt.txt: 5 poses for 6 frames");
    }

    #[test]
    fn tum_rejects_bad_quaternion_and_accepts_comments() {
        let text = "# timestamp tx ty tz qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 2\n";
        let err = Trajectory::parse(text, Path::new("t.tum"), None)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("t.tum:3") && err.contains("quaternion"),
            "{err}"
        );
    }

    fn kitti13_lines(indices: &[&str]) -> String {
        let pose = " 1 0 0 0 0 1 0 0 0 0 1 0\n";
        indices.iter().map(|i| format!("{i}{pose}")).collect()
    }

    #[test]
    fn kitti13_keeps_its_frame_indices_and_refuses_repeats_and_reversals() {
        // A comment and a blank line do not count: the errors name the file's own line numbers.
        let text = format!(
            "# frame r00 ...\n\n{}",
            kitti13_lines(&["2", "3", "7.0", "8"])
        );
        let (t, format) = Trajectory::parse_detecting(&text, Path::new("e.txt"), None).unwrap();
        assert_eq!(format, Some(TrajectoryFormat::Kitti13));
        assert_eq!(t.frame_indices.as_deref(), Some(&[2, 3, 7, 8][..]));
        assert_eq!(t.frame_numbers(), vec![2, 3, 7, 8]);
        assert!(t.stamps.is_none());

        let duplicate = format!("# c\n{}", kitti13_lines(&["0", "1", "1", "2"]));
        let err = Trajectory::parse(&duplicate, Path::new("e.txt"), None)
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("e.txt:4: frame index 1 repeats"), "{err}");
        let decreasing = kitti13_lines(&["0", "5", "4"]);
        let err = Trajectory::parse(&decreasing, Path::new("e.txt"), None)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("e.txt:3: frame index 4 is before the previous pose line's (5)"),
            "{err}"
        );
        for bad in ["-1", "2.5", "1e300"] {
            let text = kitti13_lines(&["0", bad]);
            let err = Trajectory::parse(&text, Path::new("e.txt"), None)
                .unwrap_err()
                .to_string();
            assert!(
                err.starts_with("e.txt:2: frame index") && err.contains("whole number"),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn only_12_column_kitti_loses_frame_indices_that_are_not_the_line_numbers() {
        let skipped =
            Trajectory::parse(&kitti13_lines(&["0", "1", "5"]), Path::new("e"), None).unwrap();
        assert_eq!(
            skipped.frame_index_lost_in(TrajectoryFormat::Kitti),
            Some((2, 5))
        );
        for kept in [
            TrajectoryFormat::Kitti13,
            TrajectoryFormat::Tum,
            TrajectoryFormat::Euroc,
        ] {
            assert_eq!(skipped.frame_index_lost_in(kept), None, "{kept}");
        }
        // Starting after frame 0 moves every line too.
        let late = Trajectory::parse(&kitti13_lines(&["3", "4"]), Path::new("e"), None).unwrap();
        assert_eq!(
            late.frame_index_lost_in(TrajectoryFormat::Kitti),
            Some((0, 3))
        );
        // Indices 0, 1, 2 are what the lines say anyway; a 12-column file has none to lose.
        let dense =
            Trajectory::parse(&kitti13_lines(&["0", "1", "2"]), Path::new("e"), None).unwrap();
        assert_eq!(dense.frame_index_lost_in(TrajectoryFormat::Kitti), None);
        let plain = Trajectory::new(dense.poses.clone());
        assert_eq!(plain.frame_index_lost_in(TrajectoryFormat::Kitti), None);
    }

    #[test]
    fn frame_indices_survive_writing_and_set_tum_times() {
        let text = kitti13_lines(&["3", "4", "9"]);
        let t = Trajectory::parse(&text, Path::new("e.txt"), None).unwrap();
        let back = Trajectory::parse(
            &t.to_text(TrajectoryFormat::Kitti13, 0.1),
            Path::new("w.txt"),
            None,
        )
        .unwrap();
        assert_eq!(back.frame_indices, t.frame_indices);
        // TUM without times: the frame index times the interval, so the gap stays.
        let tum = Trajectory::parse(&t.to_text(TrajectoryFormat::Tum, 0.1), Path::new("w"), None)
            .unwrap();
        let stamps = tum.stamps.unwrap();
        assert!((stamps[0] - 0.3).abs() < 1e-9 && (stamps[2] - 0.9).abs() < 1e-9);
        // A TUM file written as kitti13 is numbered by line: seconds are not frame indices.
        let from_tum = Trajectory::parse(
            "0.5 0 0 0 0 0 0 1\n0.5 1 0 0 0 0 0 1\n",
            Path::new("t.tum"),
            None,
        )
        .unwrap()
        .to_text(TrajectoryFormat::Kitti13, 0.1);
        let back = Trajectory::parse(&from_tum, Path::new("w"), None).unwrap();
        assert_eq!(back.frame_indices.as_deref(), Some(&[0, 1][..]));
    }

    #[test]
    fn times_give_each_frame_its_stamp() {
        let times = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
        let mut t =
            Trajectory::parse(&kitti13_lines(&["3", "4", "9"]), Path::new("e"), None).unwrap();
        t.set_stamps_from_times(&times, Path::new("times.txt"))
            .unwrap();
        assert_eq!(t.stamps.as_deref(), Some(&[0.3, 0.4, 0.9][..]));
        let mut plain = sample();
        plain
            .set_stamps_from_times(&times, Path::new("times.txt"))
            .unwrap();
        assert_eq!(plain.stamps.as_deref(), Some(&times[..5]));
        let err = t
            .set_stamps_from_times(&times[..9], Path::new("times.txt"))
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "times.txt: 9 timestamps, but the trajectory has a pose for frame 9"
        );
    }
}
