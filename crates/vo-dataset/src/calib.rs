//! KITTI odometry `calib.txt`: labelled lines `P0:` … `P3:` (3×4 projection matrices of the
//! rectified cameras, row-major) and optionally `Tr:` (velodyne → camera 0).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix3x4, Vector3};
use vo_geometry::{PinholeCamera, StereoRig};

use crate::selection::CameraPair;
use crate::DatasetError;

/// Projection matrices further than this from sharing intrinsics are not a rectified pair.
const INTRINSICS_MATCH_TOLERANCE_PX: f64 = 1e-3;

/// The parsed contents of a `calib.txt`.
#[derive(Debug, Clone)]
pub struct KittiCalib {
    /// The file it was read from.
    pub path: PathBuf,
    /// `P0` … `P3`, where present.
    pub projections: [Option<Matrix3x4<f64>>; 4],
    /// `Tr`, where present.
    pub velodyne_to_cam0: Option<Matrix3x4<f64>>,
}

impl KittiCalib {
    /// Reads and parses a `calib.txt`.
    pub fn read(path: &Path) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Reads only the `P{camera}:` line (the other projections and `Tr` stay `None`): a
    /// monocular run neither needs the other cameras nor fails on them.
    pub fn read_camera(path: &Path, camera: usize) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
        Self::parse_labels(&text, path, Some(camera))
    }

    /// Parses calib text; `path` only names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, DatasetError> {
        Self::parse_labels(text, path, None)
    }

    /// Parses every known label, or with `only_camera` just that camera's `P` line.
    fn parse_labels(
        text: &str,
        path: &Path,
        only_camera: Option<usize>,
    ) -> Result<Self, DatasetError> {
        let wanted_label = only_camera.map(|c| format!("P{c}"));
        let mut calib = KittiCalib {
            path: path.to_path_buf(),
            projections: [None; 4],
            velodyne_to_cam0: None,
        };
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            let trimmed = line.trim();
            if trimmed.is_empty() {
                continue;
            }
            let Some((label, values)) = trimmed.split_once(':') else {
                return Err(DatasetError::parse(
                    path,
                    line_no,
                    "expected a labelled line such as `P0: <12 numbers>`",
                ));
            };
            if wanted_label
                .as_deref()
                .is_some_and(|wanted| wanted != label.trim())
            {
                continue;
            }
            let slot = match label.trim() {
                "P0" => &mut calib.projections[0],
                "P1" => &mut calib.projections[1],
                "P2" => &mut calib.projections[2],
                "P3" => &mut calib.projections[3],
                "Tr" => &mut calib.velodyne_to_cam0,
                // Other tools add labels of their own; they do not concern the stereo rig.
                _ => continue,
            };
            if slot.is_some() {
                return Err(DatasetError::parse(
                    path,
                    line_no,
                    format!("`{}` appears twice", label.trim()),
                ));
            }
            *slot = Some(parse_3x4(values, path, line_no, label.trim())?);
        }
        Ok(calib)
    }

    fn projection(&self, index: usize) -> Result<&Matrix3x4<f64>, DatasetError> {
        self.projections[index]
            .as_ref()
            .ok_or_else(|| DatasetError::Invalid {
                path: self.path.clone(),
                message: format!("no `P{index}:` line (needed for camera {index})"),
            })
    }

    /// Camera `index`'s intrinsics, the inverse of its intrinsic block and its centre in the
    /// camera-0 frame. KITTI writes `P_i = K [I | t_i]`, so the centre is `−K⁻¹ P_i[:, 3]`.
    fn camera_and_centre(
        &self,
        index: usize,
    ) -> Result<(PinholeCamera, Matrix3<f64>, Vector3<f64>), DatasetError> {
        let p = self.projection(index)?;
        let k: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
        let invalid = |message: String| DatasetError::Invalid {
            path: self.path.clone(),
            message,
        };
        let (fx, fy, cx, cy) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]);
        if !(fx > 0.0 && fy > 0.0) {
            return Err(invalid(format!("P{index} has non-positive focal length")));
        }
        let k_inv = k
            .try_inverse()
            .ok_or_else(|| invalid(format!("P{index} has a singular intrinsic block")))?;
        let centre = camera_centre(&k_inv, p);
        Ok((PinholeCamera { fx, fy, cx, cy }, k_inv, centre))
    }

    /// One camera for a monocular run: its intrinsics and its centre in the camera-0 frame
    /// (metres; zero for camera 0). Reads `P{index}` only.
    pub fn mono_camera(&self, index: usize) -> Result<(PinholeCamera, [f64; 3]), DatasetError> {
        let (camera, _, centre) = self.camera_and_centre(index)?;
        Ok((camera, [centre.x, centre.y, centre.z]))
    }

    /// Derives the rectified stereo rig of a camera pair for images of `width`×`height`.
    ///
    /// KITTI writes `P_i = K [I | t_i]`, so camera i's centre in the camera-0 frame is
    /// `−K⁻¹ P_i[:, 3]`; for the grayscale pair the baseline reduces to `−P1[0][3]/P1[0][0]`.
    pub fn stereo_rig(
        &self,
        pair: CameraPair,
        width: u32,
        height: u32,
    ) -> Result<StereoRig, DatasetError> {
        let (li, ri) = pair.camera_indices();
        let pl = self.projection(li)?;
        let pr = self.projection(ri)?;
        let kl: Matrix3<f64> = pl.fixed_view::<3, 3>(0, 0).into_owned();
        let kr: Matrix3<f64> = pr.fixed_view::<3, 3>(0, 0).into_owned();
        let invalid = |message: String| DatasetError::Invalid {
            path: self.path.clone(),
            message,
        };
        if (kl - kr).abs().max() > INTRINSICS_MATCH_TOLERANCE_PX {
            return Err(invalid(format!(
                "P{li} and P{ri} have different intrinsics: not a rectified pair"
            )));
        }
        let (camera, k_inv, left_centre) = self.camera_and_centre(li)?;
        let right_centre = camera_centre(&k_inv, pr);
        let baseline = right_centre.x - left_centre.x;
        if baseline.is_nan() || baseline <= 0.0 {
            return Err(invalid(format!(
                "P{ri} is not to the right of P{li} (baseline {baseline} m)"
            )));
        }
        Ok(StereoRig {
            camera,
            baseline,
            width,
            height,
            left_offset_in_cam0: [left_centre.x, left_centre.y, left_centre.z],
            left_rotation_in_cam0: vo_geometry::IDENTITY_ROWS,
        })
    }
}

