//! Epipolar rectification of a raw stereo rig (issue 3, step 1).
//!
//! KITTI images are already rectified and pass through untouched. A raw rig, given as
//! [`RawStereoCalibration`] (K1, D1, K2, D2, R, T in OpenCV's conventions), is rectified with
//! OpenCV's `stereoRectify` + `initUndistortRectifyMap` + `remap`: a [`Rectifier`] computes the
//! maps once per sequence and then remaps every pair. [`calibrate_stereo`] estimates the raw rig
//! from chessboard pairs with `findChessboardCorners` + `cornerSubPix` + `calibrateCamera` +
//! `stereoCalibrate`.
//!
//! The rectified left camera is the raw left camera rotated by R1 (same centre), so poses
//! estimated on rectified images are in that rotated frame.

use std::path::Path;

use opencv::calib3d;
use opencv::core::{
    Mat, Point2f, Point3f, Scalar, Size, TermCriteria, TermCriteria_Type, Vector, BORDER_CONSTANT,
    CV_32FC1,
};
use opencv::imgcodecs;
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use vo_dataset::GrayImage;
use vo_geometry::{PinholeCamera, StereoRig};

use crate::convert::{gray_as_mat, mat_to_gray};
use crate::VisionError;

/// The distortion-vector lengths OpenCV accepts: none, (k1 k2 p1 p2), + k3, + k4–k6 (rational),
/// + s1–s4 (thin prism), + τx τy (tilted sensor).
const DISTORTION_LENGTHS: [usize; 6] = [0, 4, 5, 8, 12, 14];

/// Fewer views than this and a camera's intrinsics are not determined: Zhang's plane-based
/// calibration needs at least 3 views of the board for a general K.
pub const MIN_CALIBRATION_PAIRS: usize = 3;

/// `cornerSubPix` half window (pixels): OpenCV's `stereo_calib.cpp` value for these 640×480
/// sample boards, whose squares are ≥ 25 px, so the 23×23 window holds one corner only.
const SUBPIX_HALF_WINDOW: i32 = 11;
/// `cornerSubPix` stops after this many iterations …
const SUBPIX_MAX_ITERATIONS: i32 = 30;
/// … or when a corner moves by less than this (pixels): OpenCV's sample criteria.
const SUBPIX_EPSILON_PX: f64 = 0.01;

/// `calibrateCamera` / `stereoCalibrate` iteration cap and relative-change threshold, the values
/// of OpenCV's `stereo_calib.cpp` (its defaults of 30 iterations stop early on 13 views).
const CALIB_MAX_ITERATIONS: i32 = 100;
const CALIB_EPSILON: f64 = 1e-5;

/// Flags of both the per-camera and the joint calibration: the 5-coefficient model with k3 held
/// at 0 — with about a dozen views of a board that does not reach the image corners, k3 is not
/// constrained and tends to blow up where there are no corners.
const CALIB_MODEL_FLAGS: i32 = calib3d::CALIB_FIX_K3;

/// `stereoRectify`'s free-scaling parameter. 0 zooms in until every rectified pixel comes from
/// inside both raw images: no black borders, whose straight edges would otherwise give the
/// detectors strong, meaningless corners and the matcher spurious stereo matches.
const RECTIFY_ALPHA: f64 = 0.0;

/// The lens model of both raw cameras.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LensModel {
    /// OpenCV's default model (radial-tangential and its extensions): `stereoRectify`,
    /// `initUndistortRectifyMap`, `undistortPoints`.
    #[default]
    Pinhole,
    /// The equidistant (Kannala–Brandt) model, four coefficients: `cv::fisheye::stereoRectify`,
    /// `fisheye::initUndistortRectifyMap`, `fisheye::undistortPoints`.
    Fisheye,
}

/// `fisheye::stereoRectify`'s balance: 0 keeps only pixels with content, as alpha 0 does for the
/// pinhole model; and its field-of-view scale (1: as computed).
const FISHEYE_BALANCE: f64 = 0.0;
const FISHEYE_FOV_SCALE: f64 = 1.0;
/// `fisheye::undistortPoints` iterations and tolerance (OpenCV's defaults are 10 and 1e-8).
const FISHEYE_UNDISTORT_ITERATIONS: i32 = 20;
const FISHEYE_UNDISTORT_EPSILON: f64 = 1e-10;

