//! What XFeat finds: keypoints with their scores, and their descriptors.

/// Width of an XFeat descriptor (64 floats, unit L2 norm).
pub const DESCRIPTOR_DIMS: usize = 64;

/// A keypoint: position in the caller's image (px) and its score (heatmap × reliability).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature {
    /// Column in the caller's image (pixels).
    pub x: f32,
    /// Row in the caller's image (pixels).
    pub y: f32,
    /// Heatmap probability times reliability.
    pub score: f32,
}

/// Keypoints by descending score and their descriptors, `DESCRIPTOR_DIMS` floats each.
#[derive(Debug, Clone, Default)]
pub struct Features {
    /// The keypoints, by descending score.
    pub keypoints: Vec<Feature>,
    /// Their descriptors, row-major, `DESCRIPTOR_DIMS` floats per keypoint.
    pub descriptors: Vec<f32>,
}
