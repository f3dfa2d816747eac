//! Whether a frame's images show anything to track: a uniform image (black, saturated, blank)
//! or a left image that repeats the previous frame's is lost before any detection.

use vo_dataset::{GrayImage, StereoFrame};

use super::record::{Loss, LossCause};

/// Screens `frame`, given the hash of the last frame's left image, which it replaces with this
/// frame's (also when the frame is refused).
pub(super) fn screen(frame: &StereoFrame, last_image_hash: &mut Option<u64>) -> Result<(), Loss> {
    let hash = image_hash(&frame.left);
    let duplicate = *last_image_hash == Some(hash);
    *last_image_hash = Some(hash);
    let uniform = uniform_value(&frame.left)
        .map(|v| ("left", v))
        .or_else(|| uniform_value(&frame.right).map(|v| ("right", v)));
    if let Some((side, value)) = uniform {
        return Err((
            LossCause::UniformImage,
            format!("the {side} image is uniform (every pixel {value})"),
        ));
    }
    if duplicate {
        return Err((
            LossCause::RepeatedImage,
            "the left image repeats the previous frame's".to_string(),
        ));
    }
    Ok(())
}

/// The value of an image whose pixels all have one value (black, saturated, blank).
fn uniform_value(image: &GrayImage) -> Option<u8> {
    let first = *image.data.first()?;
    image.data.iter().all(|&v| v == first).then_some(first)
}

/// FNV-1a over a sparse sample of the image: equal images have equal hashes, and a sample of
/// 4096 pixels tells a repeated frame from a new one (sensor noise changes many of them).
fn image_hash(image: &GrayImage) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let step = (image.data.len() / 4096).max(1);
    for &b in image.data.iter().step_by(step) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h ^ (u64::from(image.width) << 32 | u64::from(image.height))
}