/// The valid region of a pair of float maps (rectified pixel → raw position).
fn valid_region(
    left: &(Mat, Mat),
    right: &(Mat, Mat),
    width: u32,
    height: u32,
) -> Result<ValidRegion, VisionError> {
    let (w, h) = (width as usize, height as usize);
    let maps = [
        left.0.data_typed::<f32>()?,
        left.1.data_typed::<f32>()?,
        right.0.data_typed::<f32>()?,
        right.1.data_typed::<f32>()?,
    ];
    if maps.iter().any(|m| m.len() != w * h) {
        return Err(VisionError::RectificationMaps);
    }
    let (max_x, max_y) = ((w - 1) as f32, (h - 1) as f32);
    let inside = |x: f32, y: f32| (0.0..=max_x).contains(&x) && (0.0..=max_y).contains(&y);
    let (mut x0, mut y0, mut x1, mut y1, mut valid) = (w, h, 0, 0, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if inside(maps[0][i], maps[1][i]) && inside(maps[2][i], maps[3][i]) {
                valid += 1;
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    if valid == 0 {
        return Err(VisionError::NoStereoOverlap);
    }
    Ok(ValidRegion {
        x0: x0 as u32,
        y0: y0 as u32,
        x1: x1 as u32,
        y1: y1 as u32,
        valid_fraction: valid as f64 / (w * h) as f64,
    })
}

/// A raw (unrectified) stereo rig in OpenCV's conventions: `X_right = R · X_left + T`, with the
/// pinhole matrices K and distortion vectors D of the left (1) and right (2) camera. Plain Rust
/// types, so a user can give it as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawStereoCalibration {
    /// The left camera's pinhole matrix K (px), row by row.
    pub k1: [[f64; 3]; 3],
    /// (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [τx τy]]]]), 0, 4, 5, 8, 12 or 14 values.
    pub d1: Vec<f64>,
    /// The right camera's pinhole matrix K (px), row by row.
    pub k2: [[f64; 3]; 3],
    /// The right camera's distortion coefficients, as `d1`.
    pub d2: Vec<f64>,
    /// R of `X_right = R · X_left + T`, row by row.
    pub r: [[f64; 3]; 3],
    /// In the unit the baseline is wanted in (metres for odometry).
    pub t: [f64; 3],
    /// Image width of both cameras (px).
    pub width: u32,
    /// Image height of both cameras (px).
    pub height: u32,
    /// Absent in files written before fisheye rigs were read: pinhole.
    #[serde(default)]
    pub model: LensModel,
}

impl RawStereoCalibration {
    /// Parses the JSON form (the struct's fields).
    pub fn from_json_str(json: &str) -> Result<Self, VisionError> {
        serde_json::from_str(json).map_err(VisionError::CalibrationJson)
    }

    /// Reads the JSON form from a file.
    pub fn from_json_file(path: &Path) -> Result<Self, VisionError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| VisionError::CalibrationRead {
                path: path.to_path_buf(),
                source,
            })?;
        Self::from_json_str(&text).map_err(|e| e.in_file(path))
    }

    fn validate(&self) -> Result<(), VisionError> {
        if self.width == 0 || self.height == 0 {
            return Err(VisionError::CalibrationImageSize {
                size: (self.width, self.height),
            });
        }
        for (name, d) in [("d1", &self.d1), ("d2", &self.d2)] {
            if self.model == LensModel::Fisheye && d.len() != 4 {
                return Err(VisionError::FisheyeCoefficients {
                    camera: name,
                    count: d.len(),
                });
            }
            if !DISTORTION_LENGTHS.contains(&d.len()) {
                return Err(VisionError::DistortionCoefficients {
                    camera: name,
                    count: d.len(),
                    accepted: &DISTORTION_LENGTHS,
                });
            }
        }
        let all = self
            .k1
            .iter()
            .chain(&self.k2)
            .chain(&self.r)
            .flatten()
            .chain(&self.t)
            .chain(&self.d1)
            .chain(&self.d2);
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(VisionError::NonFiniteCalibration);
        }
        Ok(())
    }

    fn size(&self) -> Size {
        Size::new(self.width as i32, self.height as i32)
    }
}

