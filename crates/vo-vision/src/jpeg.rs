//! A JPEG round trip through OpenCV's codec (libjpeg-turbo on Debian), the compression a
//! dose-response applies to whole runs. libjpeg-turbo's accurate integer DCT, the default,
//! gives the same bytes with and without its SIMD kernels, so the degraded images do not
//! depend on the CPU; `tests/it/jpeg.rs` checks it with the SIMD kernels switched off.

use opencv::core::Vector;
use opencv::imgcodecs::{imdecode, imencode, IMREAD_GRAYSCALE, IMWRITE_JPEG_QUALITY};
use vo_dataset::GrayImage;

use crate::convert::{gray_as_mat, mat_to_gray};
use crate::VisionError;

/// `image` encoded as a baseline JPEG at `quality` (1–100, libjpeg's scale) and decoded again.
pub fn jpeg_round_trip(image: &GrayImage, quality: u32) -> Result<GrayImage, VisionError> {
    let codec_error = |message: String| VisionError::Codec {
        codec: format!("JPEG at quality {quality}"),
        size: image.size(),
        message,
    };
    if !(1..=100).contains(&quality) {
        return Err(codec_error("the quality is outside 1–100".into()));
    }
    let mat = gray_as_mat(image)?;
    let mut encoded = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[IMWRITE_JPEG_QUALITY, quality as i32]);
    if !imencode(".jpg", &mat, &mut encoded, &params)? {
        return Err(codec_error("the encoder refused the image".into()));
    }
    let decoded = mat_to_gray(&imdecode(&encoded, IMREAD_GRAYSCALE)?)?;
    if decoded.size() != image.size() {
        return Err(codec_error(format!(
            "decoded as {}x{}",
            decoded.width, decoded.height
        )));
    }
    Ok(decoded)
}
