//! Conversions between the project's plain types and OpenCV's, at the boundary.

use opencv::boxed_ref::BoxedRef;
use opencv::core::{Mat, MatTraitConst, CV_8UC1};
use opencv::prelude::*;
use vo_dataset::GrayImage;

use crate::VisionError;

/// Wraps a grayscale image as a `Mat` without copying.
pub fn gray_as_mat(image: &GrayImage) -> Result<BoxedRef<'_, Mat>, VisionError> {
    if image.data.len() != image.width as usize * image.height as usize
        || image.width == 0
        || image.height == 0
    {
        return Err(VisionError::Input(format!(
            "image buffer of {} bytes for {}x{}",
            image.data.len(),
            image.width,
            image.height
        )));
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
        return Err(VisionError::Input(format!(
            "expected an 8-bit gray Mat, got type {}",
            mat.typ()
        )));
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

#[cfg(test)]
mod tests {
    use super::*;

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