/// Which camera of the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The left camera (1 in OpenCV's numbering).
    Left,
    /// The right camera (2).
    Right,
}

/// Where the rectified images hold image content: the pixels whose source lies inside both raw
/// images (a rectangle `x0 ≤ x < x1`, `y0 ≤ y < y1` bounding them, and their share of the image).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValidRegion {
    /// First valid column (px).
    pub x0: u32,
    /// First valid row (px).
    pub y0: u32,
    /// One past the last valid column (px).
    pub x1: u32,
    /// One past the last valid row (px).
    pub y1: u32,
    /// Valid pixels over all pixels (1 with `stereoRectify`'s alpha 0, which crops to content).
    pub valid_fraction: f64,
}

/// Rectification maps of one rig, computed once per sequence.
pub struct Rectifier {
    calibration: RawStereoCalibration,
    left_map: (Mat, Mat),
    right_map: (Mat, Mat),
    r1: Mat,
    r2: Mat,
    p1: Mat,
    p2: Mat,
    rig: StereoRig,
    valid_region: ValidRegion,
}

fn mat3(m: &[[f64; 3]; 3]) -> Result<Mat, VisionError> {
    Ok(Mat::from_slice_2d(m)?)
}

fn dist(d: &[f64]) -> Result<Mat, VisionError> {
    if d.is_empty() {
        return Ok(Mat::default());
    }
    Ok(Mat::from_slice_2d(&[d])?)
}

fn read3x3(m: &Mat) -> Result<[[f64; 3]; 3], VisionError> {
    let mut out = [[0.0; 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = *m.at_2d::<f64>(r as i32, c as i32)?;
        }
    }
    Ok(out)
}

fn read_vec(m: &Mat) -> Result<Vec<f64>, VisionError> {
    let n = m.total();
    (0..n as i32)
        .map(|i| Ok(*m.at::<f64>(i)?))
        .collect::<Result<Vec<f64>, VisionError>>()
}

