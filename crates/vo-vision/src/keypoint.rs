//! Keypoints and descriptors as plain Rust values: what the matchers, the odometry and the
//! harness work on. The OpenCV side ([`crate::features`], [`crate::convert`]) converts into
//! them at the edge.

/// A keypoint in plain Rust: position (px), scale and orientation as the detector gave them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    pub x: f32,
    pub y: f32,
    pub size: f32,
    pub angle: f32,
    pub response: f32,
    pub octave: i32,
    pub class_id: i32,
}

/// Descriptors, one row per keypoint: bytes compared by Hamming distance, or floats by L2.
#[derive(Debug, Clone, PartialEq)]
pub enum Descriptors {
    Binary { data: Vec<u8>, bytes_per_row: usize },
    Float { data: Vec<f32>, dims: usize },
}

impl Descriptors {
    pub fn len(&self) -> usize {
        match self {
            Self::Binary {
                data,
                bytes_per_row,
            } => data.len() / (*bytes_per_row).max(1),
            Self::Float { data, dims } => data.len() / (*dims).max(1),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// An empty set of the same kind and width.
    pub fn empty_like(&self) -> Self {
        match self {
            Self::Binary { bytes_per_row, .. } => Self::Binary {
                data: Vec::new(),
                bytes_per_row: *bytes_per_row,
            },
            Self::Float { dims, .. } => Self::Float {
                data: Vec::new(),
                dims: *dims,
            },
        }
    }

    /// The rows at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Self {
        match self {
            Self::Binary {
                data,
                bytes_per_row,
            } => {
                let w = *bytes_per_row;
                let mut out = Vec::with_capacity(indices.len() * w);
                for &i in indices {
                    out.extend_from_slice(&data[i * w..(i + 1) * w]);
                }
                Self::Binary {
                    data: out,
                    bytes_per_row: w,
                }
            }
            Self::Float { data, dims } => {
                let w = *dims;
                let mut out = Vec::with_capacity(indices.len() * w);
                for &i in indices {
                    out.extend_from_slice(&data[i * w..(i + 1) * w]);
                }
                Self::Float { data: out, dims: w }
            }
        }
    }
}
