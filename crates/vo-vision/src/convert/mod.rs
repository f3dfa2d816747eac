//! Conversions between the project's plain types and OpenCV's, at the boundary.
//!
//! Keypoints cross through the bindings' public accessors, or, with the default feature
//! `raw-keypoint-layout`, by reading `std::vector<cv::KeyPoint>`'s storage directly where a
//! probe finds the layout it expects (module `keypoint_layout`): the bindings copy one boxed
//! keypoint at a time, which costs about 0.5 ms for a KITTI frame's FAST corners
//! (docs/performance.md).

mod accessors;
mod keypoint_layout;

use opencv::boxed_ref::BoxedRef;
use opencv::core::{KeyPoint, Mat, MatTraitConst, Point2f, Vector, CV_8UC1};
use opencv::prelude::*;
use vo_dataset::GrayImage;

use crate::{Keypoint, VisionError};
use accessors::keypoint_via_accessors;
use keypoint_layout::{raw_elements, RawKeyPoint};

/// Wraps a grayscale image as a `Mat` without copying.
pub fn gray_as_mat(image: &GrayImage) -> Result<BoxedRef<'_, Mat>, VisionError> {
    if image.data.len() != image.width as usize * image.height as usize
        || image.width == 0
        || image.height == 0
    {
        return Err(VisionError::ImageBuffer {
            len: image.data.len(),
            size: image.size(),
        });
    }
    Ok(Mat::new_rows_cols_with_data(
        image.height as i32,
        image.width as i32,
        &image.data,
    )?)
}

/// Copies an 8-bit single-channel `Mat` into a grayscale image.
pub fn mat_to_gray(mat: &impl MatTraitConst) -> Result<GrayImage, VisionError> {
    if mat.typ() != CV_8UC1 {
        return Err(VisionError::NotGray8 {
            mat_type: mat.typ(),
        });
    }
    let (rows, cols) = (mat.rows(), mat.cols());
    let mut data = Vec::with_capacity(rows as usize * cols as usize);
    if mat.is_continuous() {
        data.extend_from_slice(mat.data_bytes()?);
    } else {
        for r in 0..rows {
            let row = mat.row(r)?;
            let row = row.try_clone()?;
            data.extend_from_slice(row.data_bytes()?);
        }
    }
    Ok(GrayImage {
        width: cols as u32,
        height: rows as u32,
        data,
    })
}

/// Copies OpenCV keypoints into plain ones.
pub fn keypoints_from_cv(keypoints: &Vector<KeyPoint>) -> Vec<Keypoint> {
    match raw_elements(keypoints) {
        Some(begin) => {
            // SAFETY: `raw_elements` checked that begin..begin + len is the vector's aligned
            // storage; `keypoints` is borrowed, so it is neither freed nor resized meanwhile.
            let raw = unsafe { std::slice::from_raw_parts(begin, keypoints.len()) };
            raw.iter().map(|&k| Keypoint::from(k)).collect()
        }
        None => keypoints
            .iter()
            .map(|k| keypoint_via_accessors(&k))
            .collect(),
    }
}

/// OpenCV keypoints of plain ones: allocated in one call (`KeyPoint::convert` from their
/// positions), then filled in place.
pub fn keypoints_to_cv(keypoints: &[Keypoint]) -> Result<Vector<KeyPoint>, VisionError> {
    let positions: Vector<Point2f> = keypoints.iter().map(|k| Point2f::new(k.x, k.y)).collect();
    let mut out = Vector::<KeyPoint>::new();
    KeyPoint::convert_to(&positions, &mut out, 1.0, 0.0, 0, -1)?;
    if out.len() != keypoints.len() {
        return Err(VisionError::KeypointConversion {
            made: out.len(),
            expected: keypoints.len(),
        });
    }
    match raw_elements(&out) {
        Some(begin) => {
            // SAFETY: as in `keypoints_from_cv`; `out` is owned here and not resized while
            // the slice lives.
            let raw = unsafe { std::slice::from_raw_parts_mut(begin, keypoints.len()) };
            for (r, k) in raw.iter_mut().zip(keypoints) {
                *r = RawKeyPoint::from(k);
            }
        }
        None => {
            for (i, k) in keypoints.iter().enumerate() {
                out.set(
                    i,
                    KeyPoint::new_coords(
                        k.x, k.y, k.size, k.angle, k.response, k.octave, k.class_id,
                    )?,
                )?;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distinct_keypoints(n: usize) -> Vec<Keypoint> {
        (0..n)
            .map(|i| Keypoint {
                x: 0.5 + i as f32,
                y: 1000.0 - 0.25 * i as f32,
                size: 7.0 + (i % 5) as f32,
                angle: (i * 37 % 360) as f32,
                response: 1e-3 * i as f32,
                octave: (i % 8) as i32,
                class_id: i as i32 - 50,
            })
            .collect()
    }

    #[test]
    fn keypoints_survive_both_conversions_field_by_field() {
        let plain = distinct_keypoints(1000);
        let cv = keypoints_to_cv(&plain).unwrap();
        assert_eq!(cv.len(), plain.len());
        // Read back through the accessors (independent of the raw layout) and through the
        // fast path.
        let via_accessors: Vec<Keypoint> = cv.iter().map(|k| keypoint_via_accessors(&k)).collect();
        assert_eq!(via_accessors, plain);
        assert_eq!(keypoints_from_cv(&cv), plain);
        assert!(keypoints_to_cv(&[]).unwrap().is_empty());
        assert!(keypoints_from_cv(&Vector::new()).is_empty());
    }

    #[test]
    fn round_trip_without_loss() {
        let mut img = GrayImage::filled(5, 3, 0);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = (i * 13) as u8;
        }
        let mat = gray_as_mat(&img).unwrap();
        assert_eq!(mat.rows(), 3);
        assert_eq!(*mat.at_2d::<u8>(2, 4).unwrap(), img.get(4, 2));
        assert_eq!(mat_to_gray(&mat).unwrap(), img);
        assert!(gray_as_mat(&GrayImage {
            width: 4,
            height: 4,
            data: vec![0; 3]
        })
        .is_err());
    }
}