impl Rectifier {
    /// `stereoRectify` (CALIB_ZERO_DISPARITY, alpha 0) and the undistort-rectify maps of both
    /// cameras. CALIB_ZERO_DISPARITY gives both rectified cameras the same principal point, so
    /// disparity is `x_left − x_right` and depth `f·B/d` with the one camera of [`StereoRig`].
    pub fn new(calibration: &RawStereoCalibration) -> Result<Self, VisionError> {
        calibration.validate()?;
        let size = calibration.size();
        let (k1, d1) = (mat3(&calibration.k1)?, dist(&calibration.d1)?);
        let (k2, d2) = (mat3(&calibration.k2)?, dist(&calibration.d2)?);
        let r = mat3(&calibration.r)?;
        let t = Mat::from_slice_2d(&[[calibration.t[0]], [calibration.t[1]], [calibration.t[2]]])?;
        let (mut r1, mut r2, mut p1, mut p2, mut q) = (
            Mat::default(),
            Mat::default(),
            Mat::default(),
            Mat::default(),
            Mat::default(),
        );
        match calibration.model {
            LensModel::Pinhole => calib3d::stereo_rectify(
                &k1,
                &d1,
                &k2,
                &d2,
                size,
                &r,
                &t,
                &mut r1,
                &mut r2,
                &mut p1,
                &mut p2,
                &mut q,
                calib3d::CALIB_ZERO_DISPARITY,
                RECTIFY_ALPHA,
                size,
                None,
                None,
            )?,
            LensModel::Fisheye => calib3d::fisheye_stereo_rectify(
                &k1,
                &d1,
                &k2,
                &d2,
                size,
                &r,
                &t,
                &mut r1,
                &mut r2,
                &mut p1,
                &mut p2,
                &mut q,
                calib3d::CALIB_ZERO_DISPARITY,
                size,
                FISHEYE_BALANCE,
                FISHEYE_FOV_SCALE,
            )?,
        }
        let p =
            |m: &Mat, r: i32, c: i32| -> Result<f64, VisionError> { Ok(*m.at_2d::<f64>(r, c)?) };
        let (fx, fy, cx, cy) = (p(&p1, 0, 0)?, p(&p1, 1, 1)?, p(&p1, 0, 2)?, p(&p1, 1, 2)?);
        let (p2_tx, p2_ty) = (p(&p2, 0, 3)?, p(&p2, 1, 3)?);
        if p2_ty.abs() > p2_tx.abs() {
            return Err(VisionError::VerticalRig);
        }
        let baseline = -p2_tx / p(&p2, 0, 0)?;
        if !(baseline > 0.0 && baseline.is_finite() && fx > 0.0 && fy > 0.0) {
            return Err(VisionError::RectifiedRig { baseline, fx, fy });
        }
        let map = |k: &Mat, d: &Mat, r: &Mat, p: &Mat| -> Result<(Mat, Mat), VisionError> {
            let (mut m1, mut m2) = (Mat::default(), Mat::default());
            // Float maps: exact coordinates (CV_16SC2 quantises them to 1/32 px).
            match calibration.model {
                LensModel::Pinhole => calib3d::init_undistort_rectify_map(
                    k, d, r, p, size, CV_32FC1, &mut m1, &mut m2,
                )?,
                LensModel::Fisheye => calib3d::fisheye_init_undistort_rectify_map(
                    k, d, r, p, size, CV_32FC1, &mut m1, &mut m2,
                )?,
            }
            Ok((m1, m2))
        };
        let left_map = map(&k1, &d1, &r1, &p1)?;
        let right_map = map(&k2, &d2, &r2, &p2)?;
        // The rectified left camera is the raw left camera turned by R1 (X_rect = R1·X_raw):
        // its axes in the raw frame are R1ᵀ.
        let r1_rows = read3x3(&r1)?;
        let mut left_rotation_in_cam0 = [[0.0; 3]; 3];
        for (i, row) in left_rotation_in_cam0.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = r1_rows[j][i];
            }
        }
        let rig = StereoRig {
            camera: PinholeCamera { fx, fy, cx, cy },
            baseline,
            width: calibration.width,
            height: calibration.height,
            left_offset_in_cam0: [0.0; 3],
            left_rotation_in_cam0,
        };
        let valid_region =
            valid_region(&left_map, &right_map, calibration.width, calibration.height)?;
        Ok(Self {
            calibration: calibration.clone(),
            left_map,
            right_map,
            r1,
            r2,
            p1,
            p2,
            rig,
            valid_region,
        })
    }

    /// The rectified pixels that hold image content in both cameras.
    pub fn valid_region(&self) -> ValidRegion {
        self.valid_region
    }

    /// The rectified rig: fx, fy, cx, cy of P1, baseline `−P2[0][3] / P2[0][0]` (unit of T).
    pub fn rig(&self) -> StereoRig {
        self.rig
    }

    /// The raw calibration the maps were computed from.
    pub fn calibration(&self) -> &RawStereoCalibration {
        &self.calibration
    }

    fn remap_one(&self, image: &GrayImage, map: &(Mat, Mat)) -> Result<GrayImage, VisionError> {
        if image.size() != (self.calibration.width, self.calibration.height) {
            return Err(VisionError::ImageSizeForRig {
                image: image.size(),
                rig: (self.calibration.width, self.calibration.height),
            });
        }
        let src = gray_as_mat(image)?;
        let mut dst = Mat::default();
        imgproc::remap(
            &src,
            &mut dst,
            &map.0,
            &map.1,
            imgproc::INTER_LINEAR,
            BORDER_CONSTANT,
            Scalar::default(),
        )?;
        mat_to_gray(&dst)
    }

    /// Remaps one raw image (bilinear) into its rectified image.
    pub fn rectify_one(&self, side: Side, image: &GrayImage) -> Result<GrayImage, VisionError> {
        match side {
            Side::Left => self.remap_one(image, &self.left_map),
            Side::Right => self.remap_one(image, &self.right_map),
        }
    }

    /// Remaps a raw pair (bilinear) into the rectified pair.
    pub fn rectify(
        &self,
        left: &GrayImage,
        right: &GrayImage,
    ) -> Result<(GrayImage, GrayImage), VisionError> {
        Ok((
            self.remap_one(left, &self.left_map)?,
            self.remap_one(right, &self.right_map)?,
        ))
    }

    /// Raw pixel positions of one camera mapped to the rectified image (`undistortPoints` with
    /// R1/P1 or R2/P2).
    pub fn rectify_points(
        &self,
        side: Side,
        points: &[[f64; 2]],
    ) -> Result<Vec<[f64; 2]>, VisionError> {
        if points.is_empty() {
            return Ok(Vec::new());
        }
        let c = &self.calibration;
        let (k, d, r, p) = match side {
            Side::Left => (mat3(&c.k1)?, dist(&c.d1)?, &self.r1, &self.p1),
            Side::Right => (mat3(&c.k2)?, dist(&c.d2)?, &self.r2, &self.p2),
        };
        let src: Vector<Point2f> = points
            .iter()
            .map(|q| Point2f::new(q[0] as f32, q[1] as f32))
            .collect();
        let mut dst = Vector::<Point2f>::new();
        match c.model {
            LensModel::Pinhole => calib3d::undistort_points(&src, &mut dst, &k, &d, r, p)?,
            LensModel::Fisheye => calib3d::fisheye_undistort_points(
                &src,
                &mut dst,
                &k,
                &d,
                r,
                p,
                TermCriteria::new(
                    TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
                    FISHEYE_UNDISTORT_ITERATIONS,
                    FISHEYE_UNDISTORT_EPSILON,
                )?,
            )?,
        }
        Ok(dst
            .iter()
            .map(|q| [f64::from(q.x), f64::from(q.y)])
            .collect())
    }
}

