//! KITTI odometry `calib.txt`: labelled lines `P0:` … `P3:` (3×4 projection matrices of the
//! rectified cameras, row-major) and optionally `Tr:` (velodyne → camera 0).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix3x4, Vector3};
use vo_geometry::{PinholeCamera, StereoRig};

use crate::kitti::CameraPair;
use crate::DatasetError;

/// Projection matrices further than this from sharing intrinsics are not a rectified pair.
const INTRINSICS_MATCH_TOLERANCE_PX: f64 = 1e-3;

/// The parsed contents of a `calib.txt`.
#[derive(Debug, Clone)]
pub struct KittiCalib {
    pub path: PathBuf,
    /// `P0` … `P3`, where present.
    pub projections: [Option<Matrix3x4<f64>>; 4],
    /// `Tr`, where present.
    pub velodyne_to_cam0: Option<Matrix3x4<f64>>,
}

impl KittiCalib {
    pub fn read(path: &Path) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses calib text; `path` only names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, DatasetError> {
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
                message: format!("no `P{index}:` line (needed for this camera pair)"),
            })
    }

    /// Derives the rectified stereo rig of a camera pair for images of `width`×`height`.
    ///
    /// KITTI writes `P_i = K [I | t_i]`, so camera i's centre in the camera-0 frame is
    /// `−K⁻¹ P_i[:, 3]`; for the grayscale pair the baseline reduces to −P1[0][3]/P1[0][0].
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
        let (fx, fy, cx, cy) = (kl[(0, 0)], kl[(1, 1)], kl[(0, 2)], kl[(1, 2)]);
        if !(fx > 0.0 && fy > 0.0) {
            return Err(invalid(format!("P{li} has non-positive focal length")));
        }
        let k_inv = kl
            .try_inverse()
            .ok_or_else(|| invalid(format!("P{li} has a singular intrinsic block")))?;
        // `+ 0.0` turns −0.0 into 0.0 for display.
        let centre =
            |p: &Matrix3x4<f64>| -> Vector3<f64> { -(k_inv * p.column(3)).add_scalar(0.0) };
        let left_centre = centre(pl);
        let right_centre = centre(pr);
        let baseline = right_centre.x - left_centre.x;
        if !(baseline > 0.0) {
            return Err(invalid(format!(
                "P{ri} is not to the right of P{li} (baseline {baseline} m)"
            )));
        }
        Ok(StereoRig {
            camera: PinholeCamera { fx, fy, cx, cy },
            baseline,
            width,
            height,
            left_offset_in_cam0: [left_centre.x, left_centre.y, left_centre.z],
        })
    }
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