/// A camera's centre `−K⁻¹ P[:, 3]` in the camera-0 frame. The `+ 0.0` after the negation
/// turns −0.0 into 0.0 for display (camera 0 printed as `-0.0000` when it came first).
fn camera_centre(k_inv: &Matrix3<f64>, p: &Matrix3x4<f64>) -> Vector3<f64> {
    (-(k_inv * p.column(3))).add_scalar(0.0)
}

fn parse_3x4(
    values: &str,
    path: &Path,
    line_no: usize,
    label: &str,
) -> Result<Matrix3x4<f64>, DatasetError> {
    let mut numbers = Vec::with_capacity(12);
    for token in values.split_whitespace() {
        let v: f64 = token.parse().map_err(|_| {
            DatasetError::parse(path, line_no, format!("`{label}`: not a number: {token:?}"))
        })?;
        if !v.is_finite() {
            return Err(DatasetError::parse(
                path,
                line_no,
                format!("`{label}`: non-finite number {token:?}"),
            ));
        }
        numbers.push(v);
    }
    if numbers.len() != 12 {
        return Err(DatasetError::parse(
            path,
            line_no,
            format!("`{label}`: expected 12 numbers, found {}", numbers.len()),
        ));
    }
    Ok(Matrix3x4::from_row_slice(&numbers))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The calibration of KITTI odometry sequence 00 (all four cameras).
    const FULL_CALIB: &str = "\
P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P2: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03
P3: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.372877000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 2.369057000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.915215000000e-03
Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 -7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01
";

    #[test]
    fn grayscale_rig_from_p0_p1() {
        let calib = KittiCalib::parse(FULL_CALIB, Path::new("calib.txt")).unwrap();
        let rig = calib.stereo_rig(CameraPair::Gray, 1241, 376).unwrap();
        assert_eq!(rig.camera.fx, 718.856);
        assert_eq!(rig.camera.cy, 185.2157);
        assert!((rig.baseline - 386.1448 / 718.856).abs() < 1e-12);
        assert_eq!(rig.left_offset_in_cam0, [0.0, 0.0, 0.0]);
        assert!(calib.velodyne_to_cam0.is_some());
    }

    #[test]
    fn colour_rig_has_offset_from_cam0() {
        let calib = KittiCalib::parse(FULL_CALIB, Path::new("calib.txt")).unwrap();
        let rig = calib.stereo_rig(CameraPair::Colour, 1241, 376).unwrap();
        // Camera 2 sits about 6 cm left of camera 0 (KITTI setup: 0.06 m).
        let offset = rig.left_offset_in_cam0;
        assert!((offset[0] + 0.0599).abs() < 1e-3, "{offset:?}");
        assert!(offset[2].abs() < 1e-2);
        // Colour baseline is about 0.54 m (KITTI: 0.532725 m between cameras 2 and 3).
        assert!((rig.baseline - 0.5327).abs() < 2e-3, "{}", rig.baseline);
    }

    #[test]
    fn missing_colour_projection_is_named() {
        let two_lines: String = FULL_CALIB.lines().take(2).collect::<Vec<_>>().join("\n");
        let calib = KittiCalib::parse(&two_lines, Path::new("seq/calib.txt")).unwrap();
        assert!(calib.stereo_rig(CameraPair::Gray, 10, 10).is_ok());
        let err = calib
            .stereo_rig(CameraPair::Colour, 10, 10)
            .unwrap_err()
            .to_string();
        assert!(err.contains("seq/calib.txt") && err.contains("P2"), "{err}");
    }

    #[test]
    fn one_camera_reads_only_its_own_line() {
        // P1 and P3 are broken: reading camera 0 or 2 alone must not look at them.
        let broken: String = FULL_CALIB
            .lines()
            .map(|l| match &l[..3] {
                "P1:" | "P3:" => format!("{} not numbers", &l[..3]),
                _ => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert!(KittiCalib::parse(&broken, Path::new("calib.txt")).is_err());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calib.txt");
        std::fs::write(&path, &broken).unwrap();
        let calib = KittiCalib::read_camera(&path, 2).unwrap();
        assert!(calib.projections[0].is_none() && calib.projections[1].is_none());
        let (camera, offset) = calib.mono_camera(2).unwrap();
        assert_eq!((camera.fx, camera.cx), (718.856, 607.1928));
        // Camera 2 sits about 6 cm left of camera 0, as in the colour rig.
        assert!((offset[0] + 0.0599).abs() < 1e-3, "{offset:?}");
        let (_, offset) = KittiCalib::read_camera(&path, 0)
            .unwrap()
            .mono_camera(0)
            .unwrap();
        // Positive zeros: `info` prints them as 0.0000, not -0.0000.
        assert!(
            offset.iter().all(|v| *v == 0.0 && v.is_sign_positive()),
            "{offset:?}"
        );
    }

    #[test]
    fn missing_projection_of_one_camera_is_named() {
        let only_p0: String = FULL_CALIB.lines().take(1).collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calib.txt");
        std::fs::write(&path, only_p0).unwrap();
        let err = KittiCalib::read_camera(&path, 2)
            .and_then(|c| c.mono_camera(2))
            .unwrap_err()
            .to_string();
        assert!(err.contains("calib.txt") && err.contains("`P2:`"), "{err}");
    }

    #[test]
    fn wrong_count_and_non_number_name_file_and_line() {
        let err = KittiCalib::parse("P0: 1 2 3\n", Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("c.txt:1") && err.contains("expected 12 numbers, found 3"),
            "{err}"
        );
        let bad = "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nP1: 1 0 0 x 0 1 0 0 0 0 1 0\n";
        let err = KittiCalib::parse(bad, Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("c.txt:2") && err.contains("\"x\""), "{err}");
        let err = KittiCalib::parse("no label here\n", Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("c.txt:1"), "{err}");
        let err = KittiCalib::parse("P0: 1 0 0 0 0 1 0 0 0 0 1 inf\n", Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("non-finite"), "{err}");
    }
}