/// Reads an image file as 8-bit gray through OpenCV's codecs (JPEG, PNG, …).
pub fn read_gray(path: &Path) -> Result<GrayImage, VisionError> {
    let mat = imgcodecs::imread(path, imgcodecs::IMREAD_GRAYSCALE)?;
    if mat.empty() {
        return Err(VisionError::ImageRead {
            path: path.to_path_buf(),
        });
    }
    mat_to_gray(&mat)
}

/// Writes an 8-bit gray image; the format follows the file extension.
pub fn write_gray(path: &Path, image: &GrayImage) -> Result<(), VisionError> {
    let mat = gray_as_mat(image)?;
    if !imgcodecs::imwrite(path, &mat, &Vector::new())? {
        return Err(VisionError::ImageWrite {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

/// End to end, for the CLI: reads a raw calibration (JSON) and a raw pair, writes the rectified
/// pair, and returns the rectified rig.
pub fn rectify_pair_files(
    calibration_json: &Path,
    left_in: &Path,
    right_in: &Path,
    left_out: &Path,
    right_out: &Path,
) -> Result<StereoRig, VisionError> {
    let rectifier = Rectifier::new(&RawStereoCalibration::from_json_file(calibration_json)?)?;
    let (left, right) = rectifier.rectify(&read_gray(left_in)?, &read_gray(right_in)?)?;
    write_gray(left_out, &left)?;
    write_gray(right_out, &right)?;
    Ok(rectifier.rig())
}

fn find_corners(
    image: &GrayImage,
    board: (i32, i32),
) -> Result<Option<Vector<Point2f>>, VisionError> {
    let mat = gray_as_mat(image)?;
    let mut corners = Vector::<Point2f>::new();
    let found = calib3d::find_chessboard_corners(
        &mat,
        Size::new(board.0, board.1),
        &mut corners,
        calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE,
    )?;
    if !found || corners.len() != (board.0 * board.1) as usize {
        return Ok(None);
    }
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        SUBPIX_MAX_ITERATIONS,
        SUBPIX_EPSILON_PX,
    )?;
    imgproc::corner_sub_pix(
        &mat,
        &mut corners,
        Size::new(SUBPIX_HALF_WINDOW, SUBPIX_HALF_WINDOW),
        Size::new(-1, -1),
        criteria,
    )?;
    Ok(Some(corners))
}

/// The inner corners of a chessboard of `board` = (columns, rows) inner corners, refined to
/// sub-pixel, row by row; `None` when the whole board is not found.
pub fn find_chessboard(
    image: &GrayImage,
    board: (i32, i32),
) -> Result<Option<Vec<[f64; 2]>>, VisionError> {
    Ok(find_corners(image, board)?
        .map(|c| c.iter().map(|p| [f64::from(p.x), f64::from(p.y)]).collect()))
}

/// A stereo calibration with its bookkeeping.
#[derive(Debug, Clone)]
pub struct StereoCalibrationResult {
    /// The calibrated rig.
    pub calibration: RawStereoCalibration,
    /// `stereoCalibrate`'s RMS reprojection error over both cameras (pixels).
    pub rms_px: f64,
    /// Pairs where the board was found in both images, which the calibration used.
    pub pairs_used: usize,
    /// Pairs where the board was not found in both images.
    pub pairs_skipped: usize,
}

/// Calibrates a raw rig from chessboard pairs: see [`calibrate_stereo_detailed`]. Returns the
/// calibration and the RMS reprojection error (pixels).
pub fn calibrate_stereo(
    pairs: &[(GrayImage, GrayImage)],
    board: (i32, i32),
    square_m: f64,
) -> Result<(RawStereoCalibration, f64), VisionError> {
    let result = calibrate_stereo_detailed(pairs, board, square_m)?;
    Ok((result.calibration, result.rms_px))
}

/// `findChessboardCorners` + `cornerSubPix` on each image of each pair (pairs where the board is
/// not found in both are skipped), `calibrateCamera` per camera for the initial intrinsics, then
/// `stereoCalibrate` refining everything jointly. `board` = (columns, rows) inner corners,
/// `square_m` the square side (the unit of T).
pub fn calibrate_stereo_detailed(
    pairs: &[(GrayImage, GrayImage)],
    board: (i32, i32),
    square_m: f64,
) -> Result<StereoCalibrationResult, VisionError> {
    if board.0 < 2 || board.1 < 2 || !(square_m > 0.0 && square_m.is_finite()) {
        return Err(VisionError::CalibrationBoard { board, square_m });
    }
    let Some((first, _)) = pairs.first() else {
        return Err(VisionError::NoCalibrationPairs);
    };
    let (width, height) = first.size();
    let board_points: Vector<Point3f> = (0..board.1)
        .flat_map(|y| {
            (0..board.0).map(move |x| {
                Point3f::new(
                    (f64::from(x) * square_m) as f32,
                    (f64::from(y) * square_m) as f32,
                    0.0,
                )
            })
        })
        .collect();
    let mut object = Vector::<Vector<Point3f>>::new();
    let mut left_points = Vector::<Vector<Point2f>>::new();
    let mut right_points = Vector::<Vector<Point2f>>::new();
    let mut skipped = 0;
    for (left, right) in pairs {
        if left.size() != (width, height) || right.size() != (width, height) {
            return Err(VisionError::CalibrationPairSize {
                left: left.size(),
                right: right.size(),
                first: (width, height),
            });
        }
        match (find_corners(left, board)?, find_corners(right, board)?) {
            (Some(l), Some(r)) => {
                object.push(board_points.clone());
                left_points.push(l);
                right_points.push(r);
            }
            _ => skipped += 1,
        }
    }
    let used = object.len();
    if used < MIN_CALIBRATION_PAIRS {
        return Err(VisionError::TooFewBoardViews {
            used,
            needed: MIN_CALIBRATION_PAIRS,
        });
    }
    let size = Size::new(width as i32, height as i32);
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        CALIB_MAX_ITERATIONS,
        CALIB_EPSILON,
    )?;
    let intrinsics = |points: &Vector<Vector<Point2f>>| -> Result<(Mat, Mat), VisionError> {
        let (mut k, mut d) = (Mat::default(), Mat::default());
        let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
        calib3d::calibrate_camera(
            &object,
            points,
            size,
            &mut k,
            &mut d,
            &mut rvecs,
            &mut tvecs,
            CALIB_MODEL_FLAGS,
            criteria,
        )?;
        Ok((k, d))
    };
    let (mut k1, mut d1) = intrinsics(&left_points)?;
    let (mut k2, mut d2) = intrinsics(&right_points)?;
    let (mut r, mut t, mut e, mut f) = (
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
    );
    let rms_px = calib3d::stereo_calibrate(
        &object,
        &left_points,
        &right_points,
        &mut k1,
        &mut d1,
        &mut k2,
        &mut d2,
        size,
        &mut r,
        &mut t,
        &mut e,
        &mut f,
        calib3d::CALIB_USE_INTRINSIC_GUESS | CALIB_MODEL_FLAGS,
        criteria,
    )?;
    let t = read_vec(&t)?;
    let calibration = RawStereoCalibration {
        k1: read3x3(&k1)?,
        d1: read_vec(&d1)?,
        k2: read3x3(&k2)?,
        d2: read_vec(&d2)?,
        r: read3x3(&r)?,
        t: [t[0], t[1], t[2]],
        width,
        height,
        model: LensModel::Pinhole,
    };
    calibration.validate()?;
    Ok(StereoCalibrationResult {
        calibration,
        rms_px,
        pairs_used: used,
        pairs_skipped: skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ideal_rig() -> RawStereoCalibration {
        let k = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]];
        RawStereoCalibration {
            k1: k,
            d1: vec![],
            k2: k,
            d2: vec![0.0; 5],
            r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            t: [-0.1, 0.0, 0.0],
            width: 640,
            height: 480,
            model: LensModel::Pinhole,
        }
    }

    #[test]
    fn an_already_rectified_rig_is_left_alone() {
        let rectifier = Rectifier::new(&ideal_rig()).unwrap();
        let rig = rectifier.rig();
        assert!((rig.camera.fx - 500.0).abs() < 1e-6, "{rig:?}");
        assert!((rig.camera.fy - 500.0).abs() < 1e-6, "{rig:?}");
        assert!((rig.camera.cx - 320.0).abs() < 1e-6, "{rig:?}");
        assert!((rig.camera.cy - 240.0).abs() < 1e-6, "{rig:?}");
        assert!((rig.baseline - 0.1).abs() < 1e-12, "{rig:?}");
        assert_eq!((rig.width, rig.height), (640, 480));

        let mut image = GrayImage::filled(640, 480, 0);
        for (i, v) in image.data.iter_mut().enumerate() {
            let (x, y) = (i % 640, i / 640);
            *v = ((x * 7 + y * 13) % 251) as u8;
        }
        let (left, right) = rectifier.rectify(&image, &image).unwrap();
        for out in [&left, &right] {
            for y in 1..479 {
                for x in 1..639 {
                    let d = i32::from(out.get(x, y)) - i32::from(image.get(x, y));
                    assert!(d.abs() <= 1, "pixel ({x}, {y}) changed by {d}");
                }
            }
        }
        let moved = rectifier
            .rectify_points(Side::Right, &[[100.0, 50.0], [600.5, 400.25]])
            .unwrap();
        for (a, b) in moved.iter().zip([[100.0, 50.0], [600.5, 400.25]]) {
            assert!(
                (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3,
                "{a:?}"
            );
        }
        assert!(rectifier
            .rectify(&GrayImage::filled(10, 10, 0), &image)
            .is_err());
    }

    /// Projects a point of a camera frame with the equidistant (Kannala–Brandt) model.
    fn project_equidistant(k: &[[f64; 3]; 3], d: &[f64], p: [f64; 3]) -> [f64; 2] {
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        let r = x.hypot(y);
        let theta = r.atan();
        let t2 = theta * theta;
        let theta_d =
            theta * (1.0 + d[0] * t2 + d[1] * t2 * t2 + d[2] * t2.powi(3) + d[3] * t2.powi(4));
        let s = if r > 0.0 { theta_d / r } else { 1.0 };
        [k[0][0] * s * x + k[0][2], k[1][1] * s * y + k[1][2]]
    }

    #[test]
    fn a_fisheye_rig_rectifies_with_opencvs_fisheye_model() {
        let k1 = [[300.0, 0.0, 320.0], [0.0, 301.0, 240.0], [0.0, 0.0, 1.0]];
        let k2 = [[302.0, 0.0, 318.0], [0.0, 302.5, 243.0], [0.0, 0.0, 1.0]];
        let d1 = vec![0.05, -0.01, 0.002, -0.0005];
        let d2 = vec![0.04, -0.008, 0.001, -0.0003];
        // The right camera turned by 1° about y and 1.5° about x, 10 cm to the right.
        let rot =
            nalgebra::Rotation3::from_euler_angles(1.5f64.to_radians(), 1f64.to_radians(), 0.0);
        let m = rot.matrix();
        let r = [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ];
        let t = [-0.1, 0.002, 0.001];
        let calibration = RawStereoCalibration {
            k1,
            d1: d1.clone(),
            k2,
            d2: d2.clone(),
            r,
            t,
            width: 640,
            height: 480,
            model: LensModel::Fisheye,
        };
        let rectifier = Rectifier::new(&calibration).unwrap();
        let rig = rectifier.rig();
        assert!((rig.baseline - 0.1002).abs() < 1e-3, "{rig:?}");
        assert!(rectifier.valid_region().valid_fraction > 0.5);
        let (mut left, mut right, mut raw_dy) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..60 {
            let p = [
                -1.0 + 0.035 * f64::from(i),
                -0.6 + 0.02 * f64::from((i * 7) % 60),
                2.0 + f64::from(i % 7),
            ];
            let q = rot * nalgebra::Vector3::from(p) + nalgebra::Vector3::from(t);
            let (a, b) = (
                project_equidistant(&k1, &d1, p),
                project_equidistant(&k2, &d2, [q.x, q.y, q.z]),
            );
            raw_dy.push((a[1] - b[1]).abs());
            left.push(a);
            right.push(b);
        }
        let l = rectifier.rectify_points(Side::Left, &left).unwrap();
        let r = rectifier.rectify_points(Side::Right, &right).unwrap();
        let worst = l
            .iter()
            .zip(&r)
            .map(|(a, b)| (a[1] - b[1]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.01, "rectified rows differ by up to {worst} px");
        assert!(
            raw_dy.iter().cloned().fold(0.0, f64::max) > 2.0,
            "{raw_dy:?}"
        );
        // Reading the same rig as radial-tangential leaves the rows apart.
        let pinhole = Rectifier::new(&RawStereoCalibration {
            model: LensModel::Pinhole,
            ..calibration.clone()
        })
        .unwrap();
        let l = pinhole.rectify_points(Side::Left, &left).unwrap();
        let r = pinhole.rectify_points(Side::Right, &right).unwrap();
        let worst = l
            .iter()
            .zip(&r)
            .map(|(a, b)| (a[1] - b[1]).abs())
            .fold(0.0, f64::max);
        assert!(worst > 0.1, "the wrong model should not rectify: {worst}");
        let mut five = calibration;
        five.d1.push(0.0);
        assert!(Rectifier::new(&five).is_err());
    }

    #[test]
    fn bad_calibrations_are_refused() {
        let mut bad = ideal_rig();
        bad.d1 = vec![0.0; 3];
        assert!(Rectifier::new(&bad).is_err());
        let mut swapped = ideal_rig();
        swapped.t = [0.1, 0.0, 0.0];
        assert!(Rectifier::new(&swapped).is_err());
        let mut vertical = ideal_rig();
        vertical.t = [0.0, -0.1, 0.0];
        assert!(matches!(
            Rectifier::new(&vertical),
            Err(VisionError::VerticalRig)
        ));
    }

    #[test]
    fn the_calibration_round_trips_through_json() {
        let rig = ideal_rig();
        let json = serde_json::to_string(&rig).unwrap();
        assert_eq!(RawStereoCalibration::from_json_str(&json).unwrap(), rig);
        assert!(RawStereoCalibration::from_json_str("{\"k1\": 3}").is_err());
    }

    #[test]
    fn calibration_needs_boards() {
        let blank = GrayImage::filled(64, 48, 128);
        let pairs = vec![(blank.clone(), blank.clone()); 3];
        assert!(calibrate_stereo(&pairs, (9, 6), 1.0).is_err());
        assert!(calibrate_stereo(&[], (9, 6), 1.0).is_err());
    }
}
